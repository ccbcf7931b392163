#!/usr/bin/env bash
# The CUDA checks in one go, for a machine with a GPU (a lent device machine, or any CUDA box):
# nvidia-smi and versions, the CUDA tests, then timed whole processes on a pair: mvdesc synth
# with CUDA fusion (when no real pair is given), mvdesc describe on CUDA against the CPU on the
# same keypoints (fp32 and bf16, the marginal cost per keypoint and the descriptors' cosine),
# the training step on CUDA (benchmarks.train_step), and mvdesc register (needs Open3D).
# Every step has its own time limit and writes a log under $OUT; $OUT/gpu_check.json sums up.
# Without CUDA every CUDA step is "skipped: no CUDA" and the script exits 0; it exits 1 when
# a step that ran failed or timed out.
#
#   OUT=out/gpu_check scripts/gpu_check.sh       # default OUT: out/gpu_check
#
# Python: $PYTHON, else .venv/bin/python when it imports torch, else python3 (a device machine's
# image has torch, numba, scipy, typer; the package runs from the tree via PYTHONPATH, nothing is
# installed). Wheels in .whl/ (carried) are installed to a temporary folder first. The pair:
# $GPU_CHECK_PAIR (a folder with cloud_bin_0.ply, cloud_bin_1.ply and gt.log), else the shared
# redkitchen pair under ./shared or $MVDESC_SHARED, else a simulated pair made here (the demo's:
# seed 9001, two fragments). GPU_CHECK_DEVICE=cpu runs the same steps on the CPU (to try the
# script itself where no GPU is; slow on a small machine). Step limits in seconds:
# GPU_CHECK_TIMEOUTS="tests=100 pair=90 describe=150 train=80 register=60".
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=${OUT:-out/gpu_check}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
rm -f "$OUT"/{env,tests,pair,describe,train,register}.log "$OUT"/{gpu_check,train_step}.json
WORK=$(mktemp -d "${TMPDIR:-/tmp}/gpu_check.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
declare -A LIMIT=([tests]=100 [pair]=90 [describe]=150 [train]=80 [register]=60)
for kv in ${GPU_CHECK_TIMEOUTS:-}; do LIMIT[${kv%%=*}]=${kv#*=}; done
STEPS="$WORK/steps.tsv"
: >"$STEPS"
FAILED=0

if [ -n "${PYTHON:-}" ]; then PY=$PYTHON
elif [ -x .venv/bin/python ] && .venv/bin/python -c "import torch" 2>/dev/null; then PY=$ROOT/.venv/bin/python
else PY=python3; fi
if ls .whl/*.whl >/dev/null 2>&1; then
  "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$WORK/site" .whl/*.whl \
    >"$OUT/env.log" 2>&1 || echo "warning: installing .whl/*.whl failed (see env.log)"
  export PYTHONPATH="$WORK/site${PYTHONPATH:+:$PYTHONPATH}"
fi
export PYTHONPATH="$ROOT:$ROOT/model:$ROOT/service:$ROOT/client${PYTHONPATH:+:$PYTHONPATH}"
export PYTHONUNBUFFERED=1
mvdesc() { "$PY" -m mvdesc.cli "$@"; }
export PY ROOT WORK OUT
export -f mvdesc  # the steps run in a child bash (bash -c, under timeout)

record() {  # name status seconds note
  printf '%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "$4" >>"$STEPS"
  echo "[$1] $2${4:+: $4} (${3} s)"
}

# run_step NAME NEEDS LOG COMMAND...: NEEDS is a space-separated list of cuda / open3d / pair
run_step() {
  local name=$1 needs=$2 logname=$3.log log=$OUT/$3.log; shift 3
  local need
  for need in $needs; do
    case $need in
      cuda) [ "$HAVE_CUDA" = 1 ] || { record "$name" skipped 0 "no CUDA"; return; } ;;
      open3d) [ "$HAVE_OPEN3D" = 1 ] || { record "$name" skipped 0 "no open3d (pip install open3d-cpu; its wheel is too large to carry)"; return; } ;;
      pair) [ -n "${PAIR:-}" ] || { record "$name" skipped 0 "no pair (the pair step failed)"; return; } ;;
    esac
  done
  local t0 t1 rc
  t0=$(date +%s.%N)
  echo "== $name: $*" >>"$log"
  # through bash -c: the steps are this script's (exported) functions as well as commands
  timeout -k 10 "${LIMIT[$name]}" bash -c '"$@"' "$name" "$@" >>"$log" 2>&1
  rc=$?
  t1=$(date +%s.%N)
  local secs
  secs=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')
  if [ $rc -eq 0 ]; then record "$name" passed "$secs" ""
  elif [ $rc -eq 124 ] || [ $rc -eq 137 ]; then record "$name" timeout "$secs" "over ${LIMIT[$name]} s (see $logname)"; FAILED=1
  else record "$name" failed "$secs" "exit $rc (see $logname)"; FAILED=1; fi
}

# ---------------------------------------------------------------- environment
{
  echo "== date: $(date -u +%FT%TZ)  host: $(hostname)  python: $PY"
  if command -v nvidia-smi >/dev/null; then nvidia-smi; else echo "nvidia-smi: not found"; fi
  "$PY" - "$WORK/env.sh" <<'EOF'
import importlib.metadata as md
import importlib.util
import os
import platform
import sys

import torch

cuda = torch.cuda.is_available()
print("python", platform.python_version(), "torch", torch.__version__, "cuda build", torch.version.cuda,
      "cuda available", cuda, "cpus", os.cpu_count())
if cuda:
    p = torch.cuda.get_device_properties(0)
    print("gpu", p.name, f"{p.total_memory / 2**30:.1f} GiB", p.multi_processor_count, "SMs")
found = {}
for name, dist in (("mvdesc", "mvdesc"), ("numba", "numba"), ("scipy", "scipy"), ("open3d", "open3d-cpu"),
                   ("openvino", "openvino"), ("pytest", "pytest")):
    found[name] = importlib.util.find_spec(name) is not None
    try:
        version = md.version(dist) if found[name] else "missing"
    except md.PackageNotFoundError:
        version = "found" if name != "open3d" or not found[name] else md.version("open3d")
    print(f"{name}: {version}")
with open(sys.argv[1], "w") as f:  # read back by the script
    f.write(f"HAVE_CUDA={int(cuda)}\nHAVE_OPEN3D={int(found['open3d'])}\nHAVE_MVDESC={int(found['mvdesc'])}\n")
EOF
} >>"$OUT/env.log" 2>&1
cat "$OUT/env.log"
HAVE_CUDA=0 HAVE_OPEN3D=0 HAVE_MVDESC=0
[ -f "$WORK/env.sh" ] && . "$WORK/env.sh"
if [ "$HAVE_MVDESC" != 1 ]; then
  echo "error: $PY cannot import torch and mvdesc (see $OUT/env.log)"
  exit 1
fi
DEVICE=cuda
if [ "${GPU_CHECK_DEVICE:-cuda}" = cpu ]; then HAVE_CUDA=1; DEVICE=cpu; echo "GPU_CHECK_DEVICE=cpu: every step on the CPU"; fi
export DEVICE

# ---------------------------------------------------------------- the CUDA tests
# every test module that branches on CUDA; -k cuda: the tests about CUDA in them (those that need a
# GPU skip without one, those about its absence skip with one)
mapfile -t CUDA_TESTS < <(grep -rl "cuda.is_available" tests --include='test_*.py' | grep -v test_gpu_script.py | sort)  # not this script's own tests
run_step tests cuda tests "$PY" -m pytest -q -rs -p no:cacheprovider -k cuda --continue-on-collection-errors "${CUDA_TESTS[@]}"

# ---------------------------------------------------------------- the pair
PAIR=
SHARED_PAIR=${MVDESC_SHARED:-$ROOT/shared}/data/3dmatch/fragments/7-scenes-redkitchen
if [ -n "${GPU_CHECK_PAIR:-}" ]; then PAIR=$GPU_CHECK_PAIR; record pair given 0 "$PAIR"
elif [ -f "$SHARED_PAIR/cloud_bin_0.ply" ]; then PAIR=$SHARED_PAIR; record pair given 0 "$PAIR"
else
  run_step pair cuda pair mvdesc synth "$WORK/synth" --scenes 1 --fragments-per-scene 2 --seed 9001 --device "$DEVICE"
  [ -f "$WORK/synth/synth-s9001-0000/gt.log" ] && PAIR=$WORK/synth/synth-s9001-0000
fi

# ---------------------------------------------------------------- describe: CUDA against the CPU
describe_runs() {
  local cloud=$PAIR/cloud_bin_0.ply t0 t1 run dev prec k
  local runs=("cpu fp32" "cuda fp32" "cuda bf16")
  [ "$DEVICE" = cpu ] && runs=("cpu fp32" "cpu bf16")  # the dry run
  # the first process compiles the renderer's kernels (numba's cache): not timed
  mvdesc describe "$cloud" --num-keypoints 50 --seed 0 --out "$WORK/warm.npy" || return 1
  for run in "${runs[@]}"; do
    read -r dev prec <<<"$run"
    for k in 50 1000; do
      t0=$(date +%s.%N)
      mvdesc describe "$cloud" --num-keypoints $k --seed 0 --device "$dev" --precision "$prec" --engine torch \
        --out "$WORK/d-$dev-$prec-$k.npy" || return 1
      t1=$(date +%s.%N)
      echo "TIMING device=$dev precision=$prec keypoints=$k seconds=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.3f", b - a }')"
    done
  done
  "$PY" - "$WORK" "${runs[@]:1}" <<'EOF'
import sys
import numpy as np
work, runs = sys.argv[1], sys.argv[2:]
ref = np.load(f"{work}/d-cpu-fp32-1000.npy")  # the same sampled keypoints (--seed 0) in every run
for run in runs:
    dev, prec = run.split()
    d = np.load(f"{work}/d-{dev}-{prec}-1000.npy")
    c = (ref * d).sum(1) / np.linalg.norm(ref, axis=1) / np.linalg.norm(d, axis=1)
    print(f"COSINE device={dev} precision={prec} vs=cpu-fp32 median={np.median(c):.6f} min={c.min():.6f}")
EOF
}
export PAIR
export -f describe_runs
run_step describe "cuda pair" describe describe_runs

# ---------------------------------------------------------------- the training step on CUDA
train_runs() {
  local shared=$WORK/train-shared
  mkdir -p "$shared/data/3dmatch/fragments"
  ln -sfn "$(cd "$PAIR" && pwd)" "$shared/data/3dmatch/fragments/7-scenes-redkitchen"
  (cd "$WORK" && "$PY" -m benchmarks.train_step --shared "$shared" --device "$DEVICE" --repeats 2 --out "$OUT/train_step.json")
}
export -f train_runs
run_step train "cuda pair" train train_runs

# ---------------------------------------------------------------- register on CUDA (Open3D: ICP)
register_runs() {
  local t0 t1 dev
  for dev in cpu "$DEVICE"; do
    t0=$(date +%s.%N)
    mvdesc register "$PAIR/cloud_bin_1.ply" "$PAIR/cloud_bin_0.ply" --num-keypoints 1000 --seed 0 --device "$dev" \
      --json "$WORK/register-$dev.json" || return 1
    t1=$(date +%s.%N)
    echo "TIMING register device=$dev seconds=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.3f", b - a }')"
    "$PY" -m benchmarks.tools.compare_transform "$WORK/register-$dev.json" "$PAIR/gt.log" 0 1 || return 1
  done
}
export -f register_runs
run_step register "cuda open3d pair" register register_runs

# ---------------------------------------------------------------- summary
"$PY" - "$STEPS" "$OUT" <<'EOF'
import json, os, re, sys, time
steps_file, out = sys.argv[1:]
steps = []
for line in open(steps_file):
    name, status, secs, note = line.rstrip("\n").split("\t")
    steps.append({"step": name, "status": status, "seconds": float(secs), "note": note})
timings, cosines = [], []
log = os.path.join(out, "describe.log")
if os.path.exists(log):
    for line in open(log):
        if line.startswith(("TIMING", "COSINE")):
            kv = dict(re.findall(r"(\w+)=(\S+)", line))
            (timings if line.startswith("TIMING") else cosines).append(kv)
marginal = {}
for t in timings:
    marginal.setdefault((t["device"], t["precision"]), {})[int(t["keypoints"])] = float(t["seconds"])
per_kp = [{"device": d, "precision": p, "process_s_50": s[50], "process_s_1000": s[1000],
           "marginal_ms_per_keypoint": round(1000 * (s[1000] - s[50]) / 950, 2)}
          for (d, p), s in marginal.items() if {50, 1000} <= set(s)]
summary = {"date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "steps": steps, "describe": per_kp,
           "describe_cosine": cosines}
with open(os.path.join(out, "gpu_check.json"), "w") as f:
    json.dump(summary, f, indent=2)
for r in per_kp:
    print(f"describe {r['device']} {r['precision']}: {r['marginal_ms_per_keypoint']} ms per keypoint "
          f"(whole processes: {r['process_s_50']} s at 50, {r['process_s_1000']} s at 1000 keypoints)")
for c in cosines:
    print(f"descriptors {c['device']} {c['precision']} vs CPU fp32: cosine median {c['median']}, min {c['min']}")
print(f"wrote {os.path.join(out, 'gpu_check.json')}")
EOF
exit $FAILED
