"""``jcl-gen verify``: thin wrapper of :func:`jacquard_cl_gen.builder.verify.verify`."""

import sys

import click


@click.command("verify")
@click.argument("target", type=click.Path(path_type=str))
@click.option(
    "--manifest",
    default=None,
    metavar="NAME|PATH",
    help="Reference manifest: a shipped one by name (jacquard-cl-sample, tiny-sample; "
    "`jcl-gen recipes` lists them) or a path (with a '/' or ending in .json). "
    "Default: the build's own manifest.json.",
)
@click.option(
    "--sources",
    type=click.Path(file_okay=False, path_type=str),
    default=None,
    help="Jacquard root: also re-hash every source file the manifest lists.",
)
@click.option(
    "--metadata",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="The metadata file the build read, where it lies (as `build --metadata`; the real "
    "release's metadata.csv is not under the Jacquard root). Default with --sources: the file "
    "under the root, else $SHAPENET_METADATA. Given alone, only it is re-hashed.",
)
def command(target, manifest, sources, metadata):
    """Re-hash the build in TARGET (folder or .h5) against a manifest; exit 0 only if all match.

    Compares every group, dataset and attribute of the file, every array's content, the
    output files and (with --sources) the source files; see docs/benchmark.md.

    
      jcl-gen verify out/ --manifest jacquard-cl-sample   # a build of: jcl-gen build default --sample
      jcl-gen verify out/ --sources DIR                   # also re-hash the Jacquard files
      jcl-gen verify out/ --sources DIR --metadata ../metadata.csv
    """
    from ..builder.verify import verify
    from ..resources import resolve

    report = verify(
        target,
        manifest=None if manifest is None else resolve(manifest, "manifest"),
        sources=sources,
        metadata=metadata,
    )
    for line in report.notes:
        click.echo(f"note: {line}")
    for line in report.mismatches:
        click.echo(f"MISMATCH {line}")
    for line in report.diagnosis:
        click.echo(f"diagnosis: {line}")
    checked = (
        f"{report.checked_objects} objects with their attributes, {report.checked_arrays} arrays"
        + (
            f", {report.checked_sources} source files"
            if sources is not None or metadata is not None
            else ""
        )
    )
    if report.ok:
        click.echo(f"OK: {report.h5_path} matches {report.manifest_path} ({checked})")
        return
    click.echo(f"FAILED: {len(report.mismatches)} mismatches ({checked} checked)", err=True)
    sys.exit(1)
