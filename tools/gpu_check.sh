#!/bin/sh
# Check a GPU machine in one go (run from the repository root, with the package importable):
# CUDA kernels against the CPU, the fig06a quick classification on both, and CUDA speed.
# Prints a JSON report (also written to $OUT/gpu_check.json when $OUT is set) and exits with
# tools.gpu_check's code: 0 pass, 1 a check failed, 2 no CUDA device.
set -u
cd "$(dirname "$0")/.." || exit 2
export TI_SKIP_VERSION_CHECK=ON
PY=${PYTHON:-python3}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no nvidia-smi"
if ! "$PY" -c "import nonschw_ti" 2>/dev/null; then
  PYTHONPATH=$(pwd)
  export PYTHONPATH
fi
if ! ENABLE_TAICHI_HEADER_PRINT=false "$PY" -c "import taichi, numpy, google.protobuf, mcap" >/dev/null 2>&1; then
  echo "gpu_check: $PY lacks the package's dependencies; install it (pip install .) or set PYTHON=" >&2
  exit 2
fi
report="${OUT:-/tmp}/gpu_check.json"
"$PY" -m tools.gpu_check --json > "$report"
rc=$?
cat "$report"
exit $rc
