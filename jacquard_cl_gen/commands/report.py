"""``jcl-gen report``: result JSONs → Table 1 (markdown, CSV) and Figure 6 (PNG). No torch."""
import click


@click.command("report")
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("-o", "--out", "out_dir", default="report", show_default=True,
              type=click.Path(file_okay=False), help="Folder for table1.md/.csv, figure6.png/.csv.")
def command(results, out_dir):
    """Make the paper's Table 1 and Figure 6 from RESULTS (result files or folders)."""
    from ..fileio import check_output_folder
    from ..progress import echo
    from ..train.report import make_report
    check_output_folder(out_dir, "report")
    report = make_report(results, out_dir)
    click.echo((report["files"][0]).read_text(), nl=False)
    if report["note"]:
        echo(report["note"])
    for path in report["files"]:
        echo(f"wrote {path}")
