#!/usr/bin/env bash
# The GPU check: one command on a machine with an NVIDIA GPU (never in CI), about 5 minutes.
#   bash benchmarks/gpu_check.sh
# 1. installs the project into .venv (scripts/setup.sh; PyPI's Linux torch wheel is the CUDA
#    build), 2. stops at once, saying so, when torch sees no CUDA device, 3. runs the tests
#    marked `cuda` (skipped on machines without one), 4. trains 2,000 steps on cuda and times
#    acting and detection (benchmarks/device_speed.py), printing train_sequences_per_s_cuda,
#    act_ms_cuda and detector_ms_cuda; the same figures on the CPU follow, for comparison.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}"
start=$(date +%s)
bash scripts/setup.sh
. .venv/bin/activate
python - <<'PY'
import sys
import torch
if not torch.cuda.is_available():
    sys.exit(f"gpu_check: torch {torch.__version__} sees no CUDA device; nothing to check here")
print(f"gpu_check: {torch.cuda.get_device_name(0)}, torch {torch.__version__}, CUDA {torch.version.cuda}")
PY
python -m pytest -m cuda tests -q -p no:cacheprovider
timeout 300 python benchmarks/device_speed.py --device cuda --steps 2000
timeout 120 python benchmarks/device_speed.py --device cpu --steps 20 --threads "$(nproc)"
echo "gpu_check_wall_s: $(( $(date +%s) - start ))"
