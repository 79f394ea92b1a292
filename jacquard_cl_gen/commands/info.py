"""``jcl-gen info``: thin wrapper of :func:`jacquard_cl_gen.builder.reader.describe`."""

import click


@click.command("info")
@click.argument("target", type=click.Path(path_type=str))
def command(target):
    """Describe the build in TARGET (folder or .h5): tasks, splits, classes, orders, versions."""
    from ..builder.reader import describe, format_description

    click.echo(format_description(describe(target)))
