"""``jcl-gen train``: one method, one task order → ``<out>/<method>-order<N>.json``."""

from pathlib import Path

import click

from ..errors import JclError
from ..train.catalogue import CATALOGUE, grid_parameters, hyperparameters
from ..train.config import EVAL_EVERY


def one_line(exc: JclError) -> JclError:
    """The error itself, or for one re-raised by a DataLoader worker (its message then holds
    "Caught ... in DataLoader worker process N" and the worker's traceback) the original line."""
    text = str(exc)
    if "\n" not in text:
        return exc
    last = [line for line in text.splitlines() if line.strip()][-1]
    name = type(exc).__name__
    for prefix in (f"{type(exc).__module__}.{name}: ", f"{name}: "):
        if last.startswith(prefix):
            last = last[len(prefix) :]
    return type(exc)(last)


def _require_torch():
    """Import the trainer (which imports torch); a one-line error when torch is missing."""
    try:
        from ..train import loop  # noqa: F401  (torch is imported only inside train/)
    except ImportError as exc:
        if exc.name != "torch" and "torch" not in str(exc):
            raise
        # the README's command (the CPU build), not the [train] extra: resolving torch
        # through the extra can pull a multi-GB CUDA build
        command = click.get_current_context(silent=True)
        name = command.command_path if command is not None else "jcl-gen train"
        raise JclError(
            f"{name} needs PyTorch, which is not installed: "
            "pip install torch==2.13.0 (the CPU build the README installs; "
            "any torch 2.x works)"
        ) from None


def _method_help() -> str:
    return "; ".join(f"{e.name}: {e.summary}" for e in CATALOGUE) + "."


def _hyperparameter_options(command):
    """One option per method hyperparameter of the catalogue, its default shown."""
    for spec in reversed(hyperparameters()):
        shown = "unset" if spec.default is None else f"{spec.default:g}"
        command = click.option(
            spec.flag,
            spec.name,
            type=float if spec.kind == "float" else int,
            help=f"{spec.help} [{shown}]",
        )(command)
    return command


