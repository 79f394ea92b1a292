"""What one sweep job runs, in its own process (a submitit job: Slurm array task or local).

:class:`SweepJob` is a ``submitit.helpers.Checkpointable``: when Slurm signals a job
before its time limit or a preemption (USR2), submitit calls :meth:`SweepJob.checkpoint`,
which asks for the same job again; the requeued job finds every finished result and
resumes the unfinished run from its last epoch checkpoint (``train/checkpoint.py``). A
job that is killed outright resumes the same way the next time the sweep is started.

Each run logs to ``<out>/.sweep/logs/<run id>.log`` and keeps its state in
``<out>/.sweep/runs/<run id>.json`` (``queued``, ``running``, ``failed``; ``done`` is the
result file itself), which ``jcl-gen sweep --status`` reads.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import stat
import sys
import time
import traceback
from pathlib import Path
from typing import List, Optional, Sequence

from ...errors import JclError
from ...signals import STOP_SIGNALS, Interrupted, StopSignals
from ..config import TrainError
from .plan import STATE_DIR, Run

try:  # submitit is the optional [cluster] extra; without it a job is a plain callable
    from submitit.core.utils import UncompletedJobError
    from submitit.helpers import Checkpointable, DelayedSubmission
except ImportError:  # pragma: no cover - exercised where submitit is absent
    Checkpointable, DelayedSubmission = object, None
    UncompletedJobError = ()  # an empty tuple of classes: `except` catches nothing


class _StopOnInterrupt(StopSignals):
    """SIGINT stops a job's run after its cleanup (how a local sweep stops its jobs). SIGTERM
    stays submitit's: ignored, as Slurm sends it alongside the USR2 of a preemption."""

    SIGNALS = (signal.SIGINT,)

    def __enter__(self):
        super().__enter__()
        # a local job inherits the stop signals blocked from the sweep that started it
        # (signals.starting_workers; a signal mask survives fork and exec)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        return self


def state_dir(sweep_out) -> Path:
    return Path(sweep_out) / STATE_DIR


#: the folders of ``<out>/.sweep``: run logs, run states, and one folder of submitit's files
#: (pickled jobs and results, loaded as code by the jobs and by us) for each start
STATE_FOLDERS = ("logs", "runs", "jobs")


def private_state(sweep_out) -> Path:
    """``<out>/.sweep`` and its :data:`STATE_FOLDERS`, made if missing; each must be a real
    folder of this user that nobody else may write into (one line refuses anything else)."""
    from ...fileio import make_folders, private_folder

    make_folders(sweep_out, "sweep results", TrainError)
    state = private_folder(state_dir(sweep_out), "sweep state", TrainError)
    for name in STATE_FOLDERS:
        private_folder(state / name, f"sweep {name}", TrainError)
    return state


def fresh_jobs_folder(sweep_out) -> Path:
    """A new, empty folder only we can write into, for the submitit files of one start.

    submitit loads pickles from its folder (the jobs their ``*_submitted.pkl``, the sweep
    each job's ``*_result.pkl``, also when a job died before writing one), so a folder shared
    with earlier starts, or with anyone else, would load what was planted there. A fresh one
    holds only what this start's jobs write; its name (start time and a random part) cannot be
    planted in advance. A requeued Slurm job keeps the folder its submission named.
    """
    import tempfile

    jobs = private_state(sweep_out) / "jobs"
    return Path(tempfile.mkdtemp(prefix=time.strftime("start-%Y%m%d-%H%M%S-"), dir=jobs))


def status_path(sweep_out, run: Run) -> Path:
    return state_dir(sweep_out) / "runs" / f"{run.id}.json"


def log_path(sweep_out, run: Run) -> Path:
    return state_dir(sweep_out) / "logs" / f"{run.id}.log"


def write_status(sweep_out, run: Run, **fields) -> None:
    """Replace the run's status file (temporary name + rename; a reader never sees half)."""
    from ...score.results import write_json

    write_json(
        status_path(sweep_out, run),
        {"run": run.id, "updated": time.time(), **fields},
        "sweep status",
    )


