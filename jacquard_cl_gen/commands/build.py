"""``jcl-gen build``: thin wrapper of :func:`jacquard_cl_gen.builder.build`."""
import click


@click.command("build")
@click.argument("recipe", type=click.Path(dir_okay=False, path_type=str))
@click.option("--jacquard-root", type=click.Path(path_type=str), default=None,
              help="Jacquard root (a part, the folder of parts or a merged folder). "
                   "Default: recipe source.root, then $JACQUARD_ROOT.")
@click.option("--metadata", type=click.Path(path_type=str), default=None,
              help="ShapeNetSem metadata.csv (or ShapeNetCore folder, or object_id,category CSV). "
                   "Default: recipe source.metadata, then $SHAPENET_METADATA.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), default=None,
              help="Output folder for <name>.h5 and manifest.json (default: ./out).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Decode/render processes (default: CPU count). The output does not depend on it.")
@click.option("--sample", is_flag=True,
              help="Build from the synthetic demo sample (generated in $JCL_CACHE or "
                   "~/.cache/jacquard-cl-gen when missing).")
@click.option("--force", is_flag=True,
              help="Replace existing outputs (only once the new build is complete).")
def command(recipe, jacquard_root, metadata, out_dir, workers, sample, force):
    """Select, split and render the tasks of RECIPE; write HDF5 + manifest.

    Outputs are written under temporary names and renamed at the end; one build at a time
    holds the --out folder (a second one stops at once). Ctrl-C, SIGTERM and SIGHUP stop the
    build and remove its partial files.
    """
    from ..builder import build
    result = build(recipe, out_dir, jacquard_root=jacquard_root, metadata=metadata, workers=workers,
                   force=force, sample=sample)
    click.echo(str(result.h5_path))
