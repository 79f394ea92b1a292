"""``jcl-gen sample DIR``: write a synthetic dataset in the exact Jacquard layout."""

import click

from ..progress import echo


@click.command("sample")
@click.argument("directory", type=click.Path(file_okay=False, path_type=str))
@click.option(
    "--scale",
    type=click.Choice(["tiny", "demo"]),
    default="demo",
    show_default=True,
    help="tiny: a few scenes per category (tests); demo: >= 150 scenes per category.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Same seed, same bytes.")
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Processes (default: the CPU count). The output does not depend on it.",
)
@click.option(
    "--force", is_flag=True, help="Replace DIR if it holds an earlier sample (never other files)."
)
def command(directory, scale, seed, workers, force):
    """Write a synthetic Jacquard release (+ ShapeNetSem-style metadata.csv) to DIRECTORY."""
    from ..errors import JclError
    from ..sample import write_sample

    try:  # written to a temporary folder, removed on failure: nothing half-written stays
        summary = write_sample(directory, scale=scale, seed=seed, workers=workers, force=force)
    except OSError as exc:  # full disk, read-only folder, file size limit
        where = f" {exc.filename}" if exc.filename else ""
        raise JclError(
            f"{directory}: cannot write the sample{where}: {exc.strerror or exc}"
        ) from None
    echo(summary.line())
