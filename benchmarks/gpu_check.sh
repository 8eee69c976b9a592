#!/usr/bin/env bash
# One short GPU check (a few minutes): the scorer, the map ranking, the costmap, MPPI and
# MPPI on imagined frames in the loop on the GPU, tables in $OUT/gpu.md (or ./gpu.md). Uses the
# machine's own JAX when it sees a GPU; otherwise installs the CUDA build (needs the index).
#   bash benchmarks/gpu_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-.}/gpu.md"
py="${PYTHON:-python3}"
if ! "$py" -c "import jax, sys; sys.exit(0 if jax.default_backend() == 'gpu' else 1)" 2>/dev/null; then
  echo "no GPU backend in $py's JAX: installing jax[cuda12]" >&2
  "$py" -m pip install -q -U "jax[cuda12]"
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
# the project from this checkout, laid out as it installs (train/ as jaxrisk.train) without
# installing it: the machine may reach no index
site="$(mktemp -d)"
trap 'rm -rf "$site"' EXIT
cp -r jaxrisk "$site/jaxrisk" && cp -r train "$site/jaxrisk/train"
export PYTHONPATH="$site:$PWD/benchmarks${PYTHONPATH:+:$PYTHONPATH}" HF_HUB_OFFLINE=1 JAXRISK_COMPILATION_CACHE=off
"$py" benchmarks/bench_gpu.py --out "$out"
# the closed loop on imagined frames: replans/s and the split (a second table)
"$py" benchmarks/bench_imagined.py | tee -a "$out"
