"""``jcl-gen preview`` (contact sheet) and ``jcl-gen info`` on the tiny build."""

import json

import cv2
import h5py
import numpy as np
from click.testing import CliRunner

from jacquard_cl_gen import __version__
from jacquard_cl_gen.builder import preview
from jacquard_cl_gen.cli import main
from jacquard_cl_gen.builder.store import read_strings


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_spread_indices():
    assert preview.spread_indices(8, 4).tolist() == [0, 2, 4, 6]
    assert preview.spread_indices(3, 10).tolist() == [0, 1, 2]
    assert preview.spread_indices(0, 5).size == 0
    assert preview.spread_indices(10, 3).tolist() == [0, 3, 6]


def test_draw_grasps_marks_jaws_and_sides():
    tile = np.zeros((100, 100, 3), np.uint8)
    # horizontal grasp: opening 40 along x, jaw 20 across -> jaws are the vertical sides at x = 30, 70
    preview.draw_grasps(tile, np.array([[50.0, 50.0, 0.0, 40.0, 20.0]]), factor=1.0)
    red = (tile[..., 2] > 150) & (tile[..., 1] < 100)
    green = (tile[..., 1] > 150) & (tile[..., 2] < 100)
    assert red[45:56, 28:33].any() and red[45:56, 68:73].any()
    assert not red[:, 40:60].any()
    assert green[38:43, 40:60].any() and green[58:63, 40:60].any()
    assert not (red | green)[:35].any() and not (red | green)[65:].any()


def test_contact_sheet(tiny_build, tmp_path):
    out = tmp_path / "sheet.png"
    result = run("preview", tiny_build.h5_path.parent, "-o", out, "--scenes", 3, "--split", "val")
    assert result.exit_code == 0, result.output
    assert not [p for p in tmp_path.iterdir() if p.name != "sheet.png"]
    sheet = cv2.cvtColor(cv2.imread(str(out)), cv2.COLOR_BGR2RGB)
    size = 64
    factor = -(-preview.MIN_TILE // size)
    tile = size * factor
    assert sheet.shape == (
        10 * tile + 9 * preview.GAP,
        preview.LABEL_WIDTH + 3 * (tile + preview.GAP),
        3,
    )
    with h5py.File(tiny_build.h5_path, "r") as h5:
        picks = preview.spread_indices(h5["tasks/T0/val/label"].shape[0], 3)
        for row, task_id in enumerate(json.loads(h5["tasks"].attrs["task_ids"])):
            top = row * (tile + preview.GAP)
            for col, index in enumerate(picks):
                left = preview.LABEL_WIDTH + col * (tile + preview.GAP) + preview.GAP
                drawn = sheet[top : top + tile, left : left + tile]
                source = np.repeat(
                    np.repeat(h5[f"tasks/{task_id}/val/rgb"][index], factor, 0), factor, 1
                )
                same = np.all(drawn == source, axis=-1)
                # the tile is this task's image of this scene, except where rectangles are drawn
                assert 0.5 < same.mean() < 1.0, (task_id, col, same.mean())


def test_preview_bad_split_and_folder(tiny_build, tmp_path):
    result = run("preview", tiny_build.h5_path, "-o", tmp_path / "missing" / "x.png")
    assert result.exit_code == 2 and "does not exist" in result.output


def test_info(tiny_build):
    result = run("info", tiny_build.h5_path.parent)
    assert result.exit_code == 0, result.output
    text = result.output
    with h5py.File(tiny_build.h5_path, "r") as h5:
        for task_id in json.loads(h5["tasks"].attrs["task_ids"]):
            assert f"  {task_id} " in text
            assert h5[f"tasks/{task_id}"].attrs["description"] in text
        classes = read_strings(h5["classes"])
        n_test = h5["tasks/T0/test/label"].shape[0]
        n_grasps = h5["tasks/T0/test/grasps"].shape[0]
    assert ", ".join(f"{i}={c}" for i, c in enumerate(classes)) in text
    assert f"test {n_test} scenes / {n_grasps} grasps" in text
    assert "0: T0 T1 T2 T3 T4 T5 T6 T7 T8 T9" in text
    assert "hdf5 " in text and "numpy " in text and f"jacquard-cl-gen {__version__}" in text
