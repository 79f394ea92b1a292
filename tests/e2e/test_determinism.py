"""Identical output on "other CPUs": the same build and sample with SIMD paths and threads changed.

Each variant runs in a subprocess whose environment turns off every instruction-set
extension numpy dispatches to at run time (computed from what numpy reports here,
so it works on any CPU, ARM included) and OpenCV's dispatched paths (from
``cv2.getCPUFeaturesLine()``), or changes the thread and worker counts. The stored
arrays (rgb, depth, mask, grasps, labels, ids) must hash the same in every variant
and as in the committed ``manifests/tiny-sample.json``; every file ``jcl-gen sample``
writes must have the same sha256.
"""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "recipes" / "tiny.yaml"
COMMITTED = ROOT / "manifests" / "tiny-sample.json"
CLI = "import sys; from jacquard_cl_gen.cli import main; sys.exit(main())"


def numpy_dispatched_features() -> list:
    """The features numpy dispatches to on this CPU beyond its baseline (what NPY_DISABLE_CPU_FEATURES takes)."""
    from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__

    return [f for f in __cpu_dispatch__ if __cpu_features__.get(f) and f not in __cpu_baseline__]


def opencv_dispatched_features() -> list:
    """OpenCV's run-time dispatched features on this CPU: marked ``*`` in its features line, named
    as that line writes them (which is what ``OPENCV_CPU_DISABLE`` takes)."""
    import cv2

    names = [
        word[1:].rstrip("?") for word in cv2.getCPUFeaturesLine().split() if word.startswith("*")
    ]
    return names + (
        ["FMA3"] if "AVX2" in names else []
    )  # FMA3 goes with AVX2, not listed on its own


def environment(simd: bool, threads: int) -> dict:
    env = dict(os.environ)
    for name in (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "OPENCV_FOR_THREADS_NUM",
    ):
        env[name] = str(threads)
    if not simd:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(numpy_dispatched_features())
        env["OPENCV_CPU_DISABLE"] = ",".join(opencv_dispatched_features())
    env["PYTHONHASHSEED"] = "0" if simd else "1"
    return env


def run_cli(args, env):
    proc = subprocess.run(
        [sys.executable, "-c", CLI, *map(str, args)],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


def array_hashes(manifest_path: Path) -> dict:
    arrays = json.loads(Path(manifest_path).read_text())["arrays"]
    return {path: record["sha256"] for path, record in arrays.items()}


def tree_digest(root: Path) -> dict:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


VARIANTS = {  # name: (SIMD on, threads, workers)
    "default": (True, 2, 1),
    "no-simd-1-thread": (False, 1, 1),
    "2-workers-2-threads": (True, 2, 2),
}


PROBE = """
import json, cv2
from numpy._core._multiarray_umath import __cpu_features__
print(json.dumps({"numpy": [k for k, on in __cpu_features__.items() if on], "opencv": cv2.getCPUFeaturesLine()}))
"""


def test_the_variant_really_turns_simd_off():
    """The subprocess environment switches off what this machine's numpy and OpenCV dispatch to."""
    proc = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, env=environment(False, 1)
    )
    assert proc.returncode == 0, proc.stderr
    probe = json.loads(proc.stdout)
    still_on = set(numpy_dispatched_features()) & set(probe["numpy"])
    assert not still_on, f"numpy still dispatches to {still_on}"
    starred = [w for w in probe["opencv"].split() if w.startswith("*")]
    assert all(w.endswith("?") for w in starred), probe["opencv"]


@pytest.fixture(scope="module")
def variant_builds(tiny_sample, tmp_path_factory):
    out = {}
    for name, (simd, threads, workers) in VARIANTS.items():
        folder = tmp_path_factory.mktemp(f"det-{name}")
        run_cli(
            [
                "build",
                TINY,
                "--jacquard-root",
                tiny_sample,
                "--metadata",
                tiny_sample / "metadata.csv",
                "--out",
                folder,
                "--workers",
                workers,
            ],
            environment(simd, threads),
        )
        out[name] = folder
    return out


def test_build_arrays_identical_across_simulated_cpus(variant_builds):
    hashes = {
        name: array_hashes(folder / "manifest.json") for name, folder in variant_builds.items()
    }
    reference = hashes["default"]
    assert sum(path.endswith("/rgb") for path in reference) == 3 * 10  # every task, every split
    for name, got in hashes.items():
        differ = sorted(path for path in reference if got.get(path) != reference[path])
        assert not differ, f"{name}: {differ}"


def test_build_file_bytes_identical_whatever_the_workers(variant_builds):
    digests = {
        name: hashlib.sha256((folder / "jacquard-cl-tiny.h5").read_bytes()).hexdigest()
        for name, folder in variant_builds.items()
    }
    assert digests["default"] == digests["2-workers-2-threads"]


def test_build_arrays_match_the_committed_manifest(variant_builds):
    committed = array_hashes(COMMITTED)
    got = array_hashes(variant_builds["no-simd-1-thread"] / "manifest.json")
    differ = sorted(path for path in committed if got.get(path) != committed[path])
    assert not differ, (
        f"arrays differ from {COMMITTED.name} (regenerate it, manifests/README.md): {differ}"
    )


def test_sample_files_identical_across_simulated_cpus(tiny_sample, tmp_path):
    """Every file of ``jcl-gen sample --scale tiny`` (made in-process, default SIMD, all workers)
    equals the same command's output with SIMD off on one worker."""
    other = tmp_path / "other"
    run_cli(
        ["sample", other, "--scale", "tiny", "--seed", "0", "--workers", "1"], environment(False, 1)
    )
    expected, got = tree_digest(tiny_sample), tree_digest(other)
    assert sorted(got) == sorted(expected)
    differ = sorted(name for name in expected if got[name] != expected[name])
    assert not differ, differ
