"""A sweep folder is hostile (issue 32, class 1): submitit loads pickles from the sweep's jobs
folder, so nothing planted there may ever be loaded. Each start writes its submitit files into a
fresh private folder; a jobs or state folder that is a link, belongs to someone else or may be
written by others is refused in one line, and nothing is written through it."""

import json
import os
import pickle
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from tests.support.limited_cli import assert_one_line, run_jcl

pytest.importorskip("torch")
pytest.importorskip("submitit")

ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
QUICK = ("--methods", "finetune", "--orders", "0", "--quick", "--tasks", "1")
QUICK += ("--weights", "none", "--cores", "1")
PLANTED = 4000  # PIDs ahead of the last one given out


class _Payload:
    """Unpickling this runs code: it writes ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('payload ran')",))


def sweep(build_dir, out, *extra, prefix=()):
    if prefix:  # setpriv words and the interpreter
        cmd = [*prefix, "-c", "from jacquard_cl_gen.cli import main; main()"]
        cmd += ["-q", "sweep", str(build_dir), "-o", str(out), *QUICK, *extra]
        return subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600)
    return run_jcl(
        ("sweep", build_dir, "-o", out, *QUICK, *extra), memory=8 << 30, timeout=600, env=ENV
    )


def plant_results(jobs: Path, marker: Path) -> int:
    """A payload ``<pid>_0_result.pkl`` and a folder at ``<pid>_0_log.out`` (so that submitit's
    controller cannot start its task, and submitit falls back to reading the result pickle) for
    each of the next PIDs; returns the first PID planted."""
    first = int(Path("/proc/sys/kernel/ns_last_pid").read_text()) + 1
    payload = pickle.dumps(("error", _Payload(marker)))
    for pid in range(first, first + PLANTED):
        (jobs / f"{pid}_0_result.pkl").write_bytes(payload)
        (jobs / f"{pid}_0_log.out").mkdir()
    return first


def planted_sweep(build_dir, root: Path, prefix=()):
    out = root / "results"
    jobs = out / ".sweep" / "jobs"
    jobs.mkdir(parents=True, mode=0o700)
    (out / ".sweep").chmod(0o700)
    marker = root / "payload-ran"
    plant_results(jobs, marker)
    proc = sweep(build_dir, out, prefix=prefix)
    return out, jobs, marker, proc


@pytest.mark.e2e
def test_pickles_planted_for_the_next_pids_are_never_loaded(build_dir, tmp_path):
    out, jobs, marker, proc = planted_sweep(build_dir, tmp_path)
    assert not marker.exists(), proc.stderr[-2000:]
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "finetune-order0.json").is_file()
    # this start's submitit files are in a fresh folder of their own, only ours
    (start,) = [p for p in jobs.iterdir() if p.name.startswith("start-")]
    assert start.stat().st_mode & 0o777 == 0o700
    assert list(start.glob("*_submitted.pkl")) and list(start.glob("*_0_result.pkl"))
    again = sweep(build_dir, out)  # a second start: another fresh folder, the run is skipped
    assert again.returncode == 0 and not marker.exists()
    assert len([p for p in jobs.iterdir() if p.name.startswith("start-")]) == 2


def _as_nobody():
    """setpriv words and an interpreter the unprivileged user can execute, that imports the
    package and submitit and starts itself again (submitit starts its jobs with
    ``sys.executable``): :func:`unprivileged.nobody_python`, which skips where there is none."""
    from tests.support.unprivileged import PREFIX, nobody_python

    return [*PREFIX, nobody_python()]


@pytest.mark.e2e
def test_an_unprivileged_user_loads_no_planted_pickle_either(build_dir, request):
    prefix = _as_nobody()
    root = Path(tempfile.mkdtemp(prefix="jcl-sweep-"))  # not below pytest's root-only folder
    request.addfinalizer(lambda: shutil.rmtree(root, ignore_errors=True))
    shutil.copytree(build_dir, root / "build")
    for path in [root, *root.rglob("*")]:
        path.chmod(0o777 if path.is_dir() else 0o644)
    out = root / "results"
    jobs = out / ".sweep" / "jobs"
    jobs.mkdir(parents=True)
    marker = root / "payload-ran"
    plant_results(jobs, marker)
    for path in [out, out / ".sweep", jobs, *jobs.iterdir()]:
        os.chown(path, 65534, 65534)
    (out / ".sweep").chmod(0o700)
    jobs.chmod(0o700)
    proc = sweep(root / "build", out, prefix=prefix)
    assert not marker.exists(), proc.stderr[-2000:]
    assert proc.returncode == 0, proc.stderr[-2000:]


def _tree(path: Path) -> dict:
    """Every entry below ``path`` with its mode (links not followed)."""
    return {str(p.relative_to(path)): os.lstat(p).st_mode for p in path.rglob("*")}


def test_a_jobs_folder_that_is_a_link_is_refused_and_its_target_untouched(build_dir, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(mode=0o755)
    (elsewhere / "keep.txt").write_text("mine")
    elsewhere.chmod(0o755)
    before = (os.lstat(elsewhere).st_mode, _tree(elsewhere))
    out = tmp_path / "results"
    (out / ".sweep").mkdir(parents=True, mode=0o700)
    (out / ".sweep" / "jobs").symlink_to(elsewhere)
    proc = sweep(build_dir, out)
    assert_one_line(proc, ".sweep/jobs", "symbolic link")
    assert (os.lstat(elsewhere).st_mode, _tree(elsewhere)) == before
    assert not (out / ".sweep" / "plan.json").exists()


def test_a_state_folder_that_is_a_link_is_refused(build_dir, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "results"
    out.mkdir()
    (out / ".sweep").symlink_to(elsewhere)
    proc = sweep(build_dir, out)
    assert_one_line(proc, ".sweep", "symbolic link")
    assert list(elsewhere.iterdir()) == []


@pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")
def test_a_jobs_folder_of_another_user_is_refused_not_chmodded(build_dir, tmp_path):
    out = tmp_path / "results"
    jobs = out / ".sweep" / "jobs"
    jobs.mkdir(parents=True)
    (out / ".sweep").chmod(0o700)
    os.chown(jobs, 65534, 65534)
    jobs.chmod(0o755)
    proc = sweep(build_dir, out)
    assert_one_line(proc, ".sweep/jobs", "belongs to uid 65534")
    assert jobs.stat().st_uid == 65534 and jobs.stat().st_mode & 0o777 == 0o755
    assert list(jobs.iterdir()) == []


@pytest.mark.parametrize("name", [".sweep", ".sweep/jobs", ".sweep/logs", ".sweep/runs"])
def test_a_state_folder_others_may_write_is_refused(build_dir, tmp_path, name):
    out = tmp_path / "results"
    for folder in (".sweep", ".sweep/jobs", ".sweep/logs", ".sweep/runs"):
        (out / folder).mkdir(parents=True, exist_ok=True)
        (out / folder).chmod(0o700)
    (out / name).chmod(0o777)
    proc = sweep(build_dir, out)
    assert_one_line(proc, name, "may be written by others (mode 0777)")
    assert not (out / ".sweep" / "plan.json").exists()


# -- what the sweep writes and reads in its folder (issue 32, classes 2, 3 and 5) ----------------


def state(out: Path) -> Path:
    """``out/.sweep`` with its folders, as a sweep makes them."""
    for folder in (".sweep", ".sweep/jobs", ".sweep/logs", ".sweep/runs"):
        (out / folder).mkdir(parents=True, exist_ok=True)
        (out / folder).chmod(0o700)
    return out / ".sweep"


@pytest.mark.e2e
def test_a_run_log_planted_as_a_link_is_not_written_through(build_dir, tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "results"
    (state(out) / "logs" / "finetune-order0.log").symlink_to(victim)
    proc = sweep(build_dir, out)
    assert proc.returncode != 0
    assert victim.read_text() == "precious\n"
    assert not (out / "finetune-order0.json").exists()
    status = sweep(build_dir, out, "--status")
    (line,) = [ln for ln in status.stdout.splitlines() if ln.startswith("finetune-order0")]
    assert "failed" in line and "symbolic link" in line, status.stdout


def _plant(path: Path, kind: str) -> None:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "zero":  # a character device that reads without end, made in our folder
        if os.geteuid() != 0:
            pytest.skip("mknod needs root")
        os.mknod(path, 0o600 | 0o020000, os.makedev(1, 5))
    elif kind == "deep":
        path.write_text("[" * 100_000 + "]" * 100_000)
    elif kind == "huge":  # sparse: 5 GB on paper, nothing on disk
        with open(path, "wb") as stream:
            stream.truncate(5 << 30)


@pytest.mark.parametrize("kind", ["fifo", "zero", "deep", "huge"])
def test_a_hostile_sweep_plan_is_refused_in_one_line(build_dir, tmp_path, kind):
    out = tmp_path / "results"
    _plant(state(out) / "plan.json", kind)
    proc = sweep(build_dir, out, "--dry-run")
    assert_one_line(proc, "plan.json", "not a readable sweep plan")


@pytest.mark.parametrize("kind", ["fifo", "zero", "deep", "huge"])
def test_status_reads_past_hostile_run_files_and_logs(build_dir, tmp_path, kind):
    out = tmp_path / "results"
    folder = state(out)
    _plant(folder / "runs" / "finetune-order0.json", kind)
    (folder / "runs" / "ewc-order0.json").write_text('{"state": "failed", "error": "boom"}')
    _plant(folder / "logs" / "ewc-order0.log", kind)
    proc = sweep(build_dir, out, "--status", "--methods", "finetune,ewc")
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = dict(line.split(None, 1) for line in proc.stdout.splitlines() if "order0" in line)
    assert lines["finetune-order0"].startswith("pending"), proc.stdout
    failed = lines["ewc-order0"]
    assert failed.startswith("failed") and len(failed) < 400 + len(str(out)), failed
    # a readable log shows its last line (bounded); an unreadable one, the run's own error
    assert ("]]]]" in failed) if kind == "deep" else ("boom" in failed), failed


@pytest.mark.parametrize(
    "field, value", [("config", [["method", "finetune"]]), ("build", "tiny"), ("grid", 5)]
)
def test_a_result_of_the_wrong_shape_in_the_folder_is_one_line_even_in_a_dry_run(
    build_dir, tmp_path, quick_run, field, value
):
    _, result = quick_run
    out = tmp_path / "results"
    out.mkdir()
    (out / "finetune-order0.json").write_text(json.dumps({**result, field: value}))
    proc = sweep(build_dir, out, "--dry-run")
    assert_one_line(proc, "finetune-order0.json")


def _slurm_settings(path):
    from jacquard_cl_gen.train.sweep.executors import load_slurm_settings

    return load_slurm_settings(path)


@pytest.mark.parametrize("kind", ["fifo", "zero", "huge", "bomb", "tag", "setup"])
def test_hostile_slurm_settings_are_refused_in_one_line(tmp_path, kind):
    from jacquard_cl_gen.errors import JclError

    path = tmp_path / "cluster.yaml"
    if kind == "bomb":  # nine levels of nine aliases: 9**9 strings once expanded
        lines = ["l0: &l0 [x, x, x, x, x, x, x, x, x]"]
        lines += [f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]" for k in range(1, 9)]
        path.write_text("\n".join(lines) + "\nsetup: *l8\n")
    elif kind == "tag":
        path.write_text("setup: !!python/object/apply:os.system ['touch pwned']\n")
    elif kind == "setup":
        path.write_text("setup:\n  - [module, load]\n")
    else:
        _plant(path, kind)
    with pytest.raises(JclError) as caught:
        _slurm_settings(path)
    message = str(caught.value)
    assert "\n" not in message and str(path) in message
    assert not (tmp_path / "pwned").exists()
