#!/usr/bin/env bash
# The simulated scans behind the bundled default checkpoint (see README, "Our default checkpoint"):
# 104 training rooms (seed 20, scenes 0-103: the 8 room kinds in turn, 13 of each) and 8 validation
# rooms (seed 31, one of each kind), 12 fragments of 50 frames each, pairs down to 10 % overlap.
# Cheaper than the 3DMatch recipe where the model does not look: 320x240 depth frames and 1 cm TSDF
# voxels (the recipe's 3 cm truncation), since the model draws a 2.5 cm canonical sample anyway.
# Usage: scripts/synth_training_data.sh [OUT (default ../data/synth-v2)]   JOBS=2 processes.
# The same seeds give the same files; an interrupted run is resumed by running it again (finished
# scenes, those with a synth.json, are kept).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-../data/synth-v2}
JOBS=${JOBS:-2}
MVDESC=${MVDESC:-.venv/bin/mvdesc}
COMMON=(--fragments-per-scene 12 --frames-per-fragment 50 --image-scale 0.5 --voxel-size 0.01 --truncation 0.03 --min-overlap 0.1)
mkdir -p "$OUT"
jobs_list() {
  echo "31 0 8"  # the validation rooms first: a run can start on the first training rooms
  for first in $(seq 0 8 103); do echo "20 $first 8"; done
}
run_chunk() {  # seed first count: one scene at a time, skipping finished ones
  local seed=$1 first=$2 count=$3
  for i in $(seq "$first" $((first + count - 1))); do
    name=$(printf 'synth-s%d-%04d' "$seed" "$i")
    [ -f "$OUT/$name/synth.json" ] && continue
    rm -rf "${OUT:?}/$name"
    "$MVDESC" synth "$OUT" --seed "$seed" --first-scene "$i" --scenes 1 "${COMMON[@]}" > /dev/null 2>> "$OUT/synth.log"
  done
}
export -f run_chunk
export OUT MVDESC
export COMMON_STR="${COMMON[*]}"
jobs_list | xargs -P "$JOBS" -L 1 bash -c 'COMMON=($COMMON_STR); run_chunk "$@"' _
echo "done: $(ls -d "$OUT"/synth-* | wc -l) scenes in $OUT"