def job_identity() -> dict:
    """Where this process runs: host, pid, and the Slurm job id when there is one."""
    slurm = os.environ.get("SLURM_ARRAY_JOB_ID")
    job = (
        f"{slurm}_{os.environ.get('SLURM_ARRAY_TASK_ID')}"
        if slurm
        else os.environ.get("SLURM_JOB_ID") or os.environ.get("SUBMITIT_LOCAL_JOB_ID")
    )
    executor = "slurm" if os.environ.get("SLURM_JOB_ID") else "local"
    return {"host": socket.gethostname(), "pid": os.getpid(), "job_id": job, "executor": executor}


def run_one(
    build,
    run: Run,
    *,
    device: str = "auto",
    workers: int = 0,
    cache: bool = False,
    on_epoch_end=None,
) -> dict:
    """Exactly what ``jcl-gen train`` does for the run's options: ``grid_search`` with a grid,
    else ``train_run``; returns the result."""
    if run.grid is not None:
        from ..grid import grid_search

        return grid_search(
            build,
            run.config,
            run.grid,
            run.out,
            grid_epochs=run.grid_epochs,
            device=device,
            workers=workers,
            weights=run.weights,
            cache=cache,
            init=run.init,
        )
    from ..loop import train_run

    return train_run(
        build,
        run.config,
        run.out,
        device=device,
        workers=workers,
        weights=run.weights,
        cache=cache,
        init=run.init,
        on_epoch_end=on_epoch_end,
    )


#: what :meth:`SweepJob._train` returns for a run that failed
_FAILED = object()


class SweepJob(Checkpointable):
    """Run ``runs`` one after another in this process, skipping finished ones.

    Parameters
    ----------
    runs : list of Run
    sweep_out : str
        The sweep's results folder (its ``.sweep/`` holds logs and states).
    build : str
    device : str
        ``auto`` (Slurm: the allocated GPU), ``cpu`` or ``cuda`` (local: the one
        ``CUDA_VISIBLE_DEVICES`` shows this job).
    threads : int or None
        ``torch.set_num_threads`` for this job (local: cores // parallel runs).
    workers : int
        DataLoader workers per run.
    """

    def __init__(
        self,
        runs: Sequence[Run],
        sweep_out: str,
        build: str,
        *,
        device: str = "auto",
        threads: Optional[int] = None,
        workers: int = 0,
        cache: bool = False,
    ):
        self.runs = list(runs)
        self.sweep_out = str(sweep_out)
        self.build = str(build)
        self.device = device
        self.threads = threads
        self.workers = workers
        self.cache = cache

    def __call__(self) -> List[str]:
        from ..speed import set_threads

        set_threads(self.threads)
        failed = []
        with _StopOnInterrupt():
            for run in self.runs:
                if run.result_path.exists():
                    continue
                if not self._run(run):
                    failed.append(run.id)
        if failed:
            raise JclError(
                f"{len(failed)} run(s) failed: {', '.join(failed)} "
                f"(jcl-gen sweep --status shows why)"
            )
        return [str(run.result_path) for run in self.runs]

    def _run(self, run: Run) -> bool:
        """Train ``run`` with its log as stdout and stderr; False when it failed (its state
        says why)."""
        from ...progress import show_progress

        log = log_path(self.sweep_out, run)
        where = job_identity()
        try:
            private_state(self.sweep_out)
            stream = open_log(log)
        except TrainError as exc:  # nothing planted is written through; the state says why
            self._failed(run, log, where, str(exc))
            return False
        write_status(self.sweep_out, run, state="running", log=str(log), **where)
        # the run's log is its jcl-gen train output: status lines on, as the CLI turns them on
        with (
            stream,
            contextlib.redirect_stderr(stream),
            contextlib.redirect_stdout(stream),
            show_progress(),
        ):
            result = self._train(run, log, where)
        if result is _FAILED:
            return False
        status_path(self.sweep_out, run).unlink(missing_ok=True)
        return bool(result)

    def _train(self, run: Run, log: Path, where: dict):
        """:func:`run_one` inside the run's log, its end echoed; :data:`_FAILED` when it
        failed (one line in the log and the state; a bug's traceback in the log)."""
        from ...progress import echo

        def heartbeat(position, epoch):
            write_status(
                self.sweep_out,
                run,
                state="running",
                log=str(log),
                task=position + 1,
                epoch=epoch + 1,
                **where,
            )

        echo(
            f"== {run.id} on {where['host']} (pid {where['pid']}, job {where['job_id']}), "
            f"{time.strftime('%Y-%m-%d %H:%M:%S')}"
        )
        try:
            result = run_one(
                self.build,
                run,
                device=self.device,
                workers=self.workers,
                cache=self.cache,
                on_epoch_end=heartbeat,
            )
        except Interrupted as exc:  # the sweep is stopping: the next start resumes
            echo(f"== {run.id} stopped ({exc}); the next start resumes it")
            raise SystemExit(128 + exc.signum) from None
        except UncompletedJobError as exc:  # out of time max_requeues times: not requeued
            reason = str(exc).strip().removeprefix("Job not requeued because: ").rstrip(".")
            if "too many" in reason:
                reason += " (max_requeues)"
            self._failed(
                run, log, where, f"not requeued: {reason}; starting the sweep again resumes it"
            )
            raise
        except JclError as exc:
            message = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
            self._failed(run, log, where, message)
            return _FAILED
        except Exception as exc:  # a bug: keep the traceback in the log, the line in the state
            traceback.print_exc()
            message = f"{type(exc).__name__}: {exc}".splitlines()[0]
            self._failed(run, log, where, message, show=False)
            return _FAILED
        echo(f"== {run.id} done: {run.result_path}")
        return result

    def _failed(self, run: Run, log: Path, where: dict, message: str, show: bool = True):
        """The run failed: ``message`` as a ``jcl-gen: error:`` line (``show``) and in its
        state."""
        if show:
            print(f"jcl-gen: error: {message}", file=sys.stderr)
        write_status(self.sweep_out, run, state="failed", log=str(log), error=message, **where)

    def checkpoint(self, *args, **kwargs):
        """Requeue the same job: finished runs are skipped, the current one resumes from its
        last epoch checkpoint (nothing to save here: the loop saved it)."""
        return DelayedSubmission(self, *args, **kwargs)


