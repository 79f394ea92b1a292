"""Bad input to ``jcl-gen build``: one line naming what and where, exit != 0, nothing at the outputs."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main
from jacquard_cl_gen.errors import JacquardWarning
from jacquard_cl_gen.source import scan

from tests.conftest import RECIPES, ROOT

TINY = RECIPES / "tiny.yaml"


def build_cli(root, out, *extra, recipe=TINY, metadata=None):
    metadata = metadata if metadata is not None else root / "metadata.csv"
    args = [
        "-q",
        "build",
        recipe,
        "--jacquard-root",
        root,
        "--metadata",
        metadata,
        "--out",
        out,
        "--workers",
        "1",
        *extra,
    ]
    return CliRunner().invoke(main, [str(a) for a in args])


def assert_one_line_error(result, out, *needles):
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jcl-gen: error: "), result.output
    for needle in needles:
        assert str(needle) in lines[0], (needle, lines[0])
    assert not out.exists() or not any(out.iterdir()), sorted(out.iterdir())


@pytest.fixture(scope="module")
def selected(tiny_build):
    """Scenes of the tiny build: {sample_id: class name}."""
    data = json.loads(tiny_build.manifest_path.read_text())
    return {s["sample_id"]: s["class"] for s in data["selection"]}


@pytest.fixture
def broken(tiny_sample, tmp_path, selected):
    """A private copy of the tiny sample and one selected scene of it, to break."""
    root = tmp_path / "jacquard"
    shutil.copytree(tiny_sample, root)
    sample_id = sorted(selected)[len(selected) // 2]
    scene = next(s for s in scan(root) if s.sample_id == sample_id)
    return root, scene


def test_missing_root(tmp_path, tiny_sample):
    out = tmp_path / "out"
    result = build_cli(tmp_path / "nope", out, metadata=tiny_sample / "metadata.csv")
    assert_one_line_error(result, out, tmp_path / "nope", "does not exist", "--jacquard-root")


def test_no_root_anywhere(tmp_path, tiny_sample, monkeypatch):
    monkeypatch.delenv("JACQUARD_ROOT", raising=False)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main,
        [
            "-q",
            "build",
            str(TINY),
            "--metadata",
            str(tiny_sample / "metadata.csv"),
            "--out",
            str(out),
        ],
    )
    assert_one_line_error(result, out, "--jacquard-root", "source.root", "$JACQUARD_ROOT")


def test_root_with_no_scenes(tmp_path, tiny_sample):
    empty, out = tmp_path / "empty", tmp_path / "out"
    empty.mkdir()
    assert_one_line_error(
        build_cli(empty, out, metadata=tiny_sample / "metadata.csv"),
        out,
        empty,
        "no Jacquard scene",
    )


def test_missing_metadata(tmp_path, tiny_sample):
    out = tmp_path / "out"
    result = build_cli(tiny_sample, out, metadata=tmp_path / "metadata.csv")
    assert_one_line_error(result, out, tmp_path / "metadata.csv", "--metadata")


def test_malformed_metadata(tmp_path, tiny_sample):
    bad, out = tmp_path / "metadata.csv", tmp_path / "out"
    bad.write_bytes(b"\x00\x01 this is not,a csv\n\xff\xfe")
    assert_one_line_error(build_cli(tiny_sample, out, metadata=bad), out, bad)


def test_category_short_of_scenes(broken, tmp_path, selected):
    root, scene = broken
    short = selected[scene.sample_id]
    for folder in {
        s.folder for s in scan(root) if s.sample_id in selected and selected[s.sample_id] == short
    }:
        shutil.rmtree(folder)
        break
    out = tmp_path / "out"
    assert_one_line_error(build_cli(root, out), out, short)


def test_corrupt_png(broken, tmp_path):
    root, scene = broken
    scene.rgb.write_bytes(scene.rgb.read_bytes()[:200] + b"garbage" * 50)
    out = tmp_path / "out"
    assert_one_line_error(build_cli(root, out), out, scene.rgb.name)


def test_truncated_tiff(broken, tmp_path):
    root, scene = broken
    data = scene.perfect_depth.read_bytes()
    scene.perfect_depth.write_bytes(data[: len(data) // 3])
    out = tmp_path / "out"
    assert_one_line_error(build_cli(root, out), out, scene.perfect_depth.name)


def test_wrong_image_size(broken, tmp_path):
    root, scene = broken
    cv2.imwrite(str(scene.rgb), np.zeros((512, 512, 3), np.uint8))
    out = tmp_path / "out"
    assert_one_line_error(build_cli(root, out), out, scene.rgb.name, "512")


def test_malformed_grasp_line(broken, tmp_path):
    root, scene = broken
    lines = scene.grasps.read_text().splitlines()
    lines.insert(2, "100.0;200.0;45.0;oops;20.0")
    scene.grasps.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert_one_line_error(build_cli(root, out), out, f"{scene.grasps.name}:3")


def test_empty_mask(broken, tmp_path):
    root, scene = broken
    cv2.imwrite(str(scene.mask), np.zeros((1024, 1024), np.uint8))
    out = tmp_path / "out"
    assert_one_line_error(build_cli(root, out), out, scene.mask.name, "empty")


@pytest.mark.parametrize(
    "old, new, needle",
    [
        (r"version: (.*)", r"version: \1\ncolour: red", "colour"),
        (r"image_size: \d+", "image_size: big", "image_size"),
        (r"family: wood", "family: lava", "tasks[0].background.family"),
        (r"image_size: \d+", "image_size: 4", "image_size"),
        (
            r"background: \{family: wood[^}\n]*\}",
            "background: {image: no-such-picture.png}",
            "no-such-picture.png",
        ),
    ],
)
def test_bad_recipe(tmp_path, tiny_sample, old, new, needle):
    text = TINY.read_text()
    assert re.search(old, text), old
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(re.sub(old, new, text, count=1))
    out = tmp_path / "out"
    assert_one_line_error(build_cli(tiny_sample, out, recipe=recipe), out, recipe.name, needle)


def test_output_exists_needs_force(tiny_build, tiny_sample, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    target = out / tiny_build.h5_path.name
    target.write_bytes(b"an older build")
    result = build_cli(tiny_sample, out)
    assert (
        result.exit_code == 2 and "already exists" in result.output and "--force" in result.output
    )
    assert target.read_bytes() == b"an older build"
    result = build_cli(tiny_sample, out, "--force")
    assert result.exit_code == 0, result.output
    assert target.read_bytes() == tiny_build.h5_path.read_bytes()
    names = {p.name for p in out.iterdir()}
    assert {target.name, "manifest.json"} <= names and not any("tmp" in n for n in names), names


def test_interrupt_half_way_leaves_nothing(tiny_sample, tmp_path, monkeypatch):
    from jacquard_cl_gen.builder import worker

    real, calls = worker.render_prepared, []

    def interrupted(job, prepared, settings):
        calls.append(job.sample_id)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(job, prepared, settings)

    monkeypatch.setattr(
        worker, "render_prepared", interrupted
    )  # the render of one scene (main thread)
    out = tmp_path / "out"
    result = build_cli(tiny_sample, out)
    assert result.exit_code == 130 and len(calls) == 5
    assert not out.exists(), "the --out folder the build created stays only if it was used"


SLOW_BUILD = textwrap.dedent("""
    import sys, time
    from jacquard_cl_gen.builder import worker
    real = worker.render_prepared
    def slow(job, prepared, settings):
        time.sleep(0.25)
        return real(job, prepared, settings)
    worker.render_prepared = slow
    from jacquard_cl_gen.cli import main
    sys.exit(main(sys.argv[1:]))
""")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_killed_build_leaves_nothing(tiny_sample, tmp_path, sig):
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-c",
        SLOW_BUILD,
        "-q",
        "build",
        str(TINY),
        "--jacquard-root",
        str(tiny_sample),
        "--metadata",
        str(tiny_sample / "metadata.csv"),
        "--out",
        str(out),
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 60
    while not (out.is_dir() and any(f".tmp-{proc.pid}-" in p.name for p in out.iterdir())):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.5)
    os.kill(proc.pid, sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert "interrupted" in stderr
    assert not out.exists(), sorted(out.iterdir())


def test_scene_without_grasps_is_left_out_with_a_warning(broken, tmp_path):
    root, scene = broken
    scene.grasps.write_text("\n\n")
    out = tmp_path / "out"
    with pytest.warns(
        JacquardWarning, match=f"1 scenes have no grasp and are left out: {scene.sample_id}"
    ):
        result = build_cli(root, out)
    assert result.exit_code == 0, result.output
    data = json.loads((out / "manifest.json").read_text())
    assert data["excluded"]["no_grasps"] == [scene.sample_id]
    assert scene.sample_id not in {s["sample_id"] for s in data["selection"]}
