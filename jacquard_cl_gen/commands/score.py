"""``jcl-gen score``: thin wrapper of :func:`jacquard_cl_gen.score.score_predictions`."""

import click

# the preset names, spelt out so that `--help` does not import numpy / cv2
DECODE_PRESETS = ("canonical", "grconvnet")


def _width_scale(ctx, param, value):
    if value is None or value == "build":
        return value
    try:
        return float(value)
    except ValueError:
        raise click.BadParameter(f"expected a number of pixels or 'build', got {value!r}") from None


@click.command("score")
@click.argument("build", type=click.Path(path_type=str))
@click.argument("predictions", type=click.Path(path_type=str))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Also write the scores (decode config, per-task accuracies, matrices) as JSON.",
)
@click.option(
    "--split",
    type=click.Choice(["test", "val"]),
    default="test",
    show_default=True,
    help="Split the predictions were made for.",
)
@click.option(
    "--decode",
    "decode",
    type=click.Choice(DECODE_PRESETS),
    default="canonical",
    show_default=True,
    help="How maps become grasps: 'canonical' (the benchmark's) or 'grconvnet' (exactly as the "
    "public GR-ConvNet code: angle smoothed after atan2, border exclusion, skimage's plateaus).",
)
@click.option(
    "--width-scale",
    "width_scale",
    callback=_width_scale,
    default=None,
    metavar="PX|build",
    help="W the width maps were trained with (pixels at the build's image size), or 'build'. "
    "Default: the predictions file's width_scale, else the build's for --decode canonical; "
    "--decode grconvnet refuses to guess (150 for maps of the public code's training).",
)
def command(build, predictions, output, split, decode, width_scale):
    """Score PREDICTIONS (.h5 or .npz: maps or grasps per task) against BUILD (folder or .h5).

    Prints 1-GA, 10-GA (the paper's: hits / 10 x images), 10-GA any (GR-ConvNet's: images
    with a hit among 10) and Ac per task, and the decoding used; with after/<i> rows also
    A_i and BF_i. The file format is described in docs/metrics.md.
    """
    from ..errors import PredictionError
    from ..fileio import check_output
    from ..score import format_table, score_predictions, write_scores

    if output:  # before the work: -o over a device node, FIFO, link or folder is refused
        check_output(output, "scores")
    try:
        scores = score_predictions(
            build, predictions, split=split, decode=decode, width_scale=width_scale
        )
    except MemoryError as exc:  # e.g. a hand-made build of 2 M ground-truth rows per sample
        raise PredictionError(
            f"{predictions}: scoring against {build} ran out of memory "
            f"({' '.join(str(exc).split()) or 'MemoryError'}); its ground-truth grasps or the "
            f"predictions are far larger than a real build's"
        ) from None
    if output:
        write_scores(scores, output)
    click.echo(format_table(scores))
