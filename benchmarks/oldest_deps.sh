#!/usr/bin/env bash
# Same pixels with the oldest numpy and OpenCV that pyproject.toml admits (not run in CI).
#
#   bash benchmarks/oldest_deps.sh            # from the repository root, with the project's venv active
#
# Makes a second virtual environment (default /tmp/jcl-oldest-deps, or $OLDEST_VENV) holding the
# floors of numpy and opencv-python-headless read from pyproject.toml (the other dependencies at their
# newest), then, with the repository's code on PYTHONPATH in both environments:
#   1. `jcl-gen sample --scale tiny` in each, and compares every file's sha256;
#   2. `recipes/tiny.yaml` built from one sample in each, and compares every stored array's sha256
#      (the manifests' "arrays"); file bytes may differ (another HDF5 / zlib) and are only reported.
# Exits 1 if anything that must be identical differs.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
NEW_PY=${NEW_PY:-python}
OLD_VENV=${OLDEST_VENV:-/tmp/jcl-oldest-deps}
WORK=$(mktemp -d /tmp/jcl-oldest-work.XXXXXX)
trap 'rm -rf "$WORK"' EXIT

read -r NUMPY_FLOOR OPENCV_FLOOR < <("$NEW_PY" - "$ROOT/pyproject.toml" <<'EOF'
import re, sys, tomllib
deps = tomllib.load(open(sys.argv[1], "rb"))["project"]["dependencies"]
floor = {re.split(r"[<>=!~ ]", d)[0]: re.search(r">=\s*([\w.]+)", d).group(1) for d in deps if ">=" in d}
print(floor["numpy"], floor["opencv-python-headless"])
EOF
)
echo "floors from pyproject.toml: numpy==$NUMPY_FLOOR opencv-python-headless==$OPENCV_FLOOR"
if [ ! -x "$OLD_VENV/bin/python" ]; then
    "$NEW_PY" -m venv "$OLD_VENV"
fi
"$OLD_VENV/bin/python" -m pip install -q "numpy==$NUMPY_FLOOR" "opencv-python-headless==$OPENCV_FLOOR" \
    h5py tqdm click pyyaml pillow deflate
OLD_PY="$OLD_VENV/bin/python"

versions='import numpy, cv2, h5py, zlib, deflate; print(f"numpy {numpy.__version__}, OpenCV {cv2.__version__}, h5py {h5py.__version__}, deflate {deflate.__version__}, zlib {zlib.ZLIB_RUNTIME_VERSION}")'
CLI='import sys; from jacquard_cl_gen.cli import main; sys.exit(main())'
status=0
for side in new old; do
    py=$NEW_PY; [ "$side" = old ] && py=$OLD_PY
    echo "$side: $(PYTHONPATH="$ROOT" "$py" -c "$versions")"
    PYTHONPATH="$ROOT" "$py" -c "$CLI" sample "$WORK/sample-$side" --scale tiny --seed 0 --workers 1 >/dev/null 2>&1
    PYTHONPATH="$ROOT" "$py" -c "$CLI" build "$ROOT/recipes/tiny.yaml" --jacquard-root "$WORK/sample-new" \
        --metadata "$WORK/sample-new/metadata.csv" --out "$WORK/build-$side" --workers 1 >/dev/null 2>&1
done

"$NEW_PY" - "$WORK" <<'EOF' || status=1
import hashlib, json, sys
from pathlib import Path
work = Path(sys.argv[1])

def tree(root):
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}

new, old = tree(work / "sample-new"), tree(work / "sample-old")
files = sorted(set(new) | set(old))
differ = [f for f in files if new.get(f) != old.get(f)]
print(f"sample: {len(files) - len(differ)} of {len(files)} files identical" + (f"; differ: {differ[:5]}" if differ else ""))
arrays = [json.loads((work / f"build-{s}" / "manifest.json").read_text())["arrays"] for s in ("new", "old")]
names = sorted(arrays[0])
bad = [n for n in names if arrays[0][n]["sha256"] != arrays[1].get(n, {}).get("sha256")]
print(f"build: {len(names) - len(bad)} of {len(names)} arrays identical" + (f"; differ: {bad}" if bad else ""))
h5 = [hashlib.sha256((work / f"build-{s}" / "jacquard-cl-tiny.h5").read_bytes()).hexdigest() for s in ("new", "old")]
print("build: .h5 file bytes " + ("identical" if h5[0] == h5[1] else "differ (HDF5 / libdeflate versions; arrays decide)"))
sys.exit(1 if differ or bad else 0)
EOF
exit $status