#: Largest sweep state file read (plan, run states): they hold a few hundred bytes.
STATE_LIMIT = 1 << 20


def read_state_json(path: Path, what: str):
    """A JSON object of the sweep's own state, or None when it is missing or not one.

    The folder may hold anything by now: a FIFO or a device node is not opened, a file over
    :data:`STATE_LIMIT` is not read, and a document nested past Python's stack is not one.
    """
    from ...fileio import read_regular_text

    try:
        data = json.loads(read_regular_text(path, what, TrainError, limit=STATE_LIMIT))
    except (JclError, ValueError, RecursionError):
        return None
    return data if isinstance(data, dict) else None


def read_status(path: Path) -> dict:
    """A run's state file (``{}`` when missing or unreadable: the run is then pending)."""
    return read_state_json(path, "sweep run state") or {}


def read_log_bytes(path: Path, start: Optional[int], size: int) -> bytes:
    """Up to ``size`` bytes of a run log from offset ``start`` (None: its last ``size``
    bytes); nothing from a file that is missing or not regular (a FIFO is not waited on, a
    device not read, a link not followed: a link would show another file)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return b""
    with os.fdopen(fd, "rb") as stream:
        info = os.fstat(stream.fileno())
        if not stat.S_ISREG(info.st_mode):
            return b""
        stream.seek(max(0, info.st_size - size) if start is None else start)
        return stream.read(size)


def read_log_tail(path: Path, size: int) -> str:
    """The last ``size`` bytes of a run log as text (:func:`read_log_bytes`)."""
    return read_log_bytes(path, None, size).decode("utf-8", "replace")


def open_log(path: Path):
    """The run log ``path`` opened for appending, line-buffered: never through a link, and only
    a regular file (or a new one); one line refuses anything else planted at its name."""
    from ...fileio import file_kind

    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(path, flags, 0o600)
    except OSError as exc:
        kind = "it is a symbolic link" if os.path.islink(path) else exc.strerror
        raise TrainError(f"{path}: cannot write the run log ({kind})") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise TrainError(
            f"{path}: the run log is {file_kind(info.st_mode)}, not a regular file; remove it"
        )
    return os.fdopen(fd, "a", buffering=1)
