"""Shared fixtures: real Jacquard-layout files from the generator, real builds."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RECIPES = ROOT / "recipes"


@pytest.fixture(scope="session")
def tiny_sample(tmp_path_factory) -> Path:
    """A tiny synthetic Jacquard release (exact layout + metadata.csv), made once per session."""
    from jacquard_cl_gen.sample import generate_sample

    out = tmp_path_factory.mktemp("tiny-sample") / "jacquard"
    generate_sample(out, scale="tiny", seed=0)
    return out


@pytest.fixture(scope="session")
def tiny_build(tiny_sample, tmp_path_factory):
    """``recipes/tiny.yaml`` built from the tiny sample; returns the BuildResult."""
    from jacquard_cl_gen.builder import build

    out = tmp_path_factory.mktemp("tiny-build") / "out"
    return build(
        RECIPES / "tiny.yaml",
        out,
        jacquard_root=tiny_sample,
        metadata=tiny_sample / "metadata.csv",
        workers=1,
    )


@pytest.fixture(scope="session")
def build_dir(tiny_build) -> Path:
    """The folder of the tiny build (what the CLI is given)."""
    return tiny_build.h5_path.parent


@pytest.fixture(scope="session")
def quick_run(build_dir, tmp_path_factory):
    """``jcl-gen train --quick`` of fine-tuning on two tasks of the tiny build (32 px), weights
    after each task too: ``(folder, result dict)``. Shared: tests only read it."""
    import json
    import subprocess
    import sys

    pytest.importorskip("torch")
    out = tmp_path_factory.mktemp("quick-run")
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "from jacquard_cl_gen.cli import main; main()",
            "-q",
            "train",
            str(build_dir),
            "--method",
            "finetune",
            "--quick",
            "--tasks",
            "2",
            "--threads",
            "1",
            "--weights",
            "tasks",
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert done.returncode == 0, done.stderr
    return out, json.loads((out / "finetune-order0.json").read_text())


@pytest.fixture(scope="module")
def torch_one_thread():
    """Torch on one thread: on 2 shared cores one thread trains the tiny nets ~10x faster."""
    torch = pytest.importorskip("torch")
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
