"""A real one-node Slurm for the tests (issue 34): munge, slurmctld and slurmd from Debian's
packages, started from a ``slurm.conf`` written for this machine under a temporary folder, and
stopped at the end. ``python tests/support/slurm_cluster.py DIR`` starts one by hand (docs/training.md).

Nothing outside the folder is configured: the daemons get their config with ``-f``, the clients
(``sbatch``, ``squeue``, the ``srun`` of a job) with ``SLURM_CONF``, and munge its own socket and
key. Where the cluster cannot run (not root, no packages and no apt, a daemon that does not come
up), :func:`start_cluster` raises :class:`Unavailable` with the reason, which the fixture turns
into a skip.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List

PACKAGES = ("slurmctld", "slurmd", "slurm-client", "munge")
DAEMONS = ("munged", "slurmctld", "slurmd")
PARTITION = "debug"
#: seconds a requeued job waits before it may start again (munge credential lifetime; Slurm's
#: default is 120 s). Slurm refuses a credential expiry much shorter than this.
REQUEUE_WAIT = 5
UP_TIMEOUT = 60


class Unavailable(Exception):
    """Why a real Slurm cannot run here (the tests skip with this)."""


@dataclass
class Cluster:
    """A running one-node cluster: its folder, ``env`` for clients, and the daemons."""

    folder: Path
    node: str
    cpus: int
    env: Dict[str, str]
    processes: List[subprocess.Popen] = field(default_factory=list)

    def run(self, *command, check=True, timeout=60) -> str:
        """A Slurm client command (``squeue``, ``scancel``, ...) against this cluster; stdout."""
        done = subprocess.run(
            command, env=self.env, capture_output=True, text=True, timeout=timeout
        )
        if check and done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)}: {done.stderr.strip()}")
        return done.stdout

    def log(self, daemon: str) -> str:
        path = self.folder / "log" / f"{daemon}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def stop(self) -> None:
        """Stop what :func:`start_cluster` started (jobs first, then the daemons, newest first)."""
        if any(p.poll() is None for p in self.processes[1:]):
            self.run("scancel", "--full", "-u", "root", check=False)
        for process in reversed(self.processes):
            if process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()


def install_packages() -> None:
    """The Debian packages, when a daemon is missing (``apt-get``, as root)."""
    if all(shutil.which(d) or Path("/usr/sbin", d).exists() for d in DAEMONS):
        return
    if not shutil.which("apt-get"):
        raise Unavailable("Slurm is not installed and there is no apt-get to install it")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for command in (
        ["apt-get", "update", "-qq"],
        ["apt-get", "install", "-y", "-qq", "--no-install-recommends", *PACKAGES],
    ):
        done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            tail = (done.stderr.strip().splitlines() or ["?"])[-1]
            raise Unavailable(f"{' '.join(command[:2])} failed: {tail}")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _daemon(name: str) -> str:
    path = shutil.which(name) or f"/usr/sbin/{name}"
    if not os.access(path, os.X_OK):
        raise Unavailable(f"{name} is not installed")
    return path


def write_config(folder: Path, node: str, cpus: int) -> Path:
    """``slurm.conf`` for one node (this machine), its state, spool and logs under ``folder``."""
    for sub in ("state", "spool", "log", "run"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    lines = [
        "ClusterName=jcltest",
        f"SlurmctldHost={node}(127.0.0.1)",
        f"SlurmctldPort={_free_port()}",
        f"SlurmdPort={_free_port()}",
        "SlurmUser=root",
        "SlurmdUser=root",
        "AuthType=auth/munge",
        "CredType=cred/munge",
        f"AuthInfo=socket={folder}/run/munge.socket,cred_expire={REQUEUE_WAIT}",
        "ProctrackType=proctrack/linuxproc",
        "TaskPlugin=task/none",
        "SelectType=select/cons_tres",
        "SelectTypeParameters=CR_CPU",  # one CPU per job: two runs at once on two cores
        "JobAcctGatherType=jobacct_gather/none",
        "AccountingStorageType=accounting_storage/none",
        "JobCompType=jobcomp/none",
        "MpiDefault=none",
        "MailProg=/bin/true",
        "SchedulerType=sched/backfill",
        "SchedulerParameters=sched_interval=2",
        "ReturnToService=2",
        "MinJobAge=600",  # finished jobs stay in squeue's memory long enough for the tests
        "KillWait=5",
        "InactiveLimit=0",
        "SlurmctldTimeout=30",
        "SlurmdTimeout=30",
        f"StateSaveLocation={folder}/state",
        f"SlurmdSpoolDir={folder}/spool",
        f"SlurmctldPidFile={folder}/run/slurmctld.pid",
        f"SlurmdPidFile={folder}/run/slurmd.pid",
        f"SlurmctldLogFile={folder}/log/slurmctld.log",
        f"SlurmdLogFile={folder}/log/slurmd.log",
        f"NodeName={node} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN",
        f"PartitionName={PARTITION} Nodes={node} Default=YES MaxTime=INFINITE State=UP",
    ]
    config = folder / "slurm.conf"
    config.write_text("\n".join(lines) + "\n")
    return config


def _start_munge(folder: Path) -> subprocess.Popen:
    key = folder / "munge.key"
    with open(os.open(key, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600), "wb") as stream:
        stream.write(os.urandom(1024))
    (folder / "run").mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(
        [
            _daemon("munged"),
            "--foreground",
            "--force",
            f"--socket={folder}/run/munge.socket",
            f"--key-file={key}",
            f"--pid-file={folder}/run/munged.pid",
            f"--log-file={folder}/log/munged.log",
            f"--seed-file={folder}/run/munged.seed",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _wait(predicate, what: str, cluster: Cluster, timeout: float = UP_TIMEOUT):
    started = time.monotonic()
    while not predicate():
        for process in cluster.processes:
            if process.poll() is not None:
                name = Path(process.args[0]).name
                tail = (cluster.log(name).strip().splitlines() or ["no log"])[-1]
                raise Unavailable(f"{name} exited with {process.returncode}: {tail}")
        if time.monotonic() - started > timeout:
            raise Unavailable(f"{what} not within {timeout} s")
        time.sleep(0.2)


def start_cluster(folder: Path) -> Cluster:
    """Install if needed, configure and start a one-node cluster in ``folder``; wait until the
    node is idle. Raises :class:`Unavailable`; the caller stops it with :meth:`Cluster.stop`."""
    if os.geteuid() != 0:
        raise Unavailable("a test Slurm needs root (its daemons run as root)")
    install_packages()
    folder = Path(folder)
    node = socket.gethostname().split(".")[0]
    cpus = os.cpu_count() or 1
    config = write_config(folder, node, cpus)
    env = {**os.environ, "SLURM_CONF": str(config)}
    env.pop("SLURM_JOB_ID", None)
    cluster = Cluster(folder, node, cpus, env)
    try:
        cluster.processes.append(_start_munge(folder))
        _wait(lambda: (folder / "run" / "munge.socket").exists(), "munged's socket", cluster)
        log = open(folder / "log" / "daemons.out", "ab")
        for command in (
            [_daemon("slurmctld"), "-D", "-c", "-i", "-f", str(config)],
            [_daemon("slurmd"), "-D", "-f", str(config), "-N", node],
        ):
            cluster.processes.append(
                subprocess.Popen(command, env=env, stdout=log, stderr=log, start_new_session=True)
            )
        log.close()
        _wait(lambda: _idle(cluster), f"node {node} idle in sinfo", cluster)
    except BaseException:
        cluster.stop()
        raise
    return cluster


def _idle(cluster: Cluster) -> bool:
    try:
        out = cluster.run("sinfo", "-h", "-N", "-o", "%T", check=False, timeout=10)
    except subprocess.TimeoutExpired:
        return False
    return out.strip() == "idle"


def _interrupt(signum, frame):
    raise KeyboardInterrupt


if __name__ == "__main__":  # by hand: python tests/support/slurm_cluster.py DIR; Ctrl-C stops it
    import signal

    signal.signal(signal.SIGTERM, _interrupt)  # kill / timeout stop the daemons too
    where = Path(sys.argv[1] if len(sys.argv) > 1 else "slurm-test").resolve()
    running = start_cluster(where)
    print(f"export SLURM_CONF={where / 'slurm.conf'}  # node {running.node} idle; Ctrl-C stops")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        running.stop()
