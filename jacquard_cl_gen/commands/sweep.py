"""``jcl-gen sweep``: every (method, order, seed, λ) run of Table 1, through submitit."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import JclError
from ..train.catalogue import method_entry, table1_grids


def _ints(text, option):
    if text is None:
        return None
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise JclError(f"{option}: expected comma-separated integers, got {text!r}") from None


def _grid(text, option):
    from ..train.config import grid_values

    return None if text.strip().lower() == "none" else grid_values(text, option)


def _grid_options(command):
    """``--grid-<method>`` for each method of the catalogue with a λ grid, its Table 1 values
    as the default."""
    for method, values in reversed(list(table1_grids().items())):
        entry = method_entry(method)
        command = click.option(
            f"--grid-{method}",
            f"grid_{method.replace('-', '_')}",
            default=",".join(_number(v) for v in values),
            show_default=True,
            help=f"{entry.label} {entry.grid} values chosen by validation "
            f"('none': the config's {entry.grid}).",
        )(command)
    return command


def _number(value: float) -> str:
    """``1e4`` rather than ``10000`` for a power of ten; ``%g`` otherwise."""
    text = f"{value:.0e}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")
    return text if float(text) == value else f"{value:g}"


@click.command("sweep")
@click.argument("build", type=click.Path(exists=True))
@click.option(
    "-o",
    "--out",
    "out_dir",
    default="results",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Results folder (what report reads).",
)
@click.option("--methods", help="Comma-separated methods [every method of the catalogue: Table 1].")
@click.option("--orders", help="Comma-separated task orders [every order of the build].")
@click.option(
    "--seeds",
    default="0",
    show_default=True,
    help="Comma-separated seeds; with several, results go to <out>/seed<S>/.",
)
@_grid_options
@click.option("--grid-epochs", default=2, show_default=True, help="Epochs per task in the grid.")
@click.option(
    "--profile",
    type=click.Choice(["paper", "cpu"]),
    default="paper",
    show_default=True,
    help="Training profile of every run (see jcl-gen train).",
)
@click.option("--quick", is_flag=True, help="CPU smoke profile of jcl-gen train for every run.")
@click.option("--tasks", type=int, help="Only the first K tasks of each order.")
@click.option("--epochs", type=int, help="Epochs per task over the profile's.")
@click.option(
    "--init",
    type=click.Path(exists=True, dir_okay=False),
    help="State dict every run starts from (see jcl-gen train --init).",
)
@click.option(
    "--weights",
    type=click.Choice(["final", "tasks", "none"]),
    default="final",
    show_default=True,
    help="Weights each run saves (see jcl-gen train).",
)
@click.option(
    "--executor",
    type=click.Choice(["local", "slurm"]),
    default="local",
    show_default=True,
    help="local: N jobs on this machine; slurm: a job array.",
)
@click.option("--parallel", default=1, show_default=True, help="local: runs at once.")
@click.option(
    "--devices",
    help="local: GPU ids shared round-robin by the parallel jobs "
    "(each job sees one as CUDA_VISIBLE_DEVICES) [none: CPU].",
)
@click.option(
    "--cores",
    type=int,
    help="local: cores to split; each job gets cores // "
    "parallel torch threads [the cores of this process].",
)
@click.option(
    "--slurm-config",
    type=click.Path(exists=True, dir_okay=False),
    help="YAML with partition, gpus, cpus, time, array_parallelism, mem, account, qos, "
    "constraint, signal_delay, setup, max_requeues; options below override it.",
)
@click.option("--partition", help="slurm: partition.")
@click.option("--gpus", type=int, help="slurm: GPUs per run [1].")
@click.option("--cpus", type=int, help="slurm: CPUs per run [4].")
@click.option(
    "--time",
    "time_limit",
    help="slurm: time limit per job, minutes or "
    "[D-]HH:MM:SS [240]; a job signalled before it checkpoints and is requeued.",
)
@click.option("--array-parallelism", type=int, help="slurm: array tasks at once [32].")
@click.option(
    "--signal-delay",
    type=int,
    help="slurm: seconds before the time limit at which a job is signalled "
    "to checkpoint and requeue itself [120].",
)
@click.option(
    "--max-requeues",
    type=int,
    help="slurm: times a job may reach its time limit and be requeued; then "
    "its run is failed (a preemption does not count) [10].",
)
@click.option("--workers", default=0, show_default=True, help="DataLoader workers per run.")
@click.option("--cache", is_flag=True, help="Keep decoded images in memory (see jcl-gen train).")
@click.option(
    "--device",
    default="auto",
    show_default=True,
    help="--dry-run: device the step time is measured on.",
)
@click.option(
    "--dry-run",
    is_flag=True,
    help="Print the plan with an estimated cost per run "
    "(from a measured step time); submit nothing.",
)
@click.option(
    "--status",
    "show_status",
    is_flag=True,
    help="Print each run's state: pending, "
    "running, done, failed (with the last line of its log and the log's path).",
)
def command(
    build,
    out_dir,
    methods,
    orders,
    seeds,
    grid_epochs,
    profile,
    quick,
    tasks,
    epochs,
    init,
    weights,
    executor,
    parallel,
    devices,
    cores,
    slurm_config,
    partition,
    gpus,
    cpus,
    time_limit,
    array_parallelism,
    signal_delay,
    max_requeues,
    workers,
    cache,
    device,
    dry_run,
    show_status,
    **grid_options,
):
    """Train every run of Table 1 on BUILD: each run is what jcl-gen train does for the
    same options, written to OUT where jcl-gen report reads it.

    Starting the same sweep again skips finished runs, resumes interrupted ones from their
    last epoch checkpoint and refuses results or a sweep of other options in OUT.
    """
    plan = _plan(
        build,
        out_dir,
        methods,
        orders,
        seeds,
        grid_epochs=grid_epochs,
        profile=profile,
        quick=quick,
        tasks=tasks,
        epochs=epochs,
        init=init,
        weights=weights,
        grid_options=grid_options,
    )
    if show_status:
        _show_status(plan, methods)
        return
    from .train import _require_torch

    _require_torch()
    if dry_run:
        _dry_run(plan, device)
        return
    from ..signals import StopSignals
    from ..train.sweep.executors import load_slurm_settings
    from ..train.sweep.start import LocalSettings, start_sweep

    slurm = None
    if executor == "slurm":
        slurm = load_slurm_settings(
            slurm_config,
            partition=partition,
            gpus=gpus,
            cpus=cpus,
            time=time_limit,
            array_parallelism=array_parallelism,
            signal_delay=signal_delay,
            max_requeues=max_requeues,
        )
    local = LocalSettings(parallel=parallel, devices=_ints(devices, "--devices") or (), cores=cores)
    # SIGTERM / SIGHUP unwind as Ctrl-C does: a local sweep stops its jobs before it exits
    with StopSignals():
        outcome = start_sweep(
            plan, executor=executor, local=local, slurm=slurm, workers=workers, cache=cache
        )
    _report(outcome, build, out_dir, executor)


def _plan(build, out_dir, methods, orders, seeds, *, grid_options, init, **options):
    """The SweepPlan of the command's options (paths made absolute, lists parsed)."""
    from ..train.sweep.plan import SweepPlan

    grids = tuple(
        (m, v)
        for m, v in (
            (m, _grid(grid_options[f"grid_{m.replace('-', '_')}"], f"--grid-{m}"))
            for m in table1_grids()
        )
        if v is not None
    )
    return SweepPlan(
        build=str(Path(build).resolve()),
        out=str(Path(out_dir).resolve()),
        **(
            {"methods": tuple(m.strip() for m in methods.split(",") if m.strip())}
            if methods
            else {}
        ),
        orders=_ints(orders, "--orders"),
        seeds=_ints(seeds, "--seeds"),
        grids=grids,
        init=str(Path(init).resolve()) if init else None,
        **options,
    )


