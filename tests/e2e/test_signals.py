"""Stopping a build: signals to the whole process group, ``kill -9``, and what is left behind.

Every build runs in a subprocess, in its own session (as under ``timeout``, systemd, Slurm or
``docker stop``, which signal the whole group), with timeouts so that a hang fails the test
instead of blocking the suite.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import RECIPES

CLI = [sys.executable, "-c", "from jacquard_cl_gen.cli import main; main()"]
#: long enough for a build of the tiny recipe at 1024 px to be stopped in the middle
STOP_TIMEOUT = 30


@pytest.fixture(scope="module")
def big_recipe(tmp_path_factory):
    """``recipes/tiny.yaml`` at 1024 px: a build of a few seconds per scene batch."""
    path = tmp_path_factory.mktemp("recipe") / "tiny-1024.yaml"
    text = (RECIPES / "tiny.yaml").read_text()
    assert "\nimage_size: 64 " in text
    path.write_text(text.replace("\nimage_size: 64 ", "\nimage_size: 1024 ", 1))
    return path


def start_build(recipe, sample, out, *extra, quiet=True):
    args = (
        CLI
        + (["-q"] if quiet else [])
        + [
            "build",
            str(recipe),
            "--jacquard-root",
            str(sample),
            "--metadata",
            str(sample / "metadata.csv"),
            "--out",
            str(out),
            *extra,
        ]
    )
    return subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def temporaries(out):
    return sorted(p.name for p in Path(out).glob("*.tmp-*")) if Path(out).exists() else []


def group_members(pgid):
    """Processes still alive in process group ``pgid`` (zombies excluded), from /proc."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            members.append(int(stat.parent.name))
    return members


def workers_of(pgid):
    """The build's worker processes (multiprocessing also starts a resource tracker in the group)."""
    found = []
    for pid in group_members(pgid):
        try:
            if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.append(pid)
        except OSError:
            pass
    return found


def finish(process, timeout=STOP_TIMEOUT):
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        raise AssertionError(f"the build did not stop within {timeout} s (hang)") from None
    return process.returncode, err


# delay 0: while the worker processes start (the window where a worker could still be killed by
# the signal or print a KeyboardInterrupt traceback); 1 s: while they render
@pytest.mark.parametrize(
    "signum, delay",
    [
        (signal.SIGTERM, 1.0),
        (signal.SIGHUP, 1.0),
        (signal.SIGINT, 1.0),
        (signal.SIGINT, 0.0),
        (signal.SIGTERM, 0.0),
    ],
)
def test_group_signal_stops_a_two_worker_build_and_cleans_up(
    big_recipe, tiny_sample, tmp_path, signum, delay
):
    out = tmp_path / "out"
    process = start_build(big_recipe, tiny_sample, out, "--workers", "2")
    # the writer has started: the HDF5 temporary exists, the workers are rendering
    wait_for(
        lambda: temporaries(out) or process.poll() is not None, 120, "the build to start writing"
    )
    assert process.poll() is None, process.communicate()[1]
    time.sleep(delay)
    os.killpg(process.pid, signum)
    code, err = finish(process)
    assert code == 128 + signum, err
    assert err.strip().splitlines()[-1].startswith("jcl-gen: interrupted"), err
    assert "Traceback" not in err, err
    assert not out.exists(), "the --out folder this build created stays only if it was used"
    wait_for(lambda: not group_members(process.pid), 10, "the worker processes to exit")


