"""``jcl-gen weights import``: a state dict of the reference network → a weights file."""

import click

from ..errors import JclError
from .train import _require_torch, one_line


@click.group("weights")
def command():
    """Weights files for `jcl-gen predict`."""


@command.command("import")
@click.argument("state_dict", type=click.Path(exists=True, dir_okay=False))
@click.argument("build", type=click.Path(exists=True))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="Weights file to write (NAME.weights.pt).",
)
@click.option(
    "--size",
    type=int,
    help="Network input size the model was trained at [the build's image size].",
)
def import_command(state_dict, build, output, size):
    """Make the weights file `jcl-gen predict` takes from STATE_DICT, a file written by
    `torch.save(model.state_dict(), ...)` of the reference network (GraspNet, Avalanche's
    GraspModel or a DataParallel wrapper of either), trained on BUILD.

    BUILD gives the classes, the width scale and the provenance recorded in the file; the
    class head must have one row per class of BUILD. STATE_DICT is read with
    torch.load(weights_only=True): nothing in it can run code.

    Then: jcl-gen predict BUILD OUTPUT, and jcl-gen score BUILD predictions.h5.
    """
    _require_torch()
    from ..fileio import check_output
    from ..train.weights import import_weights

    check_output(output, "weights file")
    try:
        path = import_weights(state_dict, build, output, size=size)
    except JclError as exc:
        raise one_line(exc) from None
    click.echo(path)
