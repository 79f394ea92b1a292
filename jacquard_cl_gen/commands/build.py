"""``jcl-gen build``: thin wrapper of :func:`jacquard_cl_gen.builder.build`."""

import click


@click.command("build")
@click.argument("recipe", metavar="RECIPE")
@click.option(
    "--jacquard-root",
    type=click.Path(path_type=str),
    default=None,
    help="Jacquard root (a part, the folder of parts, a merged folder or the sample "
    "archive). Default: recipe source.root, then $JACQUARD_ROOT.",
)
@click.option(
    "--metadata",
    type=click.Path(path_type=str),
    default=None,
    help="ShapeNetSem metadata.csv (or ShapeNetCore folder, or object_id,category CSV). "
    "Default: recipe source.metadata, then $SHAPENET_METADATA; not needed when "
    "the recipe names every category by its objects.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=str),
    default=None,
    help="Output folder for <name>.h5 and manifest.json (default: ./out).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Decode/render processes (default: CPU count). The output does not depend on it.",
)
@click.option(
    "--sample",
    type=click.Choice(["demo", "tiny"]),
    is_flag=False,
    flag_value="demo",
    default=None,
    metavar="[demo|tiny]",
    help="Build from a synthetic sample, generated once in $JCL_CACHE or "
    "~/.cache/jacquard-cl-gen: demo (the default; ~700 MB, for recipe default) "
    "or tiny (~50 MB, for recipe tiny).",
)
@click.option(
    "--force", is_flag=True, help="Replace existing outputs (only once the new build is complete)."
)
def command(recipe, jacquard_root, metadata, out_dir, workers, sample, force):
    """Select, split and render the tasks of RECIPE; write HDF5 + manifest.

    RECIPE is the name of a shipped recipe (default, object-wise, tiny, jacquard-samples, and
    the scenarios class-incremental, object-incremental, pose-incremental, nic of
    docs/scenarios.md; `jcl-gen recipes` lists them) or a path: an argument with a '/' or ending in .yaml/.yml
    is a path, anything else a name (a file called 'default' here is ./default).

    \b
      jcl-gen build default --sample                 # the paper's benchmark on the demo sample
      jcl-gen build tiny --sample tiny               # seconds: the whole pipeline, small
      jcl-gen build class-incremental --sample tiny  # a category per task (docs/scenarios.md)
      jcl-gen build default --jacquard-root DIR --metadata metadata.csv
      jcl-gen build jacquard-samples --jacquard-root Jacquard_Samples

    Outputs are written under temporary names and renamed at the end; one build at a time
    holds the --out folder (a second one stops at once). Ctrl-C, SIGTERM and SIGHUP stop the
    build and remove its partial files.
    """
    from ..builder import build
    from ..resources import resolve

    result = build(
        resolve(recipe, "recipe"),
        out_dir,
        jacquard_root=jacquard_root,
        metadata=metadata,
        workers=workers,
        force=force,
        sample=sample or False,
    )
    click.echo(str(result.h5_path))