def test_kill_9_leaves_a_temporary_that_the_next_build_removes(tiny_sample, tmp_path):
    out = tmp_path / "out"
    process = start_build(RECIPES / "tiny.yaml", tiny_sample, out, "--workers", "2")
    wait_for(
        lambda: temporaries(out) or process.poll() is not None, 120, "the build to start writing"
    )
    os.killpg(process.pid, signal.SIGKILL)
    process.communicate(timeout=STOP_TIMEOUT)
    stale = temporaries(out)
    assert stale, "kill -9 runs no cleanup: the temporary stays"
    wait_for(lambda: not group_members(process.pid), 10, "the killed workers to exit")
    code, err = finish(
        start_build(RECIPES / "tiny.yaml", tiny_sample, out, "--workers", "1", quiet=False), 300
    )
    assert code == 0, err
    for name in stale:
        assert f"removed {out / name}: left by a build that was killed" in err
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["jacquard-cl-tiny.h5", "manifest.json", "selection.csv", "croissant.json"]
    ), names
    verify = subprocess.run(CLI + ["verify", str(out)], capture_output=True, text=True, timeout=300)
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_a_live_builds_temporary_is_never_removed(tiny_sample, tmp_path):
    """A temporary whose process still runs is not stale (only dead processes' are removed)."""
    out = tmp_path / "out"
    out.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = out / f"jacquard-cl-tiny.h5.tmp-{sleeper.pid}"
        live.write_bytes(b"partial")
        dead = out / "manifest.json.tmp-999999999"  # above any Linux pid_max: no such process
        dead.write_bytes(b"partial")
        other = out / "notes.txt.tmp-999999999"  # not a build output: not ours to remove
        other.write_bytes(b"x")
        code, err = finish(
            start_build(RECIPES / "tiny.yaml", tiny_sample, out, "--workers", "1"), 300
        )
        assert code == 0, err
        assert live.exists() and other.exists() and not dead.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_worker_killed_alone_fails_the_build_in_one_line(big_recipe, tiny_sample, tmp_path):
    """The out-of-memory killer takes one worker: the parent notices at once (no lost task, no hang)."""
    out = tmp_path / "out"
    process = start_build(big_recipe, tiny_sample, out, "--workers", "2")
    wait_for(
        lambda: len(workers_of(process.pid)) == 2 or process.poll() is not None,
        120,
        "the workers to start",
    )
    time.sleep(1.0)
    workers = workers_of(process.pid)
    assert len(workers) == 2 and process.poll() is None, (workers, process.poll())
    os.kill(workers[0], signal.SIGKILL)
    code, err = finish(process)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert (
        lines[-1]
        == "jcl-gen: error: a build worker process died (killed by SIGKILL (out of memory?))"
    ), err
    assert "Traceback" not in err
    assert not out.exists() or list(out.iterdir()) == []
    wait_for(lambda: not group_members(process.pid), 10, "the other worker to exit")


def test_a_signal_whose_raise_python_drops_in_a_finaliser_still_stops_the_build(capfd):
    """Python prints and drops an exception raised inside ``__del__`` or a weakref callback; a stop
    signal handled there must neither be lost nor print a traceback: ``check`` raises it again."""
    import gc

    from jacquard_cl_gen.builder.pipeline import BuildInterrupted, _StopSignals

    class SignalledWhileCollected:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            sum(range(1000))  # bytecodes for the handler to run in, inside the finaliser

    with pytest.raises(BuildInterrupted, match="SIGTERM"):
        with _StopSignals() as stop:
            thing = SignalledWhileCollected()
            del thing
            gc.collect()
            assert stop.fired == signal.SIGTERM
            stop.check()
    assert "Traceback" not in capfd.readouterr().err


THREAD_MASKS = """
import os
import jacquard_cl_gen.cli
main = str(os.getpid())
masks = [open(f"/proc/self/task/{t}/status").read().split("SigBlk:")[1].split()[0]
         for t in os.listdir("/proc/self/task") if t != main]
print(" ".join(masks))
"""


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_library_threads_never_take_a_stop_signal():
    # a thread that does not block them could swallow a signal while the pool starts its workers
    out = subprocess.run(
        [sys.executable, "-c", THREAD_MASKS], capture_output=True, text=True, check=True
    )
    masks = [int(mask, 16) for mask in out.stdout.split()]
    assert masks, "numpy and OpenCV started no thread: nothing to check"
    for mask in masks:
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            assert mask & (1 << (signum - 1)), f"a library thread takes {signum.name} ({mask:#x})"


# -- sample: the same signals, its temporary folder, and the workers ------------------------------


