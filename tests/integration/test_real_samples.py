"""The Jacquard sample archive: real release files, and recipes/jacquard-samples.yaml on its layout.

Real files: two objects of the official archive in ``../shared/jacquard-samples`` (skipped when
that folder is absent, as in a user's clone). The shipped recipe lists all ten objects of the
archive; it is built from a synthetic release rearranged exactly as the archive unpacks
(``Jacquard_Samples/Samples/<object>/<view>_<object>_<kind>``), read by the same reader.
"""

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main
from jacquard_cl_gen.recipe import load_recipe
from jacquard_cl_gen.source import load_scene, scan

ROOT = Path(__file__).resolve().parents[2]
# ../shared beside the project (the usual layout), or shared/ inside it (a copied checkout)
REAL = next(
    (
        p
        for p in (ROOT.parent / "shared" / "jacquard-samples", ROOT / "shared" / "jacquard-samples")
        if (p / "Samples").is_dir()
    ),
    ROOT.parent / "shared" / "jacquard-samples",
)
RECIPE = ROOT / "recipes" / "jacquard-samples.yaml"
needs_real = pytest.mark.skipif(
    not (REAL / "Samples").is_dir(), reason="../shared/jacquard-samples is absent"
)


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def archive_ids() -> list:
    """The ten object ids the shipped recipe lists, in label order."""
    return [spec.objects[0] for spec in load_recipe(RECIPE).categories]


@needs_real
def test_reader_on_real_lzw_files():
    scenes = scan(REAL)
    assert len(scenes) == 10 and {s.object_id for s in scenes} <= set(archive_ids())
    with open(scenes[0].perfect_depth, "rb") as handle:
        head = handle.read(4096)
    assert head[:2] in (b"II", b"MM")
    data = load_scene(scenes[0])
    assert data.rgb.shape == (1024, 1024, 3) and data.rgb.dtype == np.uint8
    assert data.depth.shape == (1024, 1024) and data.depth.dtype == np.float32
    assert np.isfinite(data.depth).all() and 0.5 < float(np.median(data.depth)) < 3.0  # metres
    assert set(np.unique(data.mask)) <= {0, 255} and data.mask.any()
    assert data.grasps.ndim == 2 and data.grasps.shape[1] == 5 and len(data.grasps) > 0


@needs_real
def test_build_and_verify_sources_on_real_files(tmp_path):
    """The two objects' categories of the shipped recipe, small: build, verify --sources, preview."""
    text = RECIPE.read_text()
    present = {s.object_id for s in scan(REAL)}
    keep = [
        line
        for line in text.splitlines()
        if "objects: [" not in line or any(o in line for o in present)
    ]
    text = "\n".join(keep).replace("image_size: 224", "image_size: 32")
    # the shipped shares, 0.6 / 0.2 / 0.2, of the 10 scenes: 6 / 2 / 2
    recipe = tmp_path / "two.yaml"
    recipe.write_text(text)
    out = tmp_path / "out"
    result = run("build", recipe, "--jacquard-root", REAL, "--out", out, "--workers", "1")
    assert result.exit_code == 0, result.output
    with h5py.File(out / "jacquard-cl-samples.h5", "r") as h5:
        assert h5["tasks/T5/train/rgb"].shape == (6, 32, 32, 3)
    result = run("verify", out, "--sources", REAL)
    assert result.exit_code == 0, result.output
    assert "source files" in result.output
    result = run("preview", out, "-o", tmp_path / "sheet.png")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "sheet.png").stat().st_size > 1000


def as_archive(release: Path, ids, target: Path, views=None) -> Path:
    """Objects of a synthetic release renamed and laid out as the sample archive unpacks.

    ``views``: ``{object id: n}`` keeps only the views ``0..n-1`` of those objects (a copy of
    the archive that misses some)."""
    objects = sorted({s.object_id: s for s in scan(release)}.items())
    samples = target / "Jacquard_Samples" / "Samples"
    for (old, scene), new in zip(objects, ids):
        folder = samples / new
        folder.mkdir(parents=True)
        for path in scene.grasps.parent.iterdir():
            if int(path.name.split("_")[0]) < (views or {}).get(new, 5):
                shutil.copyfile(path, folder / path.name.replace(f"_{old}_", f"_{new}_"))
    return target / "Jacquard_Samples"


@pytest.fixture(scope="module")
def archive(tiny_sample, tmp_path_factory) -> Path:
    return as_archive(tiny_sample, archive_ids(), tmp_path_factory.mktemp("archive"))


