#!/usr/bin/env bash
# Outputs that a behaviour-preserving change must leave bit-identical, as sha256 lines:
# descriptors of 300 sampled keypoints of redkitchen fragment 0 (published weights and the bundled
# default checkpoint), fragment 0 fused from the raw frames, and `mvdesc register` on the shared
# pair (250 keypoints; the JSON without its timings, on one Open3D thread). Run it on two commits and diff the output.
#   usage: scripts/identity_check.sh OUT [SHARED]   (PYTHON=... to choose the interpreter)
set -euo pipefail
OUT=${1:?usage: identity_check.sh OUT [SHARED]}
SHARED=${2:-../shared}
PY=${PYTHON:-.venv/bin/python}
PAIR=$SHARED/data/3dmatch/fragments/7-scenes-redkitchen
WEIGHTS=$SHARED/weights/mvdesc-3dmatch
mkdir -p "$OUT"
unset MVDESC_CHECKPOINT
run_cli() { "$PY" -m mvdesc.cli "$@"; }
# Open3D's ICP adds its partial sums in thread order, which moves the last digits from run to run:
# registration runs on one Open3D thread so that the same code gives the same bytes
run_cli_1thread() {
  "$PY" -c "import open3d, runpy, sys; open3d.utility.set_max_threads(1); sys.argv = ['mvdesc'] + sys.argv[1:]; runpy.run_module('mvdesc.cli', run_name='__main__')" "$@"
}
run_cli describe "$PAIR/cloud_bin_0.ply" --num-keypoints 300 --seed 0 --checkpoint "$WEIGHTS" --out "$OUT/desc_published.npy"
run_cli describe "$PAIR/cloud_bin_0.ply" --num-keypoints 300 --seed 0 --out "$OUT/desc_default.npy"
run_cli fuse "$SHARED/data/3dmatch/rgbd/7-scenes-redkitchen" "$OUT/fused" --fragments 0 --no-progress > "$OUT/fuse.json"
run_cli_1thread register "$PAIR/cloud_bin_1.ply" "$PAIR/cloud_bin_0.ply" --num-keypoints 250 --seed 0 --checkpoint "$WEIGHTS" \
  --json "$OUT/register_published.json" > /dev/null || true
run_cli_1thread register "$PAIR/cloud_bin_1.ply" "$PAIR/cloud_bin_0.ply" --num-keypoints 250 --seed 0 \
  --json "$OUT/register_default.json" > /dev/null || true
for f in register_published register_default; do  # timings differ from run to run: drop them
  "$PY" -c "import json,sys; d=json.load(open(sys.argv[1])); d.pop('timing_s'); print(json.dumps(d, indent=2, sort_keys=True))" \
    "$OUT/$f.json" > "$OUT/$f.notiming.json"
done
cd "$OUT" && sha256sum desc_published.npy desc_published.keypoints.npy desc_default.npy desc_default.keypoints.npy \
  fused/cloud_bin_0.ply fused/cloud_bin_0.info.txt register_published.notiming.json register_default.notiming.json