def start_sample(out, *extra):
    return subprocess.Popen(
        CLI + ["-q", "sample", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def sample_temporaries(out):
    return sorted(p.name for p in Path(out).parent.glob(f".{Path(out).name}.tmp-*"))


@pytest.mark.parametrize(
    "signum, group",
    [
        (signal.SIGTERM, False),
        (signal.SIGHUP, False),
        (signal.SIGTERM, True),
        (signal.SIGINT, True),
    ],
)
def test_a_signal_stops_a_two_worker_sample_with_its_workers_and_temporary(tmp_path, signum, group):
    out = tmp_path / "jacquard"
    process = start_sample(out, "--scale", "demo", "--workers", "2")
    wait_for(
        lambda: (
            (sample_temporaries(out) and len(workers_of(process.pid)) == 2)
            or process.poll() is not None
        ),
        120,
        "the sample's workers to start",
    )
    assert process.poll() is None, process.communicate()[1]
    time.sleep(0.5)
    (os.killpg if group else os.kill)(process.pid, signum)
    code, err = finish(process, 60)
    assert code == 128 + signum, err
    assert err.strip().splitlines()[-1].startswith("jcl-gen: interrupted"), err
    assert "Traceback" not in err, err
    wait_for(lambda: not workers_of(process.pid), 10, "the sample's workers to exit with it")
    assert sample_temporaries(out) == [] and not out.exists(), sorted(
        p.name for p in tmp_path.iterdir()
    )


def test_a_killed_samples_temporary_is_removed_by_the_next_run(tmp_path):
    out = tmp_path / "jacquard"
    process = start_sample(out, "--scale", "demo", "--workers", "2")
    wait_for(
        lambda: sample_temporaries(out) or process.poll() is not None, 120, "the sample to start"
    )
    os.killpg(process.pid, signal.SIGKILL)
    process.communicate(timeout=STOP_TIMEOUT)
    stale = sample_temporaries(out)
    assert stale, "kill -9 runs no cleanup: the temporary stays"
    wait_for(lambda: not group_members(process.pid), 10, "the killed workers to exit")
    done = subprocess.run(
        CLI + ["sample", str(out), "--scale", "tiny", "--workers", "1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    for name in stale:
        assert f"removed {tmp_path / name}: left by a sample run that was killed" in done.stderr
    assert sample_temporaries(out) == [] and (out / "metadata.csv").is_file()


def test_a_build_failing_after_the_recipe_stage_removes_the_out_folder_it_made(
    tiny_sample, tmp_path
):
    recipe = tmp_path / "greedy.yaml"  # more scenes per category than the tiny sample has
    recipe.write_text(
        (RECIPES / "tiny.yaml").read_text().replace("per_category: 8,", "per_category: 900,", 1)
    )
    out = tmp_path / "new" / "out"
    code, err = finish(start_build(recipe, tiny_sample, out, "--workers", "1"), 120)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "new").exists(), sorted(p.name for p in tmp_path.iterdir())


def test_train_failing_or_stopped_leaves_no_empty_results_folder(tiny_build, tmp_path):
    pytest.importorskip("torch")
    out = tmp_path / "res"
    build = str(tiny_build.h5_path.parent)
    done = subprocess.run(
        CLI + ["-q", "train", build, "--order", "99", "--quick", "--threads", "1", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr
    assert not out.exists()
    process = subprocess.Popen(
        CLI
        + [
            "-q",
            "train",
            build,
            "--method",
            "finetune",
            "--epochs",
            "50",
            "--size",
            "32",
            "--threads",
            "1",
            "--workers",
            "2",
            "-o",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    wait_for(
        lambda: len(group_members(process.pid)) >= 3 or process.poll() is not None,
        200,
        "the trainer's data workers to start",
    )
    time.sleep(1.0)
    assert process.poll() is None, process.communicate()[1]
    os.kill(process.pid, signal.SIGTERM)
    code, err = finish(process, 120)
    assert code == 128 + signal.SIGTERM, err
    assert "Traceback" not in err, err
    wait_for(lambda: not group_members(process.pid), 30, "the trainer's workers to exit with it")
    assert not out.exists() or any(out.iterdir())
