#!/usr/bin/env bash
# One method, one task, 224 px, on CUDA: seconds per epoch and images/s of the reference trainer,
# fp32 (the baseline) and with the speed switches, in one run, and their ratio.
#
# Usage (from the repository root, on a machine with a CUDA GPU and torch installed):
#   bash benchmarks/gpu_train.sh [METHOD] [EPOCHS]        # defaults: replay 3
# Environment: BUILD (default out-demo, built with `jcl-gen build recipes/default.yaml --sample`
# when missing), RESULTS (default a temporary folder), PYTHON (default python), JCL_GEN
# (default jcl-gen), WORKERS (4), DEVICE (cuda), SIZE (224), and the switches of the fast run, the
# same options as `jcl-gen train` (docs/training.md, "Speed switches"):
#   SWITCHES (default "--precision bf16 --channels-last --cache"; add --compile to try it).
# Prints one line per epoch (from the result JSONs) and the mean over epochs after the first
# (the first includes cuDNN warm-up and compilation). The full Table 1 costs about
# 10 methods x 3 orders x 10 tasks x 20 epochs x (seconds per epoch + evaluation).
set -euo pipefail
METHOD=${1:-replay}
EPOCHS=${2:-3}
PYTHON=${PYTHON:-python}
JCL_GEN=${JCL_GEN:-jcl-gen}
DEVICE=${DEVICE:-cuda}    # DEVICE=cpu SIZE=32 BUILD=<tiny build> checks the script without a GPU
SIZE=${SIZE:-224}
BUILD=${BUILD:-out-demo}
RESULTS=${RESULTS:-$(mktemp -d)}
SWITCHES=${SWITCHES:-"--precision bf16 --channels-last --cache"}

if [ "$DEVICE" != cpu ]; then
  "$PYTHON" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'no CUDA device')"
fi
if ! ls "$BUILD"/*.h5 >/dev/null 2>&1; then
  echo "building the demo sample into $BUILD (once)" >&2
  $JCL_GEN build recipes/default.yaml --sample --out "$BUILD"
fi
for run in fp32 fast; do
  extra=""
  [ "$run" = fast ] && extra=$SWITCHES
  # shellcheck disable=SC2086  # SWITCHES is a list of options
  $JCL_GEN -q train "$BUILD" --method "$METHOD" --tasks 1 --epochs "$EPOCHS" --size "$SIZE" \
    --device "$DEVICE" --workers "${WORKERS:-4}" --weights none $extra -o "$RESULTS/$run" >/dev/null
done
"$PYTHON" - "$RESULTS/fp32/$METHOD-order0.json" "$RESULTS/fast/$METHOD-order0.json" "$SWITCHES" <<'PY'
import json, os, sys
steady = {}
for label, path in (("fp32", sys.argv[1]), (sys.argv[3], sys.argv[2])):
    r = json.load(open(path))
    # wall times live in the timing file beside the result (timing/<name>.json)
    timing = json.load(open(os.path.join(os.path.dirname(path), r["timing"])))
    epochs = [{**e, **t} for e, t in zip(r["epochs"][0], timing["epochs"][0])]
    print(f"[{label}] device: {r['device']}  torch {r['torch_version']}  method {r['method']}  "
          f"size {r['size']}  batch {r['config']['batch_size']}  precision {r['config'].get('precision', 'fp32')}")
    for e in epochs:
        print(f"  epoch {e['epoch']}: {e['seconds']:.2f} s/epoch  {e['images_per_second']:.1f} images/s  "
              f"loss {e['loss']:.4f}  val 1-GA {100 * e['val']['one_grasp']:.1f}%")
    rest = epochs[1:] or epochs
    steady[label] = sum(e["seconds"] for e in rest) / len(rest)
    print(f"  steady state: {steady[label]:.2f} s/epoch, "
          f"{sum(e['images_per_second'] for e in rest) / len(rest):.1f} images/s; "
          f"task wall time incl. validation and test {timing['task_seconds'][0]:.1f} s")
fast = [k for k in steady if k != "fp32"][0]
print(f"speed-up of '{fast}' over fp32: {steady['fp32'] / steady[fast]:.2f}x per epoch")
PY
