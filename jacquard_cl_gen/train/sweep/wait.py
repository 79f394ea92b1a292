"""Waiting for a sweep's jobs: each run's new log lines echoed as they come, the one-line
error of each job that failed, and the stop of every job on a stop signal."""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional, Sequence

from .executors import job_failure, stop_local_jobs
from .job import log_path, read_log_bytes, read_status, status_path, write_status
from .plan import Run


def wait_for(
    jobs,
    runs: Sequence[Run] = (),
    sweep_out=None,
    poll: float = 1.0,
    *,
    shares: Optional[Sequence[Sequence[Run]]] = None,
    controller_logs: Optional[Sequence[Path]] = None,
) -> List[str]:
    """Wait for every job, printing each run's new log lines (its epochs, tests, end) as a
    status line ``<run id>: <line>``; the one-line errors of the jobs that failed.

    ``shares``: the runs of each job; ``controller_logs``: for local jobs, where each one's
    controller wrote its stderr. A local job that ended without a result (it could not start
    its task, or its process died) fails at once, in a line naming its runs and what the job
    said (:func:`~.executors.job_failure`); its runs are marked failed with that line.

    A stop signal (Ctrl-C, or SIGTERM / SIGHUP inside ``signals.StopSignals``) stops the
    jobs and every process they started (they resume at the next start), then goes on."""
    shown: dict = {}
    try:
        while not all(job.done() for job in jobs):
            _show_progress(runs, sweep_out, shown)
            time.sleep(poll)
        _show_progress(runs, sweep_out, shown)
        failed = []
        for k, job in enumerate(jobs):
            share = shares[k] if shares else ()
            why = job_failure(job, controller_logs[k]) if controller_logs else None
            if why is not None:
                failed.append(_ended_without_result(job, share, sweep_out, why))
                continue
            try:
                job.result()
            except Exception as exc:  # submitit re-raises the job's error with its traceback
                lines = [line for line in str(exc).splitlines() if line.strip()]
                failed.append(lines[-1] if lines else type(exc).__name__)
    except KeyboardInterrupt:
        stop_local_jobs(jobs)
        raise
    return failed


def _ended_without_result(job, share: Sequence[Run], sweep_out, why: str) -> str:
    """The line for a local job that ended without a result; its unfinished runs are marked
    failed with it (``--status`` shows it; the next start runs them again)."""
    left = [run for run in share if not run.result_path.exists()]
    for run in left:
        if read_status(status_path(sweep_out, run)).get("state") != "failed":
            log = str(log_path(sweep_out, run))
            write_status(sweep_out, run, state="failed", error=why, log=log, job_id=str(job.job_id))
    named = ", ".join(run.id for run in left) or f"job {job.job_id}"
    return f"{named}: local job {job.job_id} ended without a result: {why}"


def _show_progress(runs: Sequence[Run], sweep_out, shown: dict) -> None:
    """Echo the lines each run's log gained since the last call (read from where it was)."""
    from ...progress import echo

    for run in runs:
        log = log_path(sweep_out, run)
        start = shown.get(run.id, 0)
        text = read_log_bytes(log, start, 1 << 20)
        complete = text[: text.rfind(b"\n") + 1]
        shown[run.id] = start + len(complete)
        for line in complete.decode("utf-8", "replace").splitlines():
            if line.strip():
                echo(f"{run.id}: {line.strip()}")
