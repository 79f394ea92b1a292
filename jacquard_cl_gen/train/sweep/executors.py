"""submitit executors for a sweep: Slurm job arrays, or N local jobs on one machine.

Slurm: one array task per run (``map_array``), with ``--signal=USR2@<delay>`` so that
submitit checkpoints and requeues a job before its time limit or on preemption.

Local (one machine, ``parallel`` = N): N submitit local jobs (real subprocesses, the same
pickled :class:`~.job.SweepJob` and entry point as on Slurm); job k runs the runs
k, k + N, k + 2N, ... one after another, sees the GPU ``devices[k % len(devices)]`` alone
(``CUDA_VISIBLE_DEVICES``, set by submitit) and uses ``cores // N`` torch threads.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from dataclasses import dataclass, field, fields
from typing import Optional, Tuple

from ..config import TrainError

SLURM_KEYS = (
    "partition",
    "gpus",
    "cpus",
    "time",
    "array_parallelism",
    "mem",
    "account",
    "qos",
    "constraint",
    "signal_delay",
    "setup",
    "max_requeues",
)


@dataclass(frozen=True)
class SlurmSettings:
    """Resources of each Slurm array task (options, or a YAML file with these keys).

    Attributes
    ----------
    partition : str or None
    gpus : int
        GPUs per task (1: a run uses one GPU).
    cpus : int
        CPUs per task (DataLoader workers + 1 is enough).
    time : int
        Time limit per task in minutes (requeued after it; see ``max_requeues``).
    array_parallelism : int
        Array tasks running at once.
    mem : str or None
        e.g. ``32G``.
    account, qos, constraint : str or None
    signal_delay : int
        Seconds before the limit at which Slurm sends USR2 (the job checkpoints, requeues).
    setup : tuple of str
        Shell lines run before the job (``module load ...``, ``source .venv/bin/activate``).
    max_requeues : int
        Timeouts after which a job is not requeued again (preemptions do not count).
    """

    partition: Optional[str] = None
    gpus: int = 1
    cpus: int = 4
    time: int = 240
    array_parallelism: int = 32
    mem: Optional[str] = None
    account: Optional[str] = None
    qos: Optional[str] = None
    constraint: Optional[str] = None
    signal_delay: int = 120
    setup: Tuple[str, ...] = field(default_factory=tuple)
    max_requeues: int = 10

    def __post_init__(self):
        for name in ("cpus", "time", "array_parallelism", "signal_delay"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise TrainError(
                    f"slurm {name} must be an integer >= 1, got {getattr(self, name)!r}"
                )
        for name in ("gpus", "max_requeues"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise TrainError(f"slurm {name} must be an integer >= 0, got {value!r}")
        if self.signal_delay >= self.time * 60:
            raise TrainError(
                f"slurm signal_delay {self.signal_delay} s is not below the time "
                f"limit ({self.time} min)"
            )

    def parameters(self) -> dict:
        """``SlurmExecutor.update_parameters`` keywords."""
        params = dict(
            time=self.time,
            gpus_per_node=self.gpus,
            cpus_per_task=self.cpus,
            ntasks_per_node=1,
            nodes=1,
            array_parallelism=self.array_parallelism,
            signal_delay_s=self.signal_delay,
            job_name="jcl-gen-sweep",
        )
        for name in ("partition", "mem", "account", "qos", "constraint"):
            if getattr(self, name) is not None:
                params[name] = getattr(self, name)
        if self.setup:
            params["setup"] = list(self.setup)
        return params


def parse_time(value) -> int:
    """Minutes from ``240``, ``"240"``, ``"4:00:00"`` or ``"1-00:00:00"`` (Slurm's forms)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    text = str(value).strip()
    match = re.fullmatch(r"(?:(\d+)-)?(\d+)(?::(\d+))?(?::(\d+))?", text)
    if not match:
        raise TrainError(f"slurm time {value!r}: expected minutes or [D-]HH:MM[:SS]")
    days, a, b, c = match.groups()
    if b is None:
        minutes = int(a)
    else:
        hours, mins, secs = int(a), int(b), int(c or 0)
        minutes = hours * 60 + mins + (1 if secs else 0)
    return minutes + 1440 * int(days or 0)


#: Largest --slurm-config file read (a real one is a dozen lines).
SETTINGS_LIMIT = 1 << 20


def _read_settings(path):
    """The YAML of a --slurm-config file, read as a recipe is: a regular file within
    :data:`SETTINGS_LIMIT`, aliases expanded with a bound (no "billion laughs"), plain YAML
    tags only; each refusal in one line."""
    from ...errors import RecipeError
    from ...fileio import read_regular_text
    from ...recipe.yamltree import parse_yaml

    text = read_regular_text(path, "slurm settings", TrainError, limit=SETTINGS_LIMIT)
    try:
        return parse_yaml(text, str(path)).value or {}
    except RecipeError as exc:
        raise TrainError(str(exc)) from None


def load_slurm_settings(path=None, **options) -> SlurmSettings:
    """Settings from a YAML file (keys :data:`SLURM_KEYS`), then options that are not None."""
    data = {}
    if path is not None:
        data = _read_settings(path)
        if not isinstance(data, dict):
            raise TrainError(f"{path}: expected a mapping of slurm settings")
        unknown = sorted(set(map(str, data)) - set(SLURM_KEYS))
        if unknown:
            raise TrainError(
                f"{path}: unknown key {unknown[0]!r}; expected {', '.join(SLURM_KEYS)}"
            )
    data.update({k: v for k, v in options.items() if v is not None})
    if "time" in data:
        data["time"] = parse_time(data["time"])
    if "setup" in data:
        setup = data["setup"]
        setup = [setup] if isinstance(setup, str) else setup
        if not isinstance(setup, list) or not all(isinstance(line, str) for line in setup):
            raise TrainError(f"{path}: setup must be a shell line or a list of shell lines")
        data["setup"] = tuple(setup)
    names = {f.name for f in fields(SlurmSettings)}
    try:
        return SlurmSettings(**{k: v for k, v in data.items() if k in names})
    except TypeError as exc:
        raise TrainError(f"slurm settings: {exc}") from None


def _submitit():
    try:
        import submitit
    except ImportError:
        raise TrainError(
            "jcl-gen sweep needs submitit: pip install 'jacquard-cl-gen[cluster]' "
            "(or pip install submitit)"
        ) from None
    return submitit


def slurm_executor(folder, settings: SlurmSettings):
    submitit = _submitit()
    try:
        executor = submitit.SlurmExecutor(folder=str(folder), max_num_timeout=settings.max_requeues)
    except RuntimeError as exc:  # no srun on PATH
        raise TrainError(f"--executor slurm: {exc}") from None
    executor.update_parameters(**settings.parameters())
    return executor


def local_executor(folder, *, gpu: Optional[int], timeout_min: int):
    submitit = _submitit()
    executor = submitit.LocalExecutor(folder=str(folder), max_num_timeout=10**6)
    params = dict(timeout_min=timeout_min, signal_delay_s=60)
    if gpu is not None:
        params.update(gpus_per_node=1, visible_gpus=(gpu,))
    executor.update_parameters(**params)
    return executor


#: the file beside a local job's own files that takes the stderr of its submitit controller
CONTROLLER_LOG = "controller-{k}.err"


def start_local_job(executor, job, controller_log, runs: str):
    """``executor.submit(job)``, the stderr of submitit's controller process going to the new
    file ``controller_log`` (in this start's private jobs folder) instead of the sweep's.

    A controller that cannot start its task (an interpreter it cannot execute, a jobs folder
    it cannot write) prints a traceback and exits: kept in that file, it is read back as one
    line when the job is waited for (:func:`job_failure`). An interpreter the sweep itself
    cannot execute fails here, in one line naming ``runs``.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        log = os.open(controller_log, flags, 0o600)
    except OSError as exc:
        raise TrainError(f"{runs}: cannot start the local job ({_words(exc)})") from None
    sys.stderr.flush()
    ours = os.dup(2)
    try:
        os.dup2(log, 2)  # the controller inherits file descriptor 2 when it is started
        return executor.submit(job)
    except OSError as exc:
        raise TrainError(f"{runs}: cannot start the local job ({_words(exc)})") from None
    finally:
        os.dup2(ours, 2)
        os.close(ours)
        os.close(log)


def _words(exc: OSError) -> str:
    from ...fileio import os_reason

    return f"{exc.filename}: {os_reason(exc)}" if exc.filename else os_reason(exc)


def job_failure(job, controller_log) -> Optional[str]:
    """Why a finished local job left no result, in one line (None when it left one).

    A local job is done when its controller process has ended, and the task writes its
    result before that ends: a missing result is final, not late (submitit would wait 15 s
    for one, then raise with the whole error stream). The reason is the last line of the
    task's error stream other than submitit's own log lines, else the controller's (see
    :func:`start_local_job`), else how the controller ended; each read bounded, never
    through a link.
    """
    from .job import read_log_tail

    if job.paths.result_pickle.exists():
        return None
    for path in (job.paths.stderr, controller_log):
        lines = [
            "".join(c if c.isprintable() else " " for c in line).strip()
            for line in read_log_tail(path, 8192).splitlines()
        ]
        lines = [line for line in lines if line and not line.startswith("submitit ")]
        if lines:
            return lines[-1] if len(lines[-1]) <= 200 else lines[-1][:199] + "…"
    process = getattr(job, "_process", None)
    code = None if process is None else process.poll()
    if code is not None and code < 0:
        try:
            return f"its process was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"its process was killed by signal {-code}"
    return f"its process ended with exit status {code} and no error message"


def local_split(
    parallel: int, devices: Optional[Tuple[int, ...]] = None, cores: Optional[int] = None
):
    """(GPU id or None, torch threads) for each of ``parallel`` local jobs."""
    if parallel < 1:
        raise TrainError(f"--parallel must be >= 1, got {parallel}")
    if cores is None:
        cores = (
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else os.cpu_count() or 1
        )
    threads = max(1, cores // parallel)
    if not devices:
        return [(None, threads) for _ in range(parallel)]
    return [(devices[k % len(devices)], threads) for k in range(parallel)]


def stop_local_jobs(jobs, grace: float = 30.0, poll: float = 0.2) -> None:
    """Stop submitit local jobs and every process they started, and wait for them.

    Each job's run process is asked with SIGINT (again every second: one that is still starting
    has it ignored), stops after its cleanup (:class:`~.job.SweepJob`) and its controller then
    ends; whatever is still there after ``grace`` seconds is killed (SIGKILL), the process tree
    first read from ``/proc``. The last epoch checkpoint of each run stays: the next start
    resumes it.
    """
    controllers = [job._process for job in jobs if getattr(job, "_process", None) is not None]
    deadline, asked = time.monotonic() + grace, {}
    while time.monotonic() < deadline:
        alive = [p for p in controllers if p.poll() is None]
        if not alive:
            return
        now = time.monotonic()
        for controller in alive:
            for pid in children(controller.pid):
                if now - asked.get(pid, -1.0) >= 1.0:
                    _signal(pid, signal.SIGINT)
                    asked[pid] = now
        time.sleep(poll)
    for controller in controllers:
        tree = descendants(controller.pid)
        controller.kill()
        for pid in tree:
            _signal(pid, signal.SIGKILL)
        controller.wait()


def _signal(pid: int, signum: int) -> None:
    try:
        os.kill(pid, signum)
    except (ProcessLookupError, PermissionError):
        pass


def _parents() -> dict:
    """pid -> parent pid of every process ``/proc`` shows (empty without ``/proc``)."""
    table = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return table
    for entry in entries:
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as stream:
                fields_after_name = stream.read().rsplit(b")", 1)[1].split()
        except (OSError, IndexError):
            continue
        table[int(entry)] = int(fields_after_name[1])
    return table


def children(pid: int) -> list:
    """The processes whose parent is ``pid``."""
    return [child for child, parent in _parents().items() if parent == pid]


def descendants(pid: int) -> list:
    """Every process below ``pid`` (children first, then theirs)."""
    table, found, queue = _parents(), [], [pid]
    while queue:
        parent = queue.pop(0)
        below = [child for child, p in table.items() if p == parent]
        found.extend(below)
        queue.extend(below)
    return found
