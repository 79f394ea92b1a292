"""``jcl-gen recipes``: list the shipped recipes and manifests, or copy one out to edit."""

import click


@click.command("recipes")
@click.option(
    "--copy",
    "copy_name",
    metavar="NAME",
    default=None,
    help="Copy the shipped recipe (or manifest) NAME to DEST for editing.",
)
@click.option("--force", is_flag=True, help="With --copy: replace an existing DEST file.")
@click.argument("destination", required=False, metavar="[DEST]")
def command(copy_name, force, destination):
    """List the recipes and manifests shipped with jcl-gen, with what each is.

    Use a name anywhere a recipe or manifest is asked for (`jcl-gen build default`,
    `jcl-gen verify out/ --manifest jacquard-cl-sample`); copy one out to change it:

    \b
      jcl-gen recipes --copy default my.yaml
      jcl-gen build my.yaml --sample
    """
    from ..resources import ResourceError, copy_out, shipped

    if copy_name is None:
        if destination is not None:
            raise ResourceError(f"{destination}: DEST is only for --copy NAME DEST")
        for kind in ("recipe", "manifest"):
            click.echo(f"{kind}s:")
            for item in shipped(kind):
                click.echo(f"  {item.name:<18} {item.description}")
        return
    if destination is None:
        raise ResourceError(
            f"--copy {copy_name}: say where to, e.g. jcl-gen recipes --copy {copy_name} my.yaml"
        )
    click.echo(str(copy_out(copy_name, destination, force=force)))
