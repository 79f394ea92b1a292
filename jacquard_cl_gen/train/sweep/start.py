"""Start (or continue) a sweep, and report where each of its runs stands.

Starting is idempotent: finished runs are skipped, runs with a checkpoint resume from it,
runs that are running now are left alone, and a results folder holding a sweep or results
of another config or build is refused with one line naming what differs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

from ..config import TrainError
from ...fileio import pid_alive
from ...score.results import read_result, write_json
from ...signals import starting_workers
from .executors import (
    CONTROLLER_LOG,
    local_executor,
    local_split,
    slurm_executor,
    start_local_job,
    stop_local_jobs,
)
from .job import (
    SweepJob,
    fresh_jobs_folder,
    log_path,
    private_state,
    read_log_tail,
    read_state_json,
    read_status,
    status_path,
    write_status,
)
from .plan import Run, SweepPlan, check_result, expand, first_difference
from .wait import wait_for

STATES = ("pending", "running", "done", "failed")
# plan fields every run of a results folder shares
SAME_IN_A_SWEEP = (
    "profile",
    "quick",
    "tasks",
    "epochs",
    "init",
    "grids",
    "grid_epochs",
    "weights",
    "build_info",
)


def _source(plan: SweepPlan):
    from ... import data
    from ..config import TrainConfig
    from ..source import BuildSource

    n_orders = len(data.orders(plan.build))
    return BuildSource(plan.build, TrainConfig()), n_orders


def prepare(plan: SweepPlan) -> Tuple[List[Run], dict]:
    """The runs of ``plan`` after checking the results folder (refusals in one line);
    returns (runs, build info). Records the plan in ``<out>/.sweep/plan.json``."""
    runs, info, now = _check(plan)
    private_state(plan.out)
    write_json(plan.state_dir / "plan.json", now, "sweep plan")
    return runs, info


def check_folder(plan: SweepPlan) -> Tuple[List[Run], dict]:
    """:func:`prepare` without recording the plan (``--dry-run``)."""
    runs, info, _ = _check(plan)
    return runs, info


def _check(plan: SweepPlan):
    source, n_orders = _source(plan)
    runs = expand(plan, n_orders)
    now = json.loads(
        json.dumps(
            {
                **plan.to_dict(),
                "build_info": {k: source.info[k] for k in ("build", "recipe_sha256")},
            }
        )
    )
    there = read_recorded_plan(plan)
    if there is not None:
        # methods, orders and seeds select runs (a sweep may grow); these change every run
        diff = first_difference(
            {k: there.get(k) for k in SAME_IN_A_SWEEP}, {k: now.get(k) for k in SAME_IN_A_SWEEP}
        )
        if diff is not None:
            raise TrainError(
                f"{plan.out}: holds a sweep with other options ({diff}); "
                f"use another --out, or the same options"
            )
    for run in runs:
        if run.result_path.exists():
            check_result(run, read_result(run.result_path).to_dict(), source.info)
    return runs, source.info, now


def read_recorded_plan(plan: SweepPlan) -> Optional[dict]:
    """The plan the last start recorded in ``<out>/.sweep/plan.json`` (a dict), None if none."""
    recorded = plan.state_dir / "plan.json"
    if not os.path.lexists(recorded):
        return None
    there = read_state_json(recorded, "sweep plan")
    if there is None:
        raise TrainError(f"{recorded}: not a readable sweep plan; delete it to start over")
    return there


def status_plan(plan: SweepPlan, **given) -> SweepPlan:
    """What ``--status`` reports on: the plan the folder's last start recorded (its methods,
    orders, seeds and options), narrowed to ``given`` methods / orders / seeds that are not
    None; ``plan`` itself where the folder holds no sweep yet."""
    there = read_recorded_plan(plan)
    if there is None:
        return plan
    where = str(plan.state_dir / "plan.json")
    recorded = SweepPlan.from_dict({k: there.get(k) for k in plan.to_dict()}, where)
    chosen = {k: v for k, v in given.items() if v is not None}
    return dataclasses.replace(recorded, build=plan.build, out=plan.out, **chosen)


@dataclass(frozen=True)
class LocalSettings:
    """One machine: ``parallel`` runs at once over ``devices`` (GPU ids; empty = CPU)."""

    parallel: int = 1
    devices: Tuple[int, ...] = ()
    cores: Optional[int] = None
    timeout_min: int = 7 * 24 * 60


def start_sweep(
    plan: SweepPlan,
    *,
    executor: str = "local",
    local: LocalSettings = LocalSettings(),
    slurm=None,
    workers: int = 0,
    cache: bool = False,
    wait: Optional[bool] = None,
):
    """Submit the unfinished runs of ``plan``.

    Returns
    -------
    dict
        ``jobs`` (submitit jobs), ``submitted`` / ``skipped`` (run ids with why), and,
        when waited for, ``failed`` (run ids).
    """
    runs, _ = prepare(plan)
    todo, skipped = _to_submit(plan, runs)
    folder = fresh_jobs_folder(plan.out)  # never a folder of an earlier start: see there
    for run in todo:  # before submitting: a job that starts at once then writes "running"
        _mark_queued(plan, run, executor)
    jobs, controller_logs = _submit(
        plan, todo, folder, executor, local=local, slurm=slurm, workers=workers, cache=cache
    )
    shares = _job_runs(todo, executor, len(jobs))
    for job, share in zip(jobs, shares):
        for run in share:
            if read_status(status_path(plan.out, run)).get("state") == "queued":
                _mark_queued(plan, run, executor, job_id=str(job.job_id))
    outcome = {"jobs": jobs, "submitted": [r.id for r in todo], "skipped": skipped, "runs": runs}
    if wait if wait is not None else executor == "local":
        outcome["failed"] = wait_for(
            jobs, todo, plan.out, shares=shares, controller_logs=controller_logs or None
        )
    return outcome


def _to_submit(plan: SweepPlan, runs: Sequence[Run]):
    """(runs to submit, (run id, why) of the runs skipped: done, or running / queued in a job
    that is still there)."""
    todo, skipped = [], []
    for run in runs:
        state = run_state(plan, run)
        if state["state"] == "done":
            skipped.append((run.id, "done"))
        elif state.get("where"):
            skipped.append((run.id, f"{state['state']} ({state['where']})"))
        else:
            todo.append(run)
    return todo, skipped


def _mark_queued(plan: SweepPlan, run: Run, executor: str, **job) -> None:
    host = socket.gethostname()
    log = str(log_path(plan.out, run))
    write_status(plan.out, run, state="queued", **job, host=host, executor=executor, log=log)


def _submit(plan, todo, folder, executor, *, local, slurm, workers, cache):
    """(submitit jobs, the controller stderr file of each local job: empty for Slurm)."""
    if not todo:
        return [], []
    if executor == "slurm":
        ex = slurm_executor(folder, slurm)
        with ex.batch():
            jobs = [
                ex.submit(
                    SweepJob(
                        [run],
                        plan.out,
                        plan.build,
                        device="auto",
                        threads=slurm.cpus,
                        workers=workers,
                        cache=cache,
                    )
                )
                for run in todo
            ]
        return jobs, []
    if executor != "local":
        raise TrainError(f"--executor {executor}: choose local or slurm")
    jobs = []
    try:
        return jobs, _submit_local(plan, todo, local, folder, jobs, workers=workers, cache=cache)
    except KeyboardInterrupt:  # a stop signal while submitting: stop what started
        stop_local_jobs(jobs)
        raise


def _submit_local(plan, todo, local, folder, jobs, *, workers, cache) -> List[Path]:
    """N local jobs over ``todo``, appended to ``jobs`` as each starts; returns the file that
    takes each job's controller stderr (:func:`~.executors.start_local_job`).

    They start with the stop signals ignored (``signals.starting_workers``): a Ctrl-C or a
    ``timeout`` that signals the whole process group reaches only this process, which then
    stops them (:func:`~.executors.stop_local_jobs`); submitit's controller would print a
    traceback, and its jobs keep training after a SIGTERM (submitit ignores it)."""
    split = local_split(min(local.parallel, len(todo)), local.devices, local.cores)
    logs = []
    for k, (gpu, threads) in enumerate(split):
        share = todo[k :: len(split)]
        job = SweepJob(
            share,
            plan.out,
            plan.build,
            device="cpu" if gpu is None else "cuda",
            threads=threads,
            workers=workers,
            cache=cache,
        )
        ex = local_executor(folder, gpu=gpu, timeout_min=local.timeout_min)
        logs.append(Path(folder) / CONTROLLER_LOG.format(k=k))
        try:
            with starting_workers():
                jobs.append(start_local_job(ex, job, logs[-1], ", ".join(r.id for r in share)))
        except TrainError as exc:  # no job for these runs: stop the others, say why
            stop_local_jobs(jobs)
            for run in share:
                write_status(
                    plan.out, run, state="failed", error=str(exc), log=str(log_path(plan.out, run))
                )
            raise
    return logs


def _job_runs(todo: List[Run], executor: str, n_jobs: int):
    if executor == "slurm":
        return [[run] for run in todo]
    return [todo[k::n_jobs] for k in range(n_jobs)]


def _alive(status: dict) -> Optional[str]:
    """Where the run is running now, or None when its process / job is gone."""
    if status.get("host") == socket.gethostname() and status.get("executor") != "slurm":
        pid = status.get("pid")
        if isinstance(pid, int) and pid_alive(pid):
            return f"pid {pid} on {status['host']}"
        return None
    job = status.get("job_id")
    if job and status.get("executor", "slurm") == "slurm":
        try:
            out = subprocess.run(
                ["squeue", "-h", "-j", str(job), "-o", "%T"],
                capture_output=True,
                text=True,
                timeout=30,
            )
        except (OSError, subprocess.TimeoutExpired):
            return f"slurm job {job} (squeue unavailable)"
        if out.returncode != 0 and "invalid job id" not in out.stderr.lower():
            # the controller is down or unreachable: the job may still be there, so the run is
            # not started again (a second copy would race the first for its files)
            why = (out.stderr.strip().splitlines() or [f"exit {out.returncode}"])[-1][:120]
            return f"slurm job {job} (squeue failed: {why})"
        return f"slurm job {job}, {out.stdout.split()[0].lower()}" if out.stdout.strip() else None
    return None


def run_state(plan: SweepPlan, run: Run) -> dict:
    """``state`` (one of :data:`STATES`) of a run, with ``detail``, ``log``, ``where``."""
    log = log_path(plan.out, run)
    if run.result_path.exists():
        return {"state": "done", "detail": str(run.result_path), "log": str(log)}
    status = read_status(status_path(plan.out, run))
    kind = status.get("state")
    if kind == "failed":
        return {
            "state": "failed",
            "detail": last_line(log) or status.get("error", ""),
            "log": str(log),
        }
    if kind in ("running", "queued"):
        where = _alive(status) if kind == "running" or status.get("executor") == "slurm" else None
        if kind == "queued" and status.get("executor") != "slurm":
            where = _alive({**status, "pid": _local_job_pid(status)})
        if where:
            detail = where
            if kind == "running" and last_line(log):
                detail += f": {last_line(log)}"
            elif status.get("task"):
                detail += f", task {status['task']} epoch {status.get('epoch')} done"
            return {
                "state": "running" if kind == "running" else "pending",
                "detail": detail,
                "log": str(log),
                "where": where,
            }
    detail = "not started"
    if run.checkpoint_path.exists():
        detail = f"interrupted; resumes from {run.checkpoint_path}"
    return {"state": "pending", "detail": detail, "log": str(log)}


def _local_job_pid(status: dict):
    try:
        return int(status.get("job_id"))
    except (TypeError, ValueError):
        return None


#: the most characters ``--status`` shows of a log's last line
LINE_LIMIT = 200


def last_line(path: Path) -> str:
    """The last non-empty line of a log (progress bars split on carriage returns), printable
    characters only and at most :data:`LINE_LIMIT` of them: a log is shown, never trusted."""
    text = read_log_tail(path, 8192)
    text = "".join(c if c.isprintable() or c in "\n\r" else " " for c in text)
    lines = [seg.strip() for line in text.split("\n") for seg in line.split("\r") if seg.strip()]
    if not lines:
        return ""
    line = lines[-1]
    return line if len(line) <= LINE_LIMIT else line[: LINE_LIMIT - 1] + "…"


def sweep_status(plan: SweepPlan) -> List[Tuple[Run, dict]]:
    """Every run of ``plan`` with its :func:`run_state` (no checks, nothing written)."""
    _, n_orders = _source(plan)
    return [(run, run_state(plan, run)) for run in expand(plan, n_orders)]


def status_lines(rows: List[Tuple[Run, dict]]) -> Tuple[List[str], str]:
    """``--status``: one line per run (id, state, detail; a failed run's log) and a summary."""
    width = max(len(run.id) for run, _ in rows)
    lines = []
    for run, state in rows:
        line = f"{run.id:<{width}}  {state['state']:<8} {state['detail']}"
        if state["state"] == "failed":
            line += f"  (log: {state['log']})"
        lines.append(line)
    counts = {s: sum(st["state"] == s for _, st in rows) for s in STATES}
    return lines, ", ".join(f"{n} {s}" for s, n in counts.items())
