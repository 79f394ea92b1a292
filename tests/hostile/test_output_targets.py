"""No output replaces what is not a regular file (issue 25, class 2), through the real CLI.

A rename replaces whatever has the target's name: as root, ``-o /dev/null`` would replace
``/dev/null``. Every writer (score, predict, preview, report, train, sample, build) must refuse a
device node, FIFO, socket, folder or symbolic link at an output path in one line, exit 2, and
leave it as it was. The device nodes here are private ones made with ``os.mknod`` in a
temporary folder (major 1, minor 7 is what ``/dev/full`` is): the machine's own are never named.
"""

import os
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from jacquard_cl_gen.errors import JclError, PredictionError
from jacquard_cl_gen.fileio import atomic_write, output_folder

from tests.conftest import ROOT
from tests.support.limited_cli import assert_one_line, run_jcl

MEMORY = 3 << 30
TIMEOUT = 120
REPORT_DATA = Path(__file__).parents[1] / "support" / "data" / "report"
FULL = (1, 7)  # the numbers of /dev/full: writes fail with ENOSPC, as a full disk would


def jcl(*args, **popen):
    return run_jcl(args, memory=MEMORY, timeout=TIMEOUT, cwd=ROOT, **popen)


def private_device(path: Path) -> Path:
    """A character device node of our own at ``path`` (skip where we may not make one)."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(*FULL))
    except PermissionError:
        pytest.skip("cannot create device nodes here (not root, or a user namespace)")
    return path


def _fifo(path):
    os.mkfifo(path)


def _socket(path):
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    server.close()  # the socket file stays


def _folder(path):
    path.mkdir()
    (path / "keep.txt").write_text("mine\n")


def _link(path):
    outside = path.parent / "outside"
    outside.mkdir(exist_ok=True)
    (outside / "target.txt").write_text("not yours\n")
    path.symlink_to(outside / "target.txt")


def _dangling(path):
    path.symlink_to(path.parent / "nowhere" / "x")


MAKERS = {
    "device": private_device,
    "fifo": _fifo,
    "socket": _socket,
    "folder": _folder,
    "symlink": _link,
    "dangling link": _dangling,
}
WORDS = {
    "device": "is a character device",
    "fifo": "is a FIFO (named pipe)",
    "socket": "is a socket",
    "folder": "is a folder",
    "symlink": "is a symbolic link",
    "dangling link": "is a symbolic link",
}


def snapshot(path: Path):
    """What is at ``path`` (links not followed), to compare before and after."""
    info = os.lstat(path)
    content = os.readlink(path) if stat.S_ISLNK(info.st_mode) else None
    return stat.S_IFMT(info.st_mode), info.st_ino, info.st_rdev, content


def assert_untouched(path: Path, before):
    assert snapshot(path) == before
    leftovers = [p.name for p in path.parent.iterdir() if ".tmp-" in p.name]
    assert leftovers == [], leftovers
    if path.is_symlink() and path.exists():
        assert path.read_text() == "not yours\n"


@pytest.fixture(scope="module")
def predictions(tiny_build, tmp_path_factory):
    """Ground-truth grasp rows of the first task, as a predictions file."""
    from jacquard_cl_gen import data
    from jacquard_cl_gen.score import write_predictions

    build = tiny_build.h5_path
    task = data.tasks(build)[0]
    with data.load(build, task, "test") as split:
        rows = [split.grasps(n) for n in range(len(split))]
    return write_predictions(tmp_path_factory.mktemp("pred") / "p.h5", {task: {"grasps": rows}})


@pytest.mark.parametrize("kind", list(MAKERS))
def test_score_output_never_replaces_what_is_not_a_regular_file(
    tiny_build, predictions, tmp_path, kind
):
    target = tmp_path / "devs" / "s.json"
    target.parent.mkdir()
    MAKERS[kind](target)
    before = snapshot(target)
    proc = jcl("score", tiny_build.h5_path.parent, predictions, "-o", target)
    if kind == "folder":  # click's own check (dir_okay=False), in our one line
        assert_one_line(proc, target, "is a directory", "jcl-gen score --help")
    else:
        assert_one_line(proc, target, WORDS[kind], "nothing was written")
    assert_untouched(target, before)


def test_score_still_replaces_its_own_regular_file(tiny_build, predictions, tmp_path):
    target = tmp_path / "s.json"
    target.write_text("old\n")
    proc = jcl("score", tiny_build.h5_path.parent, predictions, "-o", target)
    assert proc.returncode == 0, proc.stderr
    assert target.read_text().startswith("{") and stat.S_ISREG(os.lstat(target).st_mode)


@pytest.mark.parametrize("command", ["preview", "predict"])
@pytest.mark.parametrize("kind", ["device", "fifo", "symlink"])
def test_preview_and_predict_refuse_before_any_work(tiny_build, tmp_path, command, kind):
    if command == "predict":
        pytest.importorskip("torch", reason="predict needs the [train] extra")
    target = tmp_path / ("sheet.png" if command == "preview" else "p.h5")
    MAKERS[kind](target)
    before = snapshot(target)
    build = tiny_build.h5_path.parent
    if command == "preview":
        proc = jcl("preview", build, "-o", target)
    else:
        weights = tmp_path / "w.weights.pt"
        weights.write_bytes(b"never read: the output is checked first")
        proc = jcl("predict", build, weights, "-o", target)
    assert_one_line(proc, target, WORDS[kind])
    assert_untouched(target, before)


@pytest.mark.parametrize("kind", ["device", "fifo", "symlink", "folder"])
def test_report_refuses_an_output_that_is_not_a_regular_file(tmp_path, kind):
    out = tmp_path / "report"
    out.mkdir()
    target = out / "table1.csv"
    MAKERS[kind](target)
    before = snapshot(target)
    proc = jcl("report", REPORT_DATA, "-o", out)
    assert_one_line(proc, target, WORDS[kind])
    assert_untouched(target, before)


def test_report_and_train_refuse_a_folder_that_is_a_device(tmp_path):
    node = private_device(tmp_path / "node")
    before = snapshot(node)
    assert_one_line(
        jcl("report", REPORT_DATA, "-o", node), node, "is a character device, not a folder"
    )
    assert snapshot(node) == before
    pytest.importorskip("torch")
    assert_one_line(
        jcl("train", tmp_path, "--method", "finetune", "--quick", "-o", node),
        node,
        "is a character device, not a folder",
    )
    assert snapshot(node) == before


@pytest.mark.parametrize(
    "name", ["finetune-order0.json", ".finetune-order0.ckpt", "finetune-order0.weights.pt"]
)
def test_train_refuses_an_output_over_a_device_before_training(tiny_build, tmp_path, name):
    pytest.importorskip("torch")
    out = tmp_path / "res"
    out.mkdir()
    node = private_device(out / name)
    before = snapshot(node)
    proc = jcl(
        "train",
        tiny_build.h5_path.parent,
        "--method",
        "finetune",
        "--quick",
        "--threads",
        "1",
        "--tasks",
        "1",
        "-o",
        out,
    )
    assert_one_line(proc, node, "is a character device")
    assert_untouched(node, before)


@pytest.mark.parametrize("kind", ["device", "fifo", "symlink"])
def test_sample_refuses_a_target_that_is_not_a_folder(tmp_path, kind):
    target = tmp_path / "jacquard"
    if kind == "symlink":
        (tmp_path / "elsewhere").mkdir()
        target.symlink_to(tmp_path / "elsewhere")
    else:
        MAKERS[kind](target)
    before = snapshot(target)
    proc = jcl("sample", target, "--scale", "tiny", "--workers", "1", "--force")
    assert_one_line(proc, target, WORDS[kind])
    assert snapshot(target) == before
    assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == []


def test_sample_force_replaces_only_an_earlier_sample(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work\n")
    proc = jcl("sample", mine, "--scale", "tiny", "--workers", "1", "--force")
    assert_one_line(proc, mine, "--force only replaces an earlier sample")
    assert (mine / "thesis.tex").read_text() == "years of work\n"


@pytest.mark.parametrize("name", ["jacquard-cl-tiny.h5", "manifest.json"])
def test_build_refuses_a_device_at_an_output(tiny_sample, tmp_path, name):
    out = tmp_path / "out"
    out.mkdir()
    node = private_device(out / name)
    before = snapshot(node)
    proc = jcl(
        "build",
        ROOT / "recipes" / "tiny.yaml",
        "--jacquard-root",
        tiny_sample,
        "--metadata",
        tiny_sample / "metadata.csv",
        "--out",
        out,
        "--workers",
        "1",
        "--force",
    )
    assert_one_line(proc, node, "not a regular file")
    assert snapshot(node) == before


# -- the one atomic write, as a library function ------------------------------------------------


@pytest.mark.parametrize("kind", list(MAKERS))
def test_atomic_write_refuses_and_raises_the_callers_error(tmp_path, kind):
    target = tmp_path / "out.h5"
    MAKERS[kind](target)
    before = snapshot(target)
    with pytest.raises(PredictionError, match="nothing was written"):
        atomic_write(target, lambda tmp: tmp.write_bytes(b"x"), "predictions file", PredictionError)
    assert_untouched(target, before)


def test_atomic_write_never_writes_through_a_link_at_its_temporary_name(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    target = tmp_path / "out.json"
    planted = [f".out.json.tmp-{os.getpid()}", f".out.json.tmp-{os.getpid() + 1}"]
    for name in planted:  # at our temporary's name of earlier versions, and a coming pid's
        (tmp_path / name).symlink_to(victim)
    atomic_write(target, lambda tmp: tmp.write_bytes(b"{}\n"), "scores")
    assert victim.read_text() == "precious\n" and target.read_bytes() == b"{}\n"
    # the planted links are not ours: neither followed nor removed
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["out.json", "victim.txt", *planted]
    )


def test_stale_temporaries_are_removed_by_one_rule_for_files_and_builds(tmp_path):
    # fileio's hidden temporaries (atomic_write) and a build folder's (no prefix): the same rule
    from jacquard_cl_gen.builder.outdir import OutputFolder
    from jacquard_cl_gen.fileio import remove_stale_temporaries_in

    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = [f".a.h5.tmp-{dead}-0123456789ab", f".a.h5.tmp-{dead}"]  # new and old naming
    kept = [
        f".a.h5.tmp-{os.getpid()}-0123456789ab",  # this process's own
        f".b.txt.tmp-{dead}",  # another output's
        f"a.h5.tmp-{dead}-0123456789ab",  # a build's (no prefix): not a hidden temporary
    ]
    for name in stale + kept:
        (tmp_path / name).write_text("half")
    (tmp_path / f".a.h5.tmp-{dead}-ffffffffffff").symlink_to(tmp_path / "victim")
    (tmp_path / f".a.h5.tmp-{dead}-eeeeeeeeeeee").mkdir()  # never ours: a folder, a link
    removed = remove_stale_temporaries_in(tmp_path, ["a.h5"])
    assert removed == sorted(tmp_path / name for name in stale)
    folder = OutputFolder(tmp_path, ["a.h5"]).acquire()
    folder.release()
    assert folder.removed_stale == [tmp_path / f"a.h5.tmp-{dead}-0123456789ab"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        kept[:2] + [f".a.h5.tmp-{dead}-ffffffffffff", f".a.h5.tmp-{dead}-eeeeeeeeeeee"]
    )


def test_atomic_write_removes_a_dead_processs_temporary_and_its_own_on_failure(tmp_path):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = tmp_path / f".out.json.tmp-{dead}"
    stale.write_text("half")

    def fail(tmp):
        tmp.write_bytes(b"partial")
        raise OSError(28, "No space left on device")

    with pytest.raises(JclError, match="No space left on device"):
        atomic_write(tmp_path / "out.json", fail, "scores")
    assert list(tmp_path.iterdir()) == []


def test_output_folder_is_removed_when_the_run_fails_before_writing(tmp_path):
    out = tmp_path / "a" / "b"
    with pytest.raises(RuntimeError):
        with output_folder(out, "results"):
            raise RuntimeError("failed early")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError):
        with output_folder(out, "results"):
            (out / "partial.json").write_text("{}")
            raise RuntimeError("failed late")
    assert (out / "partial.json").exists()


# -- as an unprivileged user (a shared, world-writable results folder) --------------------------


def _as_nobody():
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run a command as an unprivileged user")
    return ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", "--"]


def test_unprivileged_user_cannot_replace_a_device_in_a_shared_folder():
    prefix = _as_nobody()
    shared = Path(tempfile.mkdtemp(prefix="jcl-shared-"))
    try:
        shared.chmod(0o777)
        node = private_device(shared / "table1.md")
        before = snapshot(node)
        data = shared / "results"
        shutil.copytree(REPORT_DATA, data)
        for path in [data, *data.iterdir()]:
            path.chmod(0o755 if path.is_dir() else 0o644)
        probe = subprocess.run(
            prefix + [sys.executable, "-c", "import jacquard_cl_gen"],
            capture_output=True,
            text=True,
            cwd=shared,
        )
        if probe.returncode != 0:
            pytest.skip("the package is not readable by an unprivileged user here")
        cmd = prefix + [
            sys.executable,
            "-c",
            "from jacquard_cl_gen.cli import main; main()",
            "-q",
            "report",
            str(data),
            "-o",
            str(shared),
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, cwd=shared)
        assert_one_line(proc, node, "is a character device")
        assert snapshot(node) == before
        assert [p.name for p in shared.iterdir() if ".tmp-" in p.name] == []
    finally:
        shutil.rmtree(shared, ignore_errors=True)