def test_shipped_recipe_builds_from_the_archive_layout(archive, tmp_path):
    samples = sorted(p.name for p in (archive / "Samples").iterdir())
    assert (
        samples == sorted(archive_ids())
        and len(list((archive / "Samples" / samples[0]).iterdir())) == 25
    )
    out = tmp_path / "out"
    # no --metadata: the recipe names every category by its object
    result = run("build", "jacquard-samples", "--jacquard-root", archive, "--out", out)
    assert result.exit_code == 0, result.output
    with h5py.File(out / "jacquard-cl-samples.h5", "r") as h5:
        assert {
            split: h5[f"tasks/T0/{split}/rgb"].shape[0] for split in ("train", "val", "test")
        } == {"train": 30, "val": 10, "test": 10}
        labels = h5["tasks/T0/test/label"][()]
    assert sorted(labels.tolist()) == list(range(10))  # one view of every object in test
    result = run("verify", out, "--sources", archive)
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    "views, totals",
    [
        # the copy circulating in a public repository: 48 scenes, one object with 3 views
        ({"1d7830c5d0322518d95aa859a460a9ec": 3}, (29, 10, 9)),
        ("all 3", (18, 6, 6)),
        ("all 1", (6, 2, 2)),
    ],
)
def test_shipped_recipe_builds_copies_of_the_archive_that_miss_views(
    tiny_sample, tmp_path, views, totals
):
    """Issue 32, class 7: the shipped recipe takes every view there is and splits by shares;
    one line says what was taken and how it was split."""
    if isinstance(views, str):
        views = dict.fromkeys(archive_ids(), int(views.split()[1]))
    archive = as_archive(tiny_sample, archive_ids(), tmp_path / "copy", views)
    scenes = sum(len(list(p.glob("*_grasps.txt"))) for p in (archive / "Samples").iterdir())
    assert scenes == sum(totals)
    out = tmp_path / "out"
    result = run("build", "jacquard-samples", "--jacquard-root", archive, "--out", out)
    assert result.exit_code == 0, result.output
    (line,) = [x for x in result.output.splitlines() if x.startswith("select: ")]
    assert f"every scene of each category: {scenes} (" in line
    train, val, test = totals
    assert (
        f"of the {scenes} scenes selected: train {train}, val {val}, test {test}" in result.output
    )
    with h5py.File(out / "jacquard-cl-samples.h5", "r") as h5:
        counts = tuple(h5[f"tasks/T9/{split}/label"].shape[0] for split in ("train", "val", "test"))
        labels = {split: h5[f"tasks/T0/{split}/label"][()].tolist() for split in ("train", "test")}
    assert counts == totals
    if totals == (29, 10, 9):  # the short object: two views to train, one to val, none to test
        short = archive_ids().index("1d7830c5d0322518d95aa859a460a9ec")
        assert labels["train"].count(short) == 2 and short not in labels["test"]
    result = run("verify", out, "--sources", archive)
    assert result.exit_code == 0, result.output


def test_objects_of_no_category_say_so(archive, tmp_path):
    recipe = tmp_path / "r.yaml"
    recipe.write_text(RECIPE.read_text().replace("1a9fa4c269cfcc1b738e43095496b061", "0000aaaa"))
    result = run("build", recipe, "--jacquard-root", archive, "--out", tmp_path / "out")
    assert result.exit_code == 2
    assert "found 0 scenes" in result.output or "1a9fa4c2" in result.output, result.output


def test_an_unprivileged_user_builds_a_copy_with_one_view_per_object(tiny_sample, request):
    import os
    import tempfile

    from tests.support.limited_cli import open_to_all, run_jcl, unprivileged_prefix

    prefix = unprivileged_prefix()
    base = Path(tempfile.mkdtemp(prefix="jcl-archive-"))  # not below pytest's root-only folder
    request.addfinalizer(lambda: shutil.rmtree(base, ignore_errors=True))
    archive = as_archive(tiny_sample, archive_ids(), base, dict.fromkeys(archive_ids(), 1))
    open_to_all(base)
    proc = run_jcl(
        # one worker: in-process (a worker process re-executes the interpreter, which may lie
        # where that user cannot reach it, as under root's home)
        ["build", "jacquard-samples", "--jacquard-root", archive, "--out", base / "out"]
        + ["--workers", "1"],
        memory=4 << 30,
        timeout=300,
        quiet=False,
        prefix=prefix,
        env={**os.environ, "HOME": str(base), "OMP_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "splits: 0.6 / 0.2 / 0.2 of the 10 scenes selected: train 6, val 2, test 2" in (
        proc.stdout + proc.stderr
    )
    assert (base / "out" / "jacquard-cl-samples.h5").stat().st_uid == 65534