def _show_status(plan, methods) -> None:
    """``--status``: the plan the folder's sweep was started with, narrowed to the methods,
    orders and seeds given."""
    from ..progress import echo
    from ..train.sweep.start import status_lines, status_plan, sweep_status

    given = click.get_current_context().get_parameter_source("seeds")
    plan = status_plan(
        plan,
        methods=plan.methods if methods else None,
        orders=plan.orders,
        seeds=plan.seeds if given == click.core.ParameterSource.COMMANDLINE else None,
    )
    lines, summary = status_lines(sweep_status(plan))
    click.echo("\n".join(lines))
    echo(summary)


def _dry_run(plan, device) -> None:
    """``--dry-run``: each run with its estimated cost; nothing submitted."""
    from ..progress import echo
    from ..train.sweep.estimate import estimate, plan_lines
    from ..train.sweep.start import check_folder

    runs, _ = check_folder(plan)
    lines, summary = plan_lines(runs, estimate(plan.build, runs, device))
    click.echo("\n".join(lines))
    echo(summary)


def _report(outcome, build, out_dir, executor) -> None:
    """What a start did: runs skipped, runs submitted, the first failure as the error, and
    the result files there are."""
    from ..progress import echo

    for run_id, why in outcome["skipped"]:
        echo(f"{run_id}: skipped, {why}")
    ids = sorted({str(job.job_id) for job in outcome["jobs"]})
    echo(
        f"{len(outcome['submitted'])} runs submitted to {executor}"
        + (f" (jobs {', '.join(ids)})" if ids else "")
        + f"; jcl-gen sweep {build} -o {out_dir} --status shows them"
    )
    if "failed" in outcome and outcome["failed"]:
        raise JclError(
            f"{len(outcome['failed'])} job(s) failed: {outcome['failed'][0]}; "
            f"jcl-gen sweep {build} -o {out_dir} --status shows each run"
        )
    for run in outcome["runs"]:
        if run.result_path.exists():
            click.echo(run.result_path)
