"""No writer follows a link planted for it (issue 32, class 2), through the real CLI.

A temporary named ``<name>.tmp-<pid>`` can be planted for the coming pids: links there sent all
four outputs of a build (and ``recipes --copy``) into their targets. The build lock, a link,
FIFO or device at ``.jcl-build.lock``, was truncated or unlinked; ``train`` wrote through a
``timing/`` link; ``build --force`` replaced a link at an output name; ``sample --force``
removed a user's own release. Each must be refused in one line or written past, and nothing
outside the output folder may change: the targets of every link are compared before and after.
"""

import os
import shutil
import stat
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.support.limited_cli import assert_one_line, run_jcl
from tests.hostile.test_output_targets import private_device, snapshot
from tests.support.unprivileged import as_nobody, give, run_as_nobody, shared_folder

OUTPUTS = ("jacquard-cl-tiny.h5", "selection.csv", "croissant.json", "manifest.json")
AHEAD = 200  # pids planted for, beyond the last one given out
PRECIOUS = b"precious\n"


def jcl(*args, timeout=300):
    return run_jcl(args, memory=4 << 30, timeout=timeout, cwd=ROOT)


def build_args(sample, out, *extra):
    return (
        "build",
        ROOT / "recipes" / "tiny.yaml",
        "--jacquard-root",
        sample,
        "--metadata",
        sample / "metadata.csv",
        "--out",
        out,
        "--workers",
        "1",
        *extra,
    )


def next_pid() -> int:
    return int(Path("/proc/sys/kernel/ns_last_pid").read_text()) + 1


def victims(folder: Path, kind: str) -> dict:
    """One victim per output name outside the output folder: a file, a folder or a device."""
    folder.mkdir()
    made = {}
    for name in OUTPUTS:
        path = folder / name
        if kind == "file":
            path.write_bytes(PRECIOUS)
        elif kind == "folder":
            path.mkdir()
        else:
            private_device(path)
        made[name] = path
    return made


def state(path: Path):
    """What a victim is and holds (links not followed)."""
    info = os.lstat(path)
    content = path.read_bytes() if stat.S_ISREG(info.st_mode) else None
    listing = sorted(os.listdir(path)) if stat.S_ISDIR(info.st_mode) else None
    return snapshot(path), content, listing


def plant(out: Path, targets: dict, pattern: str) -> list:
    """Links at ``pattern.format(name=..., pid=...)`` in ``out`` for the next pids."""
    first = next_pid()
    planted = []
    for name, target in targets.items():
        for pid in range(first, first + AHEAD):
            link = out / pattern.format(name=name, pid=pid)
            link.symlink_to(target)
            planted.append(link)
    return planted


# -- the build lock -------------------------------------------------------------------------------
def _lock_link_to_file(lock, elsewhere):
    (elsewhere / "victim").write_bytes(PRECIOUS)
    lock.symlink_to(elsewhere / "victim")


def _lock_link_to_folder(lock, elsewhere):
    (elsewhere / "folder").mkdir()
    lock.symlink_to(elsewhere / "folder")


def _lock_hard_link(lock, elsewhere):
    (elsewhere / "victim").write_bytes(PRECIOUS)
    os.link(elsewhere / "victim", lock)


LOCKS = {
    "link to a file": (_lock_link_to_file, "is a symbolic link"),
    "link to a folder": (_lock_link_to_folder, "is a symbolic link"),
    "dangling link": (lambda lock, _: lock.symlink_to(lock.parent / "nowhere"), "symbolic link"),
    "hard link": (_lock_hard_link, "1 other name(s) (a hard link)"),
    "fifo": (lambda lock, _: os.mkfifo(lock), "is a FIFO (named pipe)"),
    "null device": (lambda lock, _: private_device(lock), "is a character device"),
}


@pytest.mark.parametrize("kind", list(LOCKS))
def test_a_lock_that_is_not_our_regular_file_is_refused_and_left_alone(tiny_sample, tmp_path, kind):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    lock = out / ".jcl-build.lock"
    make, words = LOCKS[kind]
    make(lock, elsewhere)
    before = snapshot(lock), {p.name: state(p) for p in elsewhere.iterdir()}
    proc = jcl(*build_args(tiny_sample, out))
    assert_one_line(proc, ".jcl-build.lock", words, "never opened through it")
    assert (snapshot(lock), {p.name: state(p) for p in elsewhere.iterdir()}) == before
    assert sorted(p.name for p in out.iterdir()) == [".jcl-build.lock"]