@click.command("train")
@click.argument("build", type=click.Path(exists=True))
@click.option("--method", "-m", required=True, help=_method_help())
@click.option("--order", default=0, show_default=True, help="Task order index of the build.")
@click.option("--epochs", type=int, help="Epochs per task [20; --quick: 1].")
@click.option("--size", type=int, help="Network input size in pixels [build size; --quick: 32].")
@click.option("--batch-size", type=int, help="Images per step [8].")
@click.option("--lr", type=float, help="Initial Adam learning rate [5e-5].")
@_hyperparameter_options
@click.option(
    "--grid",
    help=f"{'/'.join(m.upper() for m in grid_parameters())}: "
    "comma-separated values of its strength, chosen by validation.",
)
@click.option("--grid-epochs", default=2, show_default=True, help="Epochs per task in the grid.")
@click.option("--device", default="auto", show_default=True, help="auto, cpu or cuda[:N].")
@click.option("--seed", default=0, show_default=True)
@click.option(
    "--profile",
    type=click.Choice(["paper", "cpu"]),
    default="paper",
    show_default=True,
    help="paper: the paper's protocol (224 px, 20 epochs, lr 5e-5 x 0.9/epoch, public "
    "loss); cpu: a protocol that learns grasps on 2 CPU cores (64 px, 20 epochs, "
    "lr 1e-3 x 0.9/epoch, grasp-pixel loss terms). Explicit options override it.",
)
@click.option(
    "--class-weight", type=float, help="Weight of the class cross-entropy [paper 1.0; cpu 0.1]."
)
@click.option(
    "--positive-weight",
    type=float,
    help="Weight of the grasp-pixel angle/width loss terms [paper 0; cpu 1.0].",
)
@click.option(
    "--quick",
    is_flag=True,
    help="CPU smoke profile: 32 px, 1 epoch, 16 train / 20 val+test images per task.",
)
@click.option("--tasks", type=int, help="Only the first K tasks of the order.")
@click.option(
    "--online",
    is_flag=True,
    help="Online protocol: one pass over each task's training stream in batches of "
    "--batch-size (1 epoch, no best-epoch selection), the test accuracy of every seen task "
    "measured every --eval-every samples and at each task's end (the result's anytime curve). "
    "Not for methods with a joint stage or an extra pass after each task "
    f"({', '.join(e.name for e in CATALOGUE if e.joint or e.task_end_pass is not None)}).",
)
@click.option(
    "--eval-every",
    type=int,
    help="With --online: training samples between two points of the curve, counted over "
    f"the run [{EVAL_EVERY}].",
)
@click.option("--workers", default=0, show_default=True, help="DataLoader workers.")
@click.option(
    "--precision",
    type=click.Choice(["fp32", "bf16"]),
    help="Compute precision of "
    "the network: bf16 autocast is ~2-3x faster on CPUs with AVX512-BF16/AMX and on "
    "recent GPUs; weights and optimiser stay fp32 [fp32].",
)
@click.option(
    "--channels-last/--no-channels-last",
    default=None,
    help="NHWC memory format for the network (a speed switch) [off].",
)
@click.option(
    "--multi-head",
    is_flag=True,
    default=None,
    help="One class head per task, picked by the task id at training and test (a build "
    "whose scenario gives task labels at training and test, docs/training.md).",
)
@click.option(
    "--compile",
    "compile_model",
    is_flag=True,
    help="torch.compile the network "
    "(slow first steps while it compiles; needs a C++ compiler on CPU).",
)
@click.option(
    "--threads",
    type=int,
    help="torch threads [the CPUs free for this process: "
    "CPUs less the 1-minute load average, at least 1, at most one per core; printed "
    "and recorded in the result]. Give it to compare runs bit for bit.",
)
@click.option(
    "--cache",
    is_flag=True,
    help="Keep decoded images in memory after the first "
    "epoch (~7 bytes per pixel per scene; same results, less inflate per epoch).",
)
@click.option(
    "--weights",
    type=click.Choice(["final", "tasks", "none"]),
    default="final",
    show_default=True,
    help="Save the final weights as <out>/<run>.weights.pt; "
    "tasks: also after each task (<run>.after<i>.weights.pt).",
)
@click.option(
    "--init",
    "init",
    type=click.Path(dir_okay=False),
    help="Start from this state dict instead of the seeded initialisation: a "
    "GR-ConvNet state_dict() (its tensor names map 1:1 onto ours), a GraspNet state "
    "dict or a jcl-gen .weights.pt; read with weights_only=True.",
)
@click.option(
    "-o",
    "--out",
    "out_dir",
    default="results",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Results folder.",
)
def command(
    build,
    method,
    order,
    epochs,
    size,
    batch_size,
    lr,
    grid,
    grid_epochs,
    device,
    seed,
    profile,
    class_weight,
    positive_weight,
    quick,
    tasks,
    online,
    eval_every,
    workers,
    precision,
    channels_last,
    multi_head,
    compile_model,
    threads,
    cache,
    weights,
    init,
    out_dir,
    **method_options,
):
    """Train the reference GR-ConvNet on BUILD with a continual-learning METHOD.

    Resumes from <out>/.<method>-order<N>.ckpt (written after every epoch)
    when a run with the same options was interrupted; the result file equals
    an uninterrupted run's. Wall times go to <out>/timing/<method>-order<N>.json.
    """
    _require_torch()
    from ..progress import echo
    from ..train.config import (
        TrainConfig,
        grid_values,
        online_config,
        profile_config,
        quick_config,
    )
    from ..train.grid import run_training

    config = profile_config(
        TrainConfig(method=method, order=order, seed=seed, tasks=tasks), profile
    )
    if quick:
        config = quick_config(config)
    if online:
        config = online_config(config, eval_every)
    elif eval_every is not None:
        raise JclError("--eval-every needs --online (the curve of the online protocol)")
    given = dict(
        epochs=epochs,
        size=size,
        batch_size=batch_size,
        lr=lr,
        class_weight=class_weight,
        positive_weight=positive_weight,
        precision=precision,
        channels_last=channels_last,
        multi_head=multi_head or None,
        **method_options,
    )
    config = config.replace(**{k: v for k, v in given.items() if v is not None})
    try:  # the library checks the outputs, sets the threads and handles the stop signals
        result = run_training(
            build,
            config,
            out_dir,
            grid=grid_values(grid) if grid else None,
            grid_epochs=grid_epochs,
            threads="auto" if threads is None else threads,
            device=device,
            workers=workers,
            compile=compile_model,
            weights=weights,
            cache=cache,
            init=init,
        )
    except JclError as exc:
        raise one_line(exc) from None
    one = result["metrics"]["one_grasp"]
    echo(
        f"{result['name']}: A1 {100 * one['final_A']:.1f}%"
        + (f", BF1 {100 * one['final_BF']:.1f}%" if one["final_BF"] is not None else "")
        + f", {result['total_seconds']:.1f} s on {result['device']}"
    )
    if result.get("quick"):
        echo(
            f"{result['name']}: --quick is a smoke test (a few images, one short epoch): "
            f"its accuracies are not benchmark results"
        )
    click.echo(Path(out_dir) / f"{result['name']}.json")
