"""`jcl-gen sweep --executor slurm` against a real one-node Slurm (issue 34): munge, slurmctld
and slurmd from Debian's packages, started by ``slurm_cluster.py`` for this module and stopped
at its end (skipped, with the reason, where that cannot run: not root, no apt-get).

Everything goes through ``jcl-gen sweep`` as a user runs it: a job array with a task limit,
``--status`` through ``squeue``, ``report`` on the folder; a preemption (USR2) that requeues the
job and resumes its run to a result and weights byte-identical to an uninterrupted local run;
a run that fails; an ``scancel`` after which starting the sweep again finishes the run; a time
limit (USR2 ``--signal-delay`` seconds before it) with ``--max-requeues 0``.
"""

import json
import os
import time
from pathlib import Path

import pytest

from tests.support.limited_cli import run_jcl

torch = pytest.importorskip("torch")
submitit = pytest.importorskip("submitit")

from tests.support.slurm_cluster import PARTITION, Unavailable, start_cluster  # noqa: E402

MEMORY = 8 << 30
TIMEOUT = 600
SMALL = ("--quick", "--tasks", "2", "--grid-ewc", "none")
SLURM = ("--executor", "slurm", "--partition", PARTITION, "--cpus", "1", "--gpus", "0")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    try:
        running = start_cluster(tmp_path_factory.mktemp("slurm"))
    except Unavailable as why:
        pytest.skip(f"no test Slurm here: {why}")
    yield running
    running.stop()


def jcl(cluster, *args, quiet=True):
    env = {**cluster.env, "OMP_NUM_THREADS": "1"}
    return run_jcl(args, memory=MEMORY, timeout=TIMEOUT, env=env, quiet=quiet)


def _wait_for(predicate, what, cluster, timeout=TIMEOUT):
    started = time.monotonic()
    while not predicate():
        if time.monotonic() - started > timeout:
            pytest.fail(f"timed out waiting for {what}; squeue:\n{cluster.run('squeue')}")
        time.sleep(0.5)


def _queue_empty(cluster) -> bool:
    return not cluster.run("squeue", "-h", "-o", "%i").strip()


def _state(out: Path, run: str) -> dict:
    try:
        return json.loads((out / ".sweep" / "runs" / f"{run}.json").read_text())
    except (OSError, ValueError):
        return {}


