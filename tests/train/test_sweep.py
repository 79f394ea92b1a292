"""`jcl-gen sweep` (issue 23): a real sweep through submitit's local executor (a subprocess per
job, the code path of Slurm), report over it, a job interrupted and killed mid-run that ends with
a byte-identical result file, the Slurm submission with a fake sbatch, --status, idempotence,
refusals, and `train --init`."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.support.limited_cli import assert_one_line, run_jcl

torch = pytest.importorskip("torch")
submitit = pytest.importorskip("submitit")

MEMORY = 8 << 30
TIMEOUT = 600
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
QUICK = ("--quick", "--tasks", "1", "--grid-ewc", "none", "--weights", "none", "--cores", "2")


def jcl(*args, env=ENV, quiet=True):
    return run_jcl(args, memory=MEMORY, timeout=TIMEOUT, env=env, quiet=quiet)


@pytest.fixture(scope="module")
def swept(build_dir, tmp_path_factory):
    """finetune and ewc on both orders of the tiny build, 2 local jobs at once."""
    out = tmp_path_factory.mktemp("sweep") / "results"
    proc = jcl(
        "sweep", build_dir, "-o", out, "--methods", "finetune,ewc", "--parallel", "2", *QUICK
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc


def test_a_local_sweep_writes_every_result_where_report_reads_it(swept, tmp_path):
    out, proc = swept
    names = sorted(p.name for p in out.glob("*.json"))
    assert names == [
        "ewc-order0.json",
        "ewc-order1.json",
        "finetune-order0.json",
        "finetune-order1.json",
    ]
    assert proc.stdout.split() == [
        str(out / n)
        for n in (
            "finetune-order0.json",
            "ewc-order0.json",
            "finetune-order1.json",
            "ewc-order1.json",
        )
    ]
    # two submitit jobs ran them (real subprocesses), one log per run
    # (in the fresh jobs folder of the one start)
    assert len(list((out / ".sweep" / "jobs").glob("*/*_submitted.pkl"))) == 2
    log = (out / ".sweep" / "logs" / "ewc-order1.log").read_text()
    assert "== ewc-order1 done" in log
    result = json.loads((out / "ewc-order1.json").read_text())
    assert result["order"] == 1 and result["quick"] and result["device"].endswith("1 threads")
    report = jcl("report", out, "-o", tmp_path / "rep")
    assert report.returncode == 0, report.stderr
    table = (tmp_path / "rep" / "table1.md").read_text()
    assert "Fine-tuning" in table or "finetune" in table.lower()


def test_status_and_a_second_start_skip_finished_runs(swept, build_dir):
    out, _ = swept
    status = jcl(
        "sweep", build_dir, "-o", out, "--methods", "finetune,ewc", *QUICK, "--status", quiet=False
    )
    assert status.returncode == 0, status.stderr
    lines = status.stdout.splitlines()
    assert len(lines) == 4 and all(line.split()[1] == "done" for line in lines)
    assert "0 pending, 0 running, 4 done, 0 failed" in status.stderr
    # as the docs show it, without the sweep's options: the folder's saved plan, not the default
    bare = jcl("sweep", build_dir, "-o", out, "--status", quiet=False)
    assert bare.returncode == 0, bare.stderr
    assert bare.stdout == status.stdout and "4 done" in bare.stderr
    one = jcl("sweep", build_dir, "-o", out, "--methods", "ewc", "--status")
    assert [line.split()[0] for line in one.stdout.splitlines()] == ["ewc-order0", "ewc-order1"]
    before = {p: p.stat().st_mtime_ns for p in out.glob("*.json")}
    again = jcl("sweep", build_dir, "-o", out, "--methods", "finetune,ewc", *QUICK, quiet=False)
    assert again.returncode == 0, again.stderr
    assert "0 runs submitted" in again.stderr and again.stderr.count("skipped, done") == 4
    assert {p: p.stat().st_mtime_ns for p in out.glob("*.json")} == before


def test_a_sweep_of_another_config_is_refused_in_one_line(swept, build_dir, tmp_path):
    out, _ = swept
    assert_one_line(
        jcl("sweep", build_dir, "-o", out, "--methods", "finetune", *QUICK, "--epochs", "2"),
        str(out),
        "other options",
        "epochs: null there, 2 now",
    )
    # without the sweep's record, the result file itself says what differs
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "finetune-order0.json").write_bytes((out / "finetune-order0.json").read_bytes())
    assert_one_line(
        jcl(
            "sweep",
            build_dir,
            "-o",
            copy,
            "--methods",
            "finetune",
            *QUICK,
            "--epochs",
            "2",
            "--dry-run",
        ),
        str(copy / "finetune-order0.json"),
        "epochs: 1 there, 2 now",
    )


def test_a_failed_run_shows_the_last_line_of_its_log(build_dir, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / ".finetune-order0.ckpt").write_bytes(b"not a checkpoint")
    proc = jcl("sweep", build_dir, "-o", out, "--methods", "finetune", "--orders", "0", *QUICK)
    assert_one_line(proc, "1 job(s) failed", "--status")
    status = jcl(
        "sweep", build_dir, "-o", out, "--methods", "finetune", "--orders", "0", *QUICK, "--status"
    )
    line = status.stdout.strip()
    log = out / ".sweep" / "logs" / "finetune-order0.log"
    assert line.split()[1] == "failed" and "not a jcl-gen checkpoint file" in line
    assert f"(log: {log})" in line and log.exists()


def _wait_for(predicate, what, timeout=TIMEOUT, process=None, stderr=None):
    """Poll ``predicate``; with ``process``, fail at once (with its ``stderr`` file) if it ends
    first: a sweep that exits before what is awaited is never waited on for ``timeout``."""
    started = time.monotonic()
    while not predicate():
        if process is not None and process.poll() is not None:
            text = Path(stderr).read_text(errors="replace") if stderr else ""
            pytest.fail(f"the sweep exited {process.returncode} before {what}:\n{text[-3000:]}")
        if time.monotonic() - started > timeout:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def test_an_interrupted_and_killed_job_ends_with_the_same_result_file(build_dir, tmp_path):
    """Slurm's USR2 (preemption / time limit) makes submitit checkpoint and requeue the job; a
    SIGKILL leaves it dead until the sweep is started again. Both resume from the last epoch."""
    from jacquard_cl_gen.train.sweep import LocalSettings, SweepPlan, start_sweep
    from jacquard_cl_gen.train.sweep.job import read_status, status_path

    def plan(out):
        return SweepPlan(
            build=str(build_dir),
            out=str(out),
            methods=("si",),
            orders=(0,),
            grids=(),
            quick=True,
            tasks=2,
            epochs=2,
            weights="none",
        )

    local = LocalSettings(parallel=1, cores=1)
    full = plan(tmp_path / "full")
    assert start_sweep(full, local=local)["failed"] == []

    cut = plan(tmp_path / "cut")
    ckpt = Path(cut.out) / ".si-order0.ckpt"
    outcome = start_sweep(cut, local=local, wait=False)
    (job,), (run,) = outcome["jobs"], outcome["runs"]
    status = status_path(cut.out, run)
    _wait_for(lambda: ckpt.exists() and "pid" in read_status(status), "the first checkpoint")
    # USR2 to the job's process, as Slurm signals it before the time limit or on preemption;
    # submitit's handler requeues it (the local controller starts it again)
    os.kill(read_status(status)["pid"], signal.SIGUSR2)
    _wait_for(lambda: read_status(status).get("task") == 2, "the requeued job's task 2")
    os.kill(read_status(status)["pid"], signal.SIGKILL)
    with pytest.raises(Exception):
        job.result()
    assert ckpt.exists() and not run.result_path.exists()
    assert start_sweep(cut, local=local)["failed"] == []  # the next start resumes
    log = (Path(cut.out) / ".sweep" / "logs" / "si-order0.log").read_text()
    assert log.count("resuming si-order0 after epoch") == 2, log[-3000:]
    assert run.result_path.read_bytes() == (Path(full.out) / "si-order0.json").read_bytes()
    assert not ckpt.exists()


def _group(pgid: int) -> list:
    """The processes of process group ``pgid`` still there (``/proc``)."""
    found = []
    for entry in os.listdir("/proc"):
        try:
            fields = Path(f"/proc/{entry}/stat").read_bytes().rsplit(b")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if entry.isdigit() and int(fields[2]) == pgid and fields[0] != b"Z":
            found.append(int(entry))
    return found


def _default_stop_signals():
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, [])


def _as(user, request):
    """(command words before ``-c``, a folder ``user`` may write into) for a sweep run as
    ``root`` (this process's user) or ``nobody`` (uid 65534 through setpriv, with an
    interpreter that user can execute: :func:`unprivileged.nobody_python`)."""
    if user == "root":
        return [sys.executable], None
    from tests.support.unprivileged import PREFIX, nobody_python, shared_folder

    python = nobody_python()
    return [*PREFIX, python], shared_folder(request)


def _build_for(user_root, build_dir):
    """``build_dir``, or a copy of it the unprivileged user may read in ``user_root``."""
    if user_root is None:
        return build_dir
    import shutil

    copy = user_root / "build"
    shutil.copytree(build_dir, copy)
    for path in [copy, *copy.rglob("*")]:
        path.chmod(0o755 if path.is_dir() else 0o644)
    return copy


def _cli(words, args, **popen):
    cli = [*words, "-c", "from jacquard_cl_gen.cli import main; main()", *map(str, args)]
    return subprocess.Popen(cli, env=ENV, **popen)


@pytest.mark.parametrize(
    ("signum", "user"),
    [(signal.SIGTERM, "root"), (signal.SIGINT, "root"), (signal.SIGTERM, "nobody")],
)
def test_a_stop_signal_to_the_group_stops_every_process_of_a_local_sweep(
    build_dir, tmp_path, signum, user, request
):
    """``timeout -s TERM`` and Ctrl-C signal the whole process group: the sweep stops its jobs
    and their runs (none left, not even under PID 1), prints no traceback, and exits 128 + the
    signal; the next start resumes from the last epoch checkpoint. Meanwhile it shows each
    run's epoch lines (plain lines: the logs are files). The same as an unprivileged user, for
    one signal (which signal it is changes nothing a user's rights decide); the resume, which
    reads the same checkpoint whoever wrote it, runs once, as root."""
    words, shared = _as(user, request)
    out = (shared or tmp_path) / "r"
    args = [*("sweep", _build_for(shared, build_dir), "-o", out, "--methods", "finetune,lwf"),
            *("--orders", "0", "--quick", "--tasks", "1", "--epochs", "30", "--weights", "none"),
            *("--parallel", "2", "--cores", "2")]  # fmt: skip
    stderr = tmp_path / "stderr"
    sweep = _cli(
        words,
        args,
        stdout=subprocess.PIPE,
        stderr=open(stderr, "w"),
        start_new_session=True,  # its own group, as a terminal's foreground job
        preexec_fn=_default_stop_signals,
    )
    epoch_line = re.compile(r"^(\w+)-order0: \[\1\] task 1/1 \(T0\) epoch 1/30: loss", re.M)
    try:
        _wait_for(lambda: list(out.glob(".*.ckpt")), "a first epoch checkpoint", process=sweep,
                  stderr=stderr)  # fmt: skip
        # the sweep echoes its runs' log lines as it polls them: the first one shown, then stop
        _wait_for(lambda: epoch_line.search(stderr.read_text()), "an epoch line shown",
                  process=sweep, stderr=stderr)  # fmt: skip
        os.killpg(sweep.pid, signum)
        assert sweep.wait(timeout=TIMEOUT) == 128 + signum
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
    _wait_for(lambda: not _group(sweep.pid), "the sweep's processes to end", timeout=30)
    text = stderr.read_text()
    assert "Traceback" not in text and text.splitlines()[-1].startswith("jcl-gen: interrupted"), (
        text
    )
    assert epoch_line.search(text), text
    assert not list(out.glob("*-order0.json"))
    for log in (out / ".sweep" / "logs").iterdir():
        log_text = log.read_text()
        assert "\r" not in log_text and "stopped (" in log_text, log_text[-2000:]
    if signum == signal.SIGTERM and user == "root":
        again = _cli(words, args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _, again_err = again.communicate(timeout=TIMEOUT)
        assert again.returncode == 0, again_err[-3000:]
        assert re.search(r"resuming \w+-order0 after epoch", again_err), again_err[-3000:]
        assert sorted(p.name for p in out.glob("*-order0.json")) == [
            "finetune-order0.json",
            "lwf-order0.json",
        ]


@pytest.mark.parametrize(
    ("interpreter", "user"),
    # root cannot execute a file without any execute bit either: one unprivileged case suffices
    [("not executable", "root"), ("ends at once", "root"), ("ends at once", "nobody")],
)
def test_a_local_job_that_cannot_start_ends_the_sweep_in_one_line(
    build_dir, tmp_path, interpreter, user, request
):
    """A job whose interpreter cannot be executed, or whose submitit process dies before our
    code runs (here: the interpreter submitit starts the job with, ``sys.executable``, is a
    file without execute permission, or a script that fails at once), ends the sweep in one
    line naming the run and what failed, at once, with no traceback; ``--status`` says the
    same."""
    words, shared = _as(user, request)
    root = shared or tmp_path
    fake = root / "python"
    fake.write_text("#!/bin/sh\necho 'fake python: cannot load its libraries' >&2\nexit 3\n")
    fake.chmod(0o644 if interpreter == "not executable" else 0o755)
    out = root / "r"
    build = _build_for(shared, build_dir)
    args = ["-q", "sweep", build, "-o", out, "--methods", "finetune", "--orders", "0", *QUICK]
    # multiprocessing's resource tracker, which the sweep starts first, is started before: only
    # submitit's processes get the fake
    cli = [*words, "-c", "import sys; from multiprocessing import resource_tracker; "
           f"resource_tracker.ensure_running(); sys.executable = {str(fake)!r}; "
           "from jacquard_cl_gen.cli import main; main()", *map(str, args)]  # fmt: skip
    proc = subprocess.run(cli, env=ENV, capture_output=True, text=True, timeout=TIMEOUT)
    if interpreter == "not executable":
        line = assert_one_line(proc, "finetune-order0: cannot start the local job", str(fake))
        assert "Permission denied" in line
    else:
        line = assert_one_line(proc, "finetune-order0: local job", "ended without a result")
        assert line.count("fake python: cannot load its libraries") == 1
    status = _cli(words, ["-q", "sweep", build, "-o", out, "--methods", "finetune",
                          "--orders", "0", *QUICK, "--status"],
                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    shown, _ = status.communicate(timeout=TIMEOUT)
    assert shown.split()[:2] == ["finetune-order0", "failed"], shown
    assert ("Permission denied" if interpreter == "not executable" else "fake python") in shown


def _fake_slurm(folder: Path) -> dict:
    """sbatch that records the script and answers as Slurm; srun so that submitit starts."""
    bin_dir = folder / "bin"
    bin_dir.mkdir()
    (bin_dir / "sbatch").write_text(
        "#!/bin/sh\n"
        f'cp "$1" {folder}/submitted.sh\n'
        f'echo "$@" > {folder}/sbatch-args\n'
        "echo 'Submitted batch job 4242'\n"
    )
    (bin_dir / "srun").write_text("#!/bin/sh\nexit 0\n")
    (bin_dir / "squeue").write_text("#!/bin/sh\necho PENDING\n")  # -h -j JOB -o %T
    for tool in bin_dir.iterdir():
        tool.chmod(0o755)
    return {**ENV, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}


def test_slurm_gets_one_array_task_per_run_with_a_requeue_signal(build_dir, tmp_path):
    env = _fake_slurm(tmp_path)
    config = tmp_path / "cluster.yaml"
    config.write_text(
        "partition: gpu\naccount: lab\ntime: '4:00:00'\nmem: 32G\n"
        "setup:\n  - module load cuda\n  - source venv/bin/activate\n"
    )
    out = tmp_path / "results"
    proc = jcl(
        "sweep",
        build_dir,
        "-o",
        out,
        "--executor",
        "slurm",
        "--slurm-config",
        config,
        "--methods",
        "finetune,ewc",
        "--cpus",
        "6",
        "--array-parallelism",
        "3",
        *QUICK,
        env=env,
        quiet=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "4 runs submitted to slurm (jobs 4242_0, 4242_1, 4242_2, 4242_3)" in proc.stderr
    script = (tmp_path / "submitted.sh").read_text()
    for line in (
        "#SBATCH --array=0-3%3",
        "#SBATCH --partition=gpu",
        "#SBATCH --account=lab",
        "#SBATCH --time=240",
        "#SBATCH --gpus-per-node=1",
        "#SBATCH --cpus-per-task=6",
        "#SBATCH --mem=32G",
        "#SBATCH --signal=USR2@120",
        "#SBATCH --open-mode=append",
        "module load cuda",
        "source venv/bin/activate",
        "submitit.core._submit",
    ):
        assert line in script, (line, script)
    # each array task's pickle is one run (the job of map over runs), states are 'queued'
    states = {p.stem: json.loads(p.read_text()) for p in (out / ".sweep" / "runs").glob("*.json")}
    assert sorted(states) == ["ewc-order0", "ewc-order1", "finetune-order0", "finetune-order1"]
    assert {s["job_id"] for s in states.values()} == {f"4242_{k}" for k in range(4)}
    status = jcl(
        "sweep", build_dir, "-o", out, "--methods", "finetune,ewc", *QUICK, "--status", env=env
    )
    assert [line.split()[1] for line in status.stdout.splitlines()] == ["pending"] * 4
    assert "slurm job 4242_0, pending" in status.stdout


def test_an_array_task_run_as_slurm_would_writes_its_result(build_dir, tmp_path):
    """The submitted pickle of array task 1, started the way the sbatch script's srun starts
    it (submitit's entry point, Slurm's environment), trains its run."""
    env = _fake_slurm(tmp_path)
    out = tmp_path / "results"
    proc = jcl(
        "sweep",
        build_dir,
        "-o",
        out,
        "--executor",
        "slurm",
        "--methods",
        "finetune",
        *QUICK,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    slurm = {
        "SLURM_JOB_ID": "4244",
        "SLURM_ARRAY_JOB_ID": "4242",
        "SLURM_ARRAY_TASK_ID": "1",
        "SLURM_NTASKS": "1",
        "SLURM_JOB_NUM_NODES": "1",
        "SLURM_NODEID": "0",
        "SLURM_PROCID": "0",
        "SLURM_LOCALID": "0",
        "SLURM_JOB_NODELIST": "node1",
        "SUBMITIT_EXECUTOR": "slurm",
    }
    (start,) = (out / ".sweep" / "jobs").iterdir()  # the start's own submitit folder
    task = subprocess.run(
        [sys.executable, "-u", "-m", "submitit.core._submit", str(start)],
        env={**env, **slurm},
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert task.returncode == 0, task.stderr[-3000:]
    assert (out / "finetune-order1.json").exists() and not (out / "finetune-order0.json").exists()
    log = (out / ".sweep" / "logs" / "finetune-order1.log").read_text()
    assert "job 4242_1" in log and "== finetune-order1 done" in log


def test_slurm_settings_are_checked_in_one_line(build_dir, tmp_path):
    env = _fake_slurm(tmp_path)
    config = tmp_path / "cluster.yaml"
    config.write_text("partition: gpu\ngpu: 2\n")
    assert_one_line(
        jcl(
            "sweep",
            build_dir,
            "-o",
            tmp_path / "r",
            "--executor",
            "slurm",
            "--slurm-config",
            config,
            *QUICK,
            env=env,
        ),
        str(config),
        "unknown key 'gpu'",
    )
    assert_one_line(
        jcl(
            "sweep",
            build_dir,
            "-o",
            tmp_path / "r",
            "--executor",
            "slurm",
            "--time",
            "4h",
            *QUICK,
            env=env,
        ),
        "slurm time '4h'",
    )


def test_local_split_shares_devices_and_cores():
    from jacquard_cl_gen.train.sweep.executors import local_split, parse_time

    assert local_split(4, (0, 1), cores=16) == [(0, 4), (1, 4), (0, 4), (1, 4)]
    assert local_split(3, (), cores=2) == [(None, 1)] * 3
    assert [parse_time(t) for t in (90, "90", "4:00:00", "1-02:00:00", "0:30")] == [
        90,
        90,
        240,
        1560,
        30,
    ]


def test_dry_run_prices_each_run_from_a_measured_step(build_dir, tmp_path):
    out = tmp_path / "r"
    proc = jcl(
        "sweep",
        build_dir,
        "-o",
        out,
        "--methods",
        "finetune,ewc",
        "--orders",
        "0",
        "--quick",
        "--tasks",
        "1",
        "--dry-run",
        quiet=False,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["finetune-order0", "ewc-order0"]
    assert "grid 1,100,10000,1e+06" in lines[1] and "steps" in lines[0]
    assert "2 runs" in proc.stderr and "ms per training step" in proc.stderr
    assert "timing a training step on cpu (batch 8, 32x32, fp32)" in proc.stderr
    assert not out.exists()


def _grconvnet_state(n_classes=5):
    """Our network's initial tensors under GR-ConvNet's names (grconvnet3.py), as its
    state_dict() would hold them."""
    from jacquard_cl_gen.train.model import GraspNet
    from jacquard_cl_gen.train.weights import GRCONVNET_NAMES

    ours = GraspNet(n_classes=n_classes).state_dict()
    back = {v: k for k, v in GRCONVNET_NAMES.items()}
    state = {}
    for name, tensor in ours.items():
        if name.startswith("classifier."):
            continue
        for prefix in sorted(back, key=len, reverse=True):
            if name.startswith(prefix + "."):
                state[back[prefix] + name[len(prefix) :]] = tensor.clone() + 0.5
                break
    return state


def test_init_maps_grconvnet_tensors_one_to_one(tmp_path):
    from jacquard_cl_gen.train.model import GraspNet
    from jacquard_cl_gen.train.weights import load_init

    state = _grconvnet_state()
    assert "pos_output.weight" in state and "res5.bn2.running_var" in state
    path = tmp_path / "grconvnet.pt"
    torch.save(state, path)
    model = GraspNet()
    assert load_init(model, path) == "GR-ConvNet"
    loaded = model.state_dict()
    assert torch.equal(loaded["heads.quality.weight"], state["pos_output.weight"])
    assert torch.equal(loaded["res.4.bn2.running_var"], state["res5.bn2.running_var"])
    assert torch.equal(loaded["deconv1.0.weight"], state["conv4.weight"])


def test_train_init_records_the_file_and_refuses_tensors_that_do_not_fit(build_dir, tmp_path):
    state = _grconvnet_state()
    good = tmp_path / "grconvnet.pt"
    torch.save(state, good)
    out = tmp_path / "r"
    proc = jcl(
        "train",
        build_dir,
        "--method",
        "finetune",
        "--quick",
        "--tasks",
        "1",
        "--threads",
        "1",
        "--weights",
        "none",
        "--init",
        good,
        "-o",
        out,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((out / "finetune-order0.json").read_text())
    assert result["init"]["file"] == "grconvnet.pt" and len(result["init"]["sha256"]) == 64
    state["conv2.weight"] = state["conv2.weight"][:, :16]
    bad = tmp_path / "bad.pt"
    torch.save(state, bad)
    assert_one_line(
        jcl(
            "train",
            build_dir,
            "--method",
            "finetune",
            "--quick",
            "--tasks",
            "1",
            "--init",
            bad,
            "-o",
            tmp_path / "r2",
        ),
        str(bad),
        "conv2.0.weight: expected shape (64, 32, 4, 4), found (64, 16, 4, 4)",
    )
    whole = tmp_path / "model.pt"
    from jacquard_cl_gen.train.model import GraspNet

    torch.save(GraspNet(), whole)  # a pickled module, as GR-ConvNet's published files are
    assert_one_line(
        jcl(
            "train",
            build_dir,
            "--method",
            "finetune",
            "--quick",
            "--tasks",
            "1",
            "--init",
            whole,
            "-o",
            tmp_path / "r3",
        ),
        str(whole),
        "refused",
        "state_dict()",
    )


def test_a_resumed_grid_reuses_its_finished_short_runs(build_dir, tmp_path, monkeypatch):
    """A job requeued after the λ grid does not train the grid again; same final result."""
    from jacquard_cl_gen.train import grid as grid_module
    from jacquard_cl_gen.train.config import TrainConfig, quick_config

    config = quick_config(TrainConfig(method="ewc", tasks=1))
    first = grid_module.grid_search(
        build_dir, config, (1.0, 100.0), tmp_path, device="cpu", weights="none"
    )
    final = tmp_path / "ewc-order0.json"
    expected = final.read_bytes()
    final.unlink()  # as if the job had died in the final run
    trained = []
    real = grid_module.train_run
    monkeypatch.setattr(
        grid_module, "train_run", lambda *a, **k: trained.append(k.get("name")) or real(*a, **k)
    )
    again = grid_module.grid_search(
        build_dir, config, (1.0, 100.0), tmp_path, device="cpu", weights="none"
    )
    assert trained == [None] and again["grid"] == first["grid"]
    assert final.read_bytes() == expected
