#!/usr/bin/env bash
# One method, one task, 224 px, on CUDA: seconds per epoch and images/s of the reference trainer.
#
# Usage (from the repository root, on a machine with a CUDA GPU and torch installed):
#   bash benchmarks/gpu_train.sh [METHOD] [EPOCHS]        # defaults: replay 3
# Environment: BUILD (default out-demo, built with `jcl-gen build recipes/default.yaml --sample`
# when missing), RESULTS (default a temporary folder), PYTHON (default python), JCL_GEN
# (default "$PYTHON -m jacquard_cl_gen.cli").
# Prints one line per epoch (from the result JSON) and the mean over epochs after the first
# (the first includes cuDNN warm-up). The full Table 1 costs about
# 10 methods x 3 orders x 10 tasks x 20 epochs x (seconds per epoch + evaluation).
set -euo pipefail
METHOD=${1:-replay}
EPOCHS=${2:-3}
PYTHON=${PYTHON:-python}
JCL_GEN=${JCL_GEN:-"$PYTHON -m jacquard_cl_gen.cli"}
BUILD=${BUILD:-out-demo}
RESULTS=${RESULTS:-$(mktemp -d)}

"$PYTHON" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'no CUDA device')"
if ! ls "$BUILD"/*.h5 >/dev/null 2>&1; then
  echo "building the demo sample into $BUILD (once)" >&2
  $JCL_GEN build recipes/default.yaml --sample --out "$BUILD"
fi
$JCL_GEN -q train "$BUILD" --method "$METHOD" --tasks 1 --epochs "$EPOCHS" --size 224 \
  --device cuda --workers "${WORKERS:-4}" -o "$RESULTS" >/dev/null
"$PYTHON" - "$RESULTS/$METHOD-order0.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
epochs = r["epochs"][0]
print(f"device: {r['device']}  torch {r['torch_version']}  method {r['method']}  size {r['size']}  "
      f"batch {r['config']['batch_size']}  train images {int(round(epochs[0]['images_per_second'] * epochs[0]['seconds']))}")
for e in epochs:
    print(f"epoch {e['epoch']}: {e['seconds']:.2f} s/epoch  {e['images_per_second']:.1f} images/s  "
          f"loss {e['loss']:.4f}  val 1-GA {100 * e['val']['one_grasp']:.1f}%")
steady = epochs[1:] or epochs
print(f"steady state: {sum(e['seconds'] for e in steady) / len(steady):.2f} s/epoch, "
      f"{sum(e['images_per_second'] for e in steady) / len(steady):.1f} images/s; "
      f"task wall time incl. validation and test {r['task_seconds'][0]:.1f} s")
PY