def test_an_array_sweep_runs_two_at_once_and_reports(cluster, build_dir, tmp_path):
    out = tmp_path / "r"
    sweep = (*("sweep", build_dir, "-o", out, "--methods", "finetune,lwf", "--orders", "0,1"),
             *SMALL)  # fmt: skip
    proc = jcl(cluster, *sweep, *SLURM, "--array-parallelism", "2", quiet=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "4 runs submitted to slurm" in proc.stderr
    seen = set()

    def finished():
        status = jcl(cluster, "sweep", build_dir, "-o", out, "--status")
        assert status.returncode == 0, status.stderr
        lines = status.stdout.splitlines()
        assert len(lines) == 4, status.stdout  # the folder's own plan, not the default one
        states = [line.split()[1] for line in lines]
        # the array's task limit: never more than two running
        assert states.count("running") <= 2, status.stdout
        seen.update(states)
        if "running" in states:
            assert ", running" in status.stdout  # squeue's word for the job
        return states == ["done"] * 4

    _wait_for(finished, "the 4 runs", cluster)
    assert {"running", "done"} <= seen, seen
    assert sorted(p.name for p in out.glob("*.json")) == [
        "finetune-order0.json",
        "finetune-order1.json",
        "lwf-order0.json",
        "lwf-order1.json",
    ]
    report = jcl(cluster, "report", out, "-o", tmp_path / "table")
    assert report.returncode == 0, report.stderr[-2000:]
    assert any((tmp_path / "table").iterdir())


def test_a_preempted_job_is_requeued_and_ends_byte_identical(cluster, build_dir, tmp_path):
    """USR2 to a running job (how Slurm preempts, and warns before a time limit): submitit
    checkpoints and requeues it, the requeued job resumes the run from its last epoch."""
    sweep = ("sweep", build_dir, "--methods", "lwf", "--orders", "0", *SMALL, "--epochs", "4")
    local = jcl(cluster, *sweep, "-o", tmp_path / "local", "--cores", "1")
    assert local.returncode == 0, local.stderr[-3000:]
    out = tmp_path / "slurm"
    proc = jcl(cluster, *sweep, "-o", out, *SLURM)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = "lwf-order0"
    _wait_for(
        lambda: (out / f".{run}.ckpt").exists() and _state(out, run).get("state") == "running",
        "the first epoch checkpoint",
        cluster,
    )
    job = _state(out, run)["job_id"]
    cluster.run("scancel", "--signal=USR2", job)  # to its steps, as Slurm signals a preemption
    _wait_for(lambda: (out / f"{run}.json").exists() and _queue_empty(cluster), "the run", cluster)
    log = (out / ".sweep" / "logs" / f"{run}.log").read_text()
    assert log.count(f"== {run} on ") == 2, log[-3000:]  # started, then requeued
    assert f"resuming {run} after epoch" in log, log[-3000:]
    assert (out / f"{run}.json").read_bytes() == (tmp_path / "local" / f"{run}.json").read_bytes()
    weights = sorted(p.name for p in (tmp_path / "local").glob("*.pt"))
    assert weights, list((tmp_path / "local").iterdir())
    for name in weights:
        assert (out / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name


def test_a_failed_run_and_a_cancelled_one(cluster, build_dir, tmp_path):
    """A run that fails is ``failed`` with its log's last line; a cancelled one is left
    resumable, and starting the sweep again finishes it (the failed one fails again)."""
    out = tmp_path / "r"
    out.mkdir()
    (out / ".finetune-order0.ckpt").write_bytes(b"not a checkpoint")
    sweep = ("sweep", build_dir, "-o", out, "--methods", "finetune,lwf", "--orders", "0", *SMALL)
    proc = jcl(cluster, *sweep, *SLURM, "--epochs", "10")
    assert proc.returncode == 0, proc.stderr[-3000:]
    _wait_for(lambda: (out / ".lwf-order0.ckpt").exists(), "lwf's first checkpoint", cluster)
    cluster.run("scancel", _state(out, "lwf-order0")["job_id"])
    _wait_for(lambda: _queue_empty(cluster), "the jobs to end", cluster)
    status = jcl(cluster, "sweep", build_dir, "-o", out, "--status")
    lines = dict(line.split(None, 1) for line in status.stdout.splitlines())
    assert lines["finetune-order0"].startswith("failed"), status.stdout
    assert "not a jcl-gen checkpoint file" in lines["finetune-order0"], status.stdout
    assert lines["lwf-order0"].startswith("pending  interrupted; resumes from"), status.stdout
    again = jcl(cluster, *sweep, *SLURM, "--epochs", "10", quiet=False)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "2 runs submitted to slurm" in again.stderr
    _wait_for(lambda: _queue_empty(cluster), "the second start's jobs", cluster)
    assert (out / "lwf-order0.json").exists() and not (out / "finetune-order0.json").exists()
    log = (out / ".sweep" / "logs" / "lwf-order0.log").read_text()
    assert "resuming lwf-order0 after " in log, log[
        -3000:
    ]  # mid-task or between tasks: when the cancel lands
    assert os.path.getsize(out / ".sweep" / "logs" / "finetune-order0.log") > 0


def test_a_time_limit_signals_the_job_and_max_requeues_ends_it(cluster, build_dir, tmp_path):
    """A two-minute limit with USR2 80 s before it (40 s into the job: time for a loaded
    machine to start the run first) and no requeue allowed: submitit's handler
    finds the job out of time, the run is ``failed`` saying why; with a longer limit, starting
    the sweep again resumes it to the end."""
    out = tmp_path / "r"
    sweep = ("sweep", build_dir, "-o", out, "--methods", "finetune", "--orders", "0", *SMALL)
    sweep += ("--epochs", "80", "--weights", "none")
    proc = jcl(
        cluster, *sweep, *SLURM, "--time", "2", "--signal-delay", "80", "--max-requeues", "0"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "#SBATCH --signal=USR2@80" in next((out / ".sweep" / "jobs").rglob("*.sh")).read_text()
    _wait_for(lambda: _queue_empty(cluster), "the job to end", cluster)
    status = jcl(cluster, "sweep", build_dir, "-o", out, "--status")
    line = status.stdout.strip()
    assert line.split()[1] == "failed", line
    assert "timed-out too many times (max_requeues)" in line, line
    assert (out / ".finetune-order0.ckpt").exists()
    again = jcl(cluster, *sweep, *SLURM, "--time", "10")
    assert again.returncode == 0, again.stderr[-3000:]
    _wait_for(lambda: _queue_empty(cluster), "the second start's job", cluster)
    assert (out / "finetune-order0.json").exists()
    log = (out / ".sweep" / "logs" / "finetune-order0.log").read_text()
    assert "resuming finetune-order0 after epoch" in log, log[-3000:]
