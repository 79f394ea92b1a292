"""``jcl-gen report``: result JSONs → Table 1 (markdown, CSV) and Figure 6 (PNG), a table per
other scenario, anytime curves of online runs. No torch."""

import click


@click.command("report")
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True))
@click.option(
    "-o",
    "--out",
    "out_dir",
    default="report",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Folder for table1.md/.csv, figure6.png/.csv (domain-incremental results), "
    "<scenario>.md/.csv for other scenarios, <scenario>-anytime.png/.csv for online runs.",
)
@click.option(
    "--mix-builds",
    is_flag=True,
    help="Put results of different builds (name and version, recipe sha256, image size, "
    "width scale, classes) into one table, a row per method and build; refused by default, "
    "naming what differs.",
)
def command(results, out_dir, mix_builds):
    """Make the paper's Table 1 and Figure 6 from RESULTS (result files or folders).

    Any result file enters: `jcl-gen train`'s, the recorder's of your own training loop
    (jacquard_cl_gen.score.recorder), `jcl-gen record`'s (predictions files). Your method is
    named by its file's label. A row is one method on one build: the mean ± std over every
    order and seed given (e.g. a sweep's results/seed0 results/seed1), N shown as orders x
    seeds, then its build and whether it is a smoke test (--quick). Outputs are stamped with
    build, recipe sha256, tool version, profile, size and epochs.

    Results are grouped by the scenario of their build (docs/scenarios.md): the paper's
    domain-incremental ones make Table 1; every other scenario gets a table of its own whose
    columns are its metrics (ACC over the tasks seen, BWT, forgetting, FWT where a reference
    was measured, A_AUC of online runs; docs/metrics.md), titled with the scenario. Scenarios
    are never averaged together. Online runs add their anytime curves (accuracy vs training
    samples, task boundaries marked, A_AUC in the legend).
    """
    from ..fileio import check_output_folder
    from ..progress import echo
    from ..signals import StopSignals
    from ..train.catalogue import CATALOGUE
    from ..score.report import make_report

    check_output_folder(out_dir, "report")
    with StopSignals():  # SIGTERM/SIGHUP unwind as Ctrl-C does: no temporary left behind
        report = make_report(results, out_dir, mix_builds=mix_builds, methods=CATALOGUE)
    for n, table in enumerate(report["tables"]):  # Table 1 first, then the other scenarios
        click.echo(("\n" if n else "") + table.read_text(), nl=False)
    if report["note"]:
        echo(report["note"])
    for path in report["files"]:
        echo(f"wrote {path}")
