#!/bin/sh
# Check a GPU machine in one go (run from the repository root, with the package importable):
# CUDA kernels against the CPU, the fig06a quick classification on both, and CUDA speed.
# Prints a JSON report to stdout and a copy to $OUT/gpu_check.json when $OUT is set.
set -eu
cd "$(dirname "$0")/.."
export TI_SKIP_VERSION_CHECK=ON
PY=${PYTHON:-python3}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no nvidia-smi"
"$PY" -c "import nonschw_ti" 2>/dev/null || PYTHONPATH=$(pwd) && export PYTHONPATH
"$PY" -m tools.gpu_check --json | tee "${OUT:-/tmp}/gpu_check.json"
