"""``jcl-gen record``: predictions files of a run → the result file ``jcl-gen report`` reads."""

import click

from .score import DECODE_PRESETS, _width_scale


@click.command("record")
@click.argument("build", type=click.Path(exists=True, path_type=str))
@click.argument("predictions", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False, path_type=str),
    help="Result JSON to write (e.g. results/my-method-order0.json).",
)
@click.option(
    "--method", "-m", required=True, help="Your method's name (Table 1 groups runs by it)."
)
@click.option("--label", help="How Table 1 and Figure 6 name it [the method name].")
@click.option(
    "--order",
    type=int,
    default=None,
    help="Task order index of the build [the file's order attribute, else 0].",
)
@click.option(
    "--val",
    "validation",
    multiple=True,
    type=click.Path(path_type=str),
    help="Validation-split predictions after each position (repeat, in order): Figure 6's curve.",
)
@click.option("--joint", is_flag=True, help="One joint training stage over all tasks (one row).")
@click.option(
    "--memory/--no-memory",
    default=None,
    help="Whether the method keeps a memory of past samples (Table 1's section).",
)
@click.option(
    "--decode",
    type=click.Choice(DECODE_PRESETS),
    default="canonical",
    show_default=True,
    help="How maps become grasps (as jcl-gen score).",
)
@click.option(
    "--width-scale",
    "width_scale",
    callback=_width_scale,
    default=None,
    metavar="PX|build",
    help="W the width maps were trained with (as jcl-gen score).",
)
@click.option("--profile", default="custom", show_default=True, help="Name of your protocol.")
@click.option(
    "--epochs",
    type=click.IntRange(min=0),
    help="Epochs per task, 0 for a method that does not train (stamped on Table 1 and Figure 6).",
)
@click.option("--quick", is_flag=True, help="Mark the run a smoke test, not a benchmark result.")
def command(
    build,
    predictions,
    output,
    method,
    label,
    order,
    validation,
    joint,
    memory,
    decode,
    width_scale,
    profile,
    epochs,
    quick,
):
    """Turn PREDICTIONS of a run on BUILD into a result file, scored as `jcl-gen score` scores.

    PREDICTIONS is one file with after/<i> rows (e.g. from `jcl-gen predict BUILD
    run.after0.weights.pt run.after1.weights.pt ...`) or one file per training position,
    file i holding tasks/<task_id> for every task of the order after training its first
    i + 1 tasks. Then: jcl-gen report results/ puts your method beside the baselines.
    """
    from ..progress import echo
    from ..score.record import describe, record_predictions

    result = record_predictions(
        build,
        predictions,
        output,
        method=method,
        label=label,
        order=order,
        validation=validation or None,
        joint=joint,
        decode=decode,
        width_scale=width_scale,
        memory=memory,
        profile=profile,
        epochs=epochs,
        quick=quick,
    )
    echo(describe(result))
    click.echo(output)
