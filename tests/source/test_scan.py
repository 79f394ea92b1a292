"""scan(): scenes found at every layout depth, incomplete scenes, duplicates."""

import os
import warnings
from pathlib import Path

import pytest

from jacquard_cl_gen.errors import JacquardWarning, SourceError
from jacquard_cl_gen.source import KINDS, Scene, scan, scene_paths

ID_A = "1a2b3c4d5e6f708192a3b4c5d6e7f801"
ID_B = "ffeeddccbbaa99887766554433221100"
ID_31 = "abcdef0123456789abcdef012345678"  # a dropped leading zero: 31 characters


def touch_scene(folder: Path, object_id: str, scene: int, skip=()):
    """Create the five (empty) files of a scene; scan only looks at names."""
    folder.mkdir(parents=True, exist_ok=True)
    for kind, path in scene_paths(folder, object_id, scene).items():
        if kind not in skip:
            path.write_bytes(b"")


def make_part(part: Path, objects: dict):
    for object_id, scenes in objects.items():
        for number in scenes:
            touch_scene(part / object_id, object_id, number)


def ids(scenes):
    return [s.sample_id for s in scenes]


def test_part_root_finds_scenes_sorted_with_paths(tmp_path):
    make_part(tmp_path / "Jacquard_Dataset_0", {ID_B: [1, 0], ID_A: [4, 2]})
    scenes = scan(tmp_path / "Jacquard_Dataset_0")
    assert ids(scenes) == [f"{ID_A}/2", f"{ID_A}/4", f"{ID_B}/0", f"{ID_B}/1"]
    first = scenes[0]
    assert first.object_id == ID_A and first.scene == 2
    folder = tmp_path / "Jacquard_Dataset_0" / ID_A
    assert first.rgb == folder / f"2_{ID_A}_RGB.png"
    assert first.stereo_depth == folder / f"2_{ID_A}_stereo_depth.tiff"
    assert list(first.files()) == list(KINDS)
    assert all(p.is_file() for p in first.files().values())
    assert first.folder == folder
    with pytest.raises(AttributeError):
        first.scene = 3  # frozen


def test_folder_of_parts_merged_and_samples_roots(tmp_path):
    parts = tmp_path / "parts"
    make_part(parts / "Jacquard_Dataset_0", {ID_A: [0, 1]})
    make_part(parts / "Jacquard_Dataset_11", {ID_B: [0]})
    assert ids(scan(parts)) == [f"{ID_A}/0", f"{ID_A}/1", f"{ID_B}/0"]
    merged = tmp_path / "merged"
    make_part(merged, {ID_A: [0], ID_B: [3]})
    assert ids(scan(merged)) == [f"{ID_A}/0", f"{ID_B}/3"]
    samples = tmp_path / "dl" / "Samples"
    make_part(samples, {ID_31: [0, 2]})
    # Root above Samples/ and Samples/ itself both work; 31-char ids are kept as is.
    assert ids(scan(tmp_path / "dl")) == [f"{ID_31}/0", f"{ID_31}/2"]
    assert scan(samples)[0].object_id == ID_31


def test_other_files_and_large_scene_numbers(tmp_path):
    make_part(tmp_path, {ID_A: [0, 12]})
    (tmp_path / ID_A / "readme.txt").write_text("x")
    (tmp_path / ID_A / f"0_{ID_A}_extra.png").write_bytes(b"")  # a richer release's file
    (tmp_path / "__MACOSX" / ID_A).mkdir(parents=True)
    (tmp_path / "__MACOSX" / ID_A / f"._0_{ID_A}_grasps.txt").write_bytes(b"")
    assert ids(scan(tmp_path)) == [f"{ID_A}/0", f"{ID_A}/12"]


def test_symlinked_merge_is_followed(tmp_path):
    make_part(tmp_path / "Jacquard_Dataset_0", {ID_A: [0]})
    merged = tmp_path / "merged"
    merged.mkdir()
    os.symlink(tmp_path / "Jacquard_Dataset_0" / ID_A, merged / ID_A)
    os.symlink(merged, merged / "loop")  # a cycle must not hang the walk
    assert ids(scan(merged)) == [f"{ID_A}/0"]


