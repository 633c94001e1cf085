#!/usr/bin/env bash
# The dense-model throughput benchmark on a GPU machine: benchmarks/bench_models.py with
# --device cuda (onnxruntime-gpu's CUDAExecutionProvider), then on the CPU for the side-by-side
# ratio. Needs the export extra (torch may be the CPU build: export runs on the CPU) and
# onnxruntime-gpu matching the machine's CUDA. Usage: benchmarks/gpu_check.sh [--config rd64]
set -euo pipefail
cd "$(dirname "$0")/.."
python -c "import onnxruntime as o, sys; p = o.get_available_providers(); print('providers:', p); sys.exit(0 if 'CUDAExecutionProvider' in p else 'no CUDAExecutionProvider: pip install onnxruntime-gpu')"
nvidia-smi --query-gpu=name,memory.total,utilization.gpu --format=csv || true
python benchmarks/bench_models.py --device cuda --frames 24 --batch 8 --repeats 3 "$@"
python benchmarks/bench_models.py --device cpu --frames 6 --batch 4 --repeats 1 "$@"