# -- temporaries planted for the coming pids ------------------------------------------------------
@pytest.mark.parametrize("kind", ["file", "folder", "device"])
def test_links_planted_at_the_temporaries_of_coming_pids_are_never_written_through(
    tiny_sample, tmp_path, kind
):
    out = tmp_path / "out"
    out.mkdir()
    targets = victims(tmp_path / "victims", kind)
    before = {name: state(path) for name, path in targets.items()}
    planted = plant(out, targets, "{name}.tmp-{pid}")
    proc = jcl(*build_args(tiny_sample, out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert {name: state(path) for name, path in targets.items()} == before
    assert all(link.is_symlink() for link in planted)  # not ours: never removed either
    assert run_jcl(("verify", out), memory=4 << 30, timeout=300).returncode == 0


def test_recipes_copy_never_writes_through_a_planted_temporary(tmp_path):
    dest = tmp_path / "mine"
    dest.mkdir()
    targets = victims(tmp_path / "victims", "file")
    plant(dest, {"tiny.yaml": targets["selection.csv"]}, ".{name}.tmp-{pid}")
    proc = jcl("recipes", "--copy", "tiny", dest)
    assert proc.returncode == 0, proc.stderr
    assert targets["selection.csv"].read_bytes() == PRECIOUS
    assert (dest / "tiny.yaml").read_bytes() == (ROOT / "recipes" / "tiny.yaml").read_bytes()


# -- links at output names and folders ------------------------------------------------------------
@pytest.mark.parametrize("name", ["selection.csv", "manifest.json", "jacquard-cl-tiny.h5"])
def test_build_force_refuses_a_link_at_an_output_name(build_dir, tiny_sample, tmp_path, name):
    out = tmp_path / "out"
    shutil.copytree(build_dir, out)
    victim = tmp_path / "victim"
    victim.write_bytes(PRECIOUS)
    (out / name).unlink()
    (out / name).symlink_to(victim)
    proc = jcl(*build_args(tiny_sample, out, "--force"))
    assert_one_line(proc, out / name, "is a symbolic link, not a regular file")
    assert (out / name).is_symlink() and victim.read_bytes() == PRECIOUS


@pytest.mark.parametrize("target", ["folder", "dangling"])
def test_train_refuses_a_timing_folder_that_is_a_link(build_dir, tmp_path, target):
    pytest.importorskip("torch", reason="jcl-gen train needs the [train] extra")
    elsewhere = tmp_path / "elsewhere"
    out = tmp_path / "run"
    out.mkdir()
    if target == "folder":
        elsewhere.mkdir()
    (out / "timing").symlink_to(elsewhere)
    proc = jcl(
        "train", build_dir, "-m", "finetune", "--quick", "--tasks", "1", "--threads", "1",
        "--weights", "none", "-o", out,
    )  # fmt: skip
    assert_one_line(proc, out / "timing", "is a symbolic link, not a folder of ours")
    assert not elsewhere.exists() or list(elsewhere.iterdir()) == []
    assert sorted(p.name for p in out.iterdir()) == ["timing"]


# -- sample --force replaces only what the generator marked ---------------------------------------
def test_sample_force_never_removes_a_users_release_that_looks_like_a_sample(tmp_path):
    release = tmp_path / "my-release"
    (release / "Jacquard_Dataset_3" / "obj").mkdir(parents=True)
    (release / "metadata.csv").write_text("my annotations\n")
    (release / "Jacquard_Dataset_3" / "obj" / "notes.txt").write_text("years of work\n")
    before = sorted(str(p.relative_to(release)) for p in release.rglob("*"))
    proc = jcl("sample", release, "--scale", "tiny", "--workers", "1", "--force")
    assert_one_line(proc, release, "no .jcl-sample mark", "--force only replaces an earlier sample")
    assert sorted(str(p.relative_to(release)) for p in release.rglob("*")) == before
    assert (release / "metadata.csv").read_text() == "my annotations\n"
    assert [p.name for p in tmp_path.iterdir()] == ["my-release"]  # no temporary left beside it


def test_sample_force_refuses_a_link_to_an_earlier_sample(tmp_path):
    earlier = tmp_path / "earlier"
    assert jcl("sample", earlier, "--scale", "tiny", "--workers", "1").returncode == 0
    before = sorted(str(p.relative_to(earlier)) for p in earlier.rglob("*"))
    link = tmp_path / "link"
    link.symlink_to(earlier)
    proc = jcl("sample", link, "--scale", "tiny", "--workers", "1", "--force")
    assert_one_line(proc, link, "is a symbolic link, not a folder")
    assert link.is_symlink()
    assert sorted(str(p.relative_to(earlier)) for p in earlier.rglob("*")) == before


# -- the same as an unprivileged user -------------------------------------------------------------
def test_an_unprivileged_build_writes_through_no_planted_link_either(tiny_sample, request):
    as_nobody()
    root = shared_folder(request)
    shutil.copytree(tiny_sample, root / "sample")
    out = root / "out"
    out.mkdir()
    targets = victims(root / "victims", "file")
    give(root)
    before = {name: state(path) for name, path in targets.items()}
    plant(out, targets, "{name}.tmp-{pid}")
    (out / ".jcl-build.lock").symlink_to(targets["manifest.json"])
    proc = run_as_nobody(*build_args(root / "sample", out))
    assert_one_line(proc, ".jcl-build.lock", "is a symbolic link")
    (out / ".jcl-build.lock").unlink()
    proc = run_as_nobody(*build_args(root / "sample", out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert {name: state(path) for name, path in targets.items()} == before