def test_incomplete_scene_warns_once_and_is_skipped(tmp_path):
    make_part(tmp_path, {ID_A: [0, 1]})
    touch_scene(tmp_path / ID_B, ID_B, 0, skip=("stereo_depth", "mask"))
    touch_scene(tmp_path / ID_B, ID_B, 2, skip=("grasps",))  # no grasps.txt at all
    with pytest.warns(JacquardWarning) as record:
        scenes = scan(tmp_path)
    assert ids(scenes) == [f"{ID_A}/0", f"{ID_A}/1"]
    messages = [str(w.message) for w in record if issubclass(w.category, JacquardWarning)]
    assert len(messages) == 1
    assert "2 incomplete" in messages[0]
    assert f"{ID_B}/0 (no stereo_depth.tiff, mask.png)" in messages[0]
    assert f"{ID_B}/2 (no grasps.txt)" in messages[0]


def test_incomplete_scene_error_names_it(tmp_path):
    make_part(tmp_path, {ID_A: [0]})
    touch_scene(tmp_path / ID_B, ID_B, 1, skip=("rgb",))
    with pytest.raises(SourceError, match=f"{ID_B}/1 \\(no RGB.png\\)"):
        scan(tmp_path, on_incomplete="error")
    with pytest.raises(ValueError):
        scan(tmp_path, on_incomplete="ignore")


def test_complete_scenes_give_no_warning(tmp_path):
    make_part(tmp_path, {ID_A: [0]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scan(tmp_path)


def test_duplicate_part_names_both_copies(tmp_path):
    make_part(tmp_path / "Jacquard_Dataset_0", {ID_A: [0]})
    make_part(tmp_path / "copy" / "Jacquard_Dataset_0", {ID_A: [0]})
    with pytest.raises(SourceError) as info:
        scan(tmp_path)
    message = str(info.value)
    assert f"{ID_A}/0 found twice" in message
    assert str(tmp_path / "Jacquard_Dataset_0" / ID_A) in message
    assert str(tmp_path / "copy" / "Jacquard_Dataset_0" / ID_A) in message


def test_missing_root_and_empty_root(tmp_path):
    with pytest.raises(SourceError, match="does not exist") as info:
        scan(tmp_path / "nowhere")
    assert str(tmp_path / "nowhere") in str(info.value)
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    with pytest.raises(SourceError, match="no Jacquard scenes") as info:
        scan(tmp_path / "empty")
    assert str(tmp_path / "empty") in str(info.value)
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(SourceError, match="not a folder"):
        scan(tmp_path / "file.txt")


def test_only_incomplete_scenes_is_an_error(tmp_path):
    touch_scene(tmp_path / ID_A, ID_A, 0, skip=("mask",))
    with pytest.warns(JacquardWarning):
        with pytest.raises(SourceError, match="no complete Jacquard scenes"):
            scan(tmp_path)


def test_file_named_for_another_object_is_ignored_with_warning(tmp_path):
    make_part(tmp_path, {ID_A: [0]})
    for path in scene_paths(tmp_path / ID_A, ID_B, 1).values():
        path.write_bytes(b"")
    with pytest.warns(JacquardWarning, match="differs from their folder name"):
        assert ids(scan(tmp_path)) == [f"{ID_A}/0"]


def test_scene_is_a_value():
    paths = scene_paths(Path("r") / ID_A, ID_A, 3)
    a = Scene(sample_id=f"{ID_A}/3", object_id=ID_A, scene=3, **paths)
    b = Scene(sample_id=f"{ID_A}/3", object_id=ID_A, scene=3, **paths)
    assert a == b and hash(a) == hash(b)
    assert a.files()["grasps"].name == f"3_{ID_A}_grasps.txt"


def test_tiny_sample_scans_and_loads(tiny_sample):
    """The generator's release read through the real reader, end to end."""
    from jacquard_cl_gen.source import (
        PAPER_CATEGORIES,
        load_scene,
        read_object_labels,
        resolve_categories,
    )

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a generated release is complete
        scenes = scan(tiny_sample)
    assert [(s.object_id, s.scene) for s in scenes] == sorted(
        (s.object_id, s.scene) for s in scenes
    )
    assert all(s.sample_id == f"{s.object_id}/{s.scene}" for s in scenes)
    part = sorted(tiny_sample.glob("Jacquard_Dataset_*"))[0]
    assert 0 < len(scan(part)) < len(scenes)
    data = load_scene(scenes[0])
    assert data.rgb.shape == (1024, 1024, 3) and data.depth.dtype.name == "float32"
    assert data.mask.max() == 255 and data.grasps.shape[1] == 5 and len(data.grasps) > 0
    labels = read_object_labels(tiny_sample / "metadata.csv")
    result = resolve_categories(PAPER_CATEGORIES, labels, {s.object_id for s in scenes})
    assert sorted(set(result.label.values())) == [0, 1, 2, 3, 4]
