"""``jcl-gen preview``: thin wrapper of :func:`jacquard_cl_gen.builder.preview.contact_sheet`."""

import click


@click.command("preview")
@click.argument("target", type=click.Path(path_type=str))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=str),
    required=True,
    help="Image to write; the suffix picks the format (.png, .jpg, .webp, .bmp, .tif).",
)
@click.option(
    "--scenes",
    type=click.IntRange(min=1),
    default=6,
    show_default=True,
    help="Scenes per row (the same in every row).",
)
@click.option(
    "--split", type=click.Choice(["train", "val", "test"]), default="test", show_default=True
)
@click.option(
    "--grasps",
    "grasps_per_scene",
    type=click.IntRange(min=0),
    default=10,
    show_default=True,
    help="Grasp rectangles drawn per scene.",
)
@click.option(
    "--tile",
    type=click.IntRange(min=16),
    default=None,
    help="Tile side in pixels (default: the image size, enlarged to at least 160).",
)
def command(target, output, scenes, split, grasps_per_scene, tile):
    """A contact sheet of TARGET: one row per task, the same scenes, grasps overlaid."""
    from ..builder.preview import contact_sheet
    from ..fileio import check_output

    check_output(output, "sheet")  # before the work; the write checks again
    path = contact_sheet(
        target, output, scenes=scenes, split=split, grasps_per_scene=grasps_per_scene, tile=tile
    )
    click.echo(str(path))
