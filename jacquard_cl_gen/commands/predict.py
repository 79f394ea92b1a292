"""``jcl-gen predict``: saved weights + a build → the predictions file ``jcl-gen score`` reads."""

import click

from ..errors import JclError
from .train import _require_torch, one_line


@click.command("predict")
@click.argument("build", type=click.Path(exists=True))
@click.argument("weights", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option(
    "-o",
    "--output",
    default="predictions.h5",
    show_default=True,
    type=click.Path(dir_okay=False),
    help="Predictions file (.h5, .hdf5 or .npz).",
)
@click.option(
    "--split",
    type=click.Choice(["test", "val", "train"]),
    default="test",
    show_default=True,
    help="Split to predict (score with the same --split).",
)
@click.option("--task", "tasks", multiple=True, help="Only this task (repeatable) [all].")
@click.option("--device", default="auto", show_default=True, help="auto, cpu or cuda[:N].")
@click.option("--batch-size", default=16, show_default=True, help="Images per forward pass.")
@click.option("--workers", default=0, show_default=True, help="DataLoader workers.")
@click.option(
    "--threads",
    type=int,
    help="torch threads [as jcl-gen train: the CPUs free for "
    "this process, at least 1, at most one per core].",
)
def command(build, weights, output, split, tasks, device, batch_size, workers, threads):
    """Run the model in WEIGHTS (from `jcl-gen train`) on every task of BUILD.

    Any build with the training build's classes works (your own recipe too).
    Then: jcl-gen score BUILD predictions.h5 gives the trainer's test numbers.

    Several WEIGHTS, a run's per-task files (`train --weights tasks`:
    RUN.after0.weights.pt RUN.after1.weights.pt ...), give one file with after/<i> rows
    over the run's order: `jcl-gen score` of it is the whole accuracy matrix and
    `jcl-gen record` turns it into a result file.
    """
    _require_torch()
    from ..fileio import check_output
    from ..progress import echo
    from ..train.predict import predict_build, predict_run
    from ..train.speed import set_threads

    check_output(output, "predictions file")  # before the work; the write checks again
    echo(set_threads(threads))
    try:
        if len(weights) > 1:
            if tasks:
                raise click.UsageError("--task and several WEIGHTS: a run's rows cover its order")
            info = predict_run(
                build,
                weights,
                output,
                split=split,
                device=device,
                batch_size=batch_size,
                workers=workers,
            )
            info["tasks"] = info["order"]
        else:
            info = predict_build(
                build,
                weights[0],
                output,
                split=split,
                device=device,
                batch_size=batch_size,
                workers=workers,
                tasks=tasks or None,
            )
    except JclError as exc:
        raise one_line(exc) from None
    rows = f", after/ rows 0..{info['rows'] - 1}" if "rows" in info else ""
    echo(
        f"{len(info['tasks'])} tasks ({split}){rows}, network at {info['size']} px, "
        f"{info['predicted']}{' + class logits' if info['class_logits'] else ''}"
    )
    click.echo(info["path"])
