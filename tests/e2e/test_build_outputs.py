"""The output folder of a build: one build at a time, unwritable places, a full disk.

Each case runs ``jcl-gen build`` in a subprocess (time-limited) and checks the promise: one
line, exit 2, and nothing half-written at the final paths (existing outputs kept intact).
"""

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import RECIPES

CLI = [sys.executable, "-c", "from jacquard_cl_gen.cli import main; main()"]
OUTPUTS = sorted(["jacquard-cl-tiny.h5", "manifest.json", "selection.csv", "croissant.json"])


def build_args(sample, out, recipe=RECIPES / "tiny.yaml", *extra):
    return CLI + [
        "-q",
        "build",
        str(recipe),
        "--jacquard-root",
        str(sample),
        "--metadata",
        str(sample / "metadata.csv"),
        "--out",
        str(out),
        "--workers",
        "1",
        *extra,
    ]


def run_build(sample, out, *extra, recipe=RECIPES / "tiny.yaml", preexec_fn=None, timeout=300):
    return subprocess.run(
        build_args(sample, out, recipe, *extra),
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=preexec_fn,
    )


def one_line_error(done, *words):
    assert done.returncode == 2, (done.returncode, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jcl-gen: error: "), done.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir())}


@pytest.fixture(scope="module")
def done_build(tiny_sample, tmp_path_factory):
    """A finished build folder (copied by tests that try to replace it)."""
    out = tmp_path_factory.mktemp("done") / "out"
    done = run_build(tiny_sample, out)
    assert done.returncode == 0, done.stderr
    return out


def test_a_second_build_into_a_busy_folder_fails_at_once(tiny_sample, tmp_path):
    out = tmp_path / "out"
    first = subprocess.Popen(
        build_args(tiny_sample, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        lock = out / ".jcl-build.lock"
        deadline = time.monotonic() + 120
        while not (
            lock.exists() and lock.read_text().strip() == str(first.pid)
        ):  # held: pid written after flock
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.02)
        # another recipe into the same folder: its .h5 would land beside the first one's manifest
        other = tmp_path / "other.yaml"
        other.write_text(
            (RECIPES / "tiny.yaml").read_text().replace("name: jacquard-cl-tiny", "name: other", 1)
        )
        started = time.monotonic()
        second = run_build(tiny_sample, out, recipe=other, timeout=60)
        seconds = time.monotonic() - started
        one_line_error(
            second, str(out), f"another build (process {first.pid}) is writing into this folder"
        )
        assert seconds < 20, "refused before reading any source"
        _, err = first.communicate(timeout=300)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert sorted(p.name for p in out.iterdir()) == OUTPUTS, "no lock file or temporary is left"
    verify = subprocess.run(CLI + ["verify", str(out)], capture_output=True, text=True, timeout=300)
    assert verify.returncode == 0, verify.stdout


def test_existing_build_is_never_replaced_without_force(tiny_sample, done_build):
    before = snapshot(done_build)
    one_line_error(run_build(tiny_sample, done_build), "already exists (use --force to replace it)")
    assert snapshot(done_build) == before


@pytest.mark.parametrize("name", ["jacquard-cl-tiny.h5", "manifest.json"])
@pytest.mark.parametrize("force", [False, True])
def test_an_output_path_that_is_a_folder(tiny_sample, tmp_path, name, force):
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    (out / name / "keep.txt").write_text("mine")
    done = run_build(tiny_sample, out, *(["--force"] if force else []))
    one_line_error(done, f"{out / name}: is a folder, not a build output")
    assert (
        sorted(p.name for p in out.iterdir()) == [name]
        and (out / name / "keep.txt").read_text() == "mine"
    )


def _read_only_folder(tmp_path):
    """A folder this process cannot write into: chmod for a normal user, a read-only mount for root."""
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return folder, lambda: folder.chmod(0o755)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        pytest.skip(f"root, and mounting a read-only tmpfs is not permitted: {done.stderr.strip()}")
    return folder, lambda: subprocess.run(["umount", str(folder)], check=True)


@pytest.mark.parametrize("inside", [False, True])
def test_read_only_out(tiny_sample, tmp_path, inside):
    folder, undo = _read_only_folder(tmp_path)
    try:
        out = folder / "new" if inside else folder
        what = "cannot create the output folder" if inside else "cannot write in the output folder"
        line = one_line_error(run_build(tiny_sample, out), str(out), what)
        assert "Read-only file system" in line or "Permission denied" in line
        assert list(folder.iterdir()) == []
    finally:
        undo()


def _limit_file_size(limit):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.parametrize("limit", [100_000, 2_000_000])
def test_file_size_limit_during_build_keeps_the_old_outputs(
    tiny_sample, done_build, tmp_path, limit
):
    """RLIMIT_FSIZE (any user): the HDF5 write fails early (100 kB) or near its end (2 MB of 2.3 MB)."""
    out = tmp_path / "out"
    out.mkdir()
    for name, content in snapshot(done_build).items():
        (out / name).write_bytes(content)
    before = snapshot(out)
    done = run_build(tiny_sample, out, "--force", preexec_fn=_limit_file_size(limit))
    one_line_error(done, "cannot write (File too large)", "removed its partial files")
    assert snapshot(out) == before


def test_full_disk_during_build(tiny_sample, tmp_path):
    """A 1 MiB tmpfs (needs root; skipped otherwise): ENOSPC while writing the HDF5 file."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"mount not permitted: {mounted.stderr.strip()}")
    try:
        out = disk / "out"
        one_line_error(
            run_build(tiny_sample, out),
            f"{out / 'jacquard-cl-tiny.h5'}: cannot write",
            "No space left on device",
        )
        assert list(disk.iterdir()) == [], "the --out folder the failed build created is removed"
        free = os.statvfs(disk)
        assert free.f_bfree == free.f_blocks, "every block given back"
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_manifest_json_stays_strict_and_lists_every_output(done_build):
    data = json.loads(
        (done_build / "manifest.json").read_text(), parse_constant=lambda c: pytest.fail(c)
    )
    assert sorted(data["outputs"]) == sorted(n for n in OUTPUTS if n != "manifest.json")
