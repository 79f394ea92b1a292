"""Table 1 / Figure 6 from hand-made result JSONs (tests/support/data/report/) with known numbers.

The fixtures are result files of format version 1 (``class`` for ``class_accuracy``, no
``ten_grasp_any``, no build record): they must still report."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main
from jacquard_cl_gen.errors import JclError
from jacquard_cl_gen.train.catalogue import CATALOGUE
from jacquard_cl_gen.score.report import (
    csv_table,
    make_report,
    markdown_table,
    table_rows,
    validation_curves,
)
from jacquard_cl_gen.score.results import collect_results

DATA = Path(__file__).parents[1] / "support" / "data" / "report"

# Computed by hand from the fixture matrices (last row; population std over orders).
EXPECTED_MARKDOWN = """\
| Methods without memory | N (orders × seeds) | A1 (%) | A10 (%) | Ac (%) | BF1 (%) | BF10 (%) | BFc (%) | build | smoke test |
| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |
| Offline (upper bound) | 1 (1 × 1) | 80.0 | 40.0 | 90.0 |  |  |  | (not recorded) | no |
| Fine-tuning | 3 (3 × 1) | 58.3 ± 2.4 | 29.2 ± 1.2 | 100.0 ± 0.0 | 20.0 ± 8.2 | 10.0 ± 4.1 | 0.0 ± 0.0 | (not recorded) | no |

| Methods with memory | N (orders × seeds) | A1 (%) | A10 (%) | Ac (%) | BF1 (%) | BF10 (%) | BFc (%) | build | smoke test |
| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |
| Memory Replay | 2 (2 × 1) | 75.0 ± 5.0 | 37.5 ± 2.5 | 50.0 ± 0.0 | -5.0 ± 5.0 | -2.5 ± 2.5 | 0.0 ± 0.0 | (not recorded) | no |

N: the runs of a row, its orders × seeds; values: their mean ± population std, the mean alone for N = 1.
"""

EXPECTED_CSV = """\
section,method,label,quick,runs,orders,seeds,A1_mean,A1_std,A10_mean,A10_std,Ac_mean,Ac_std,BF1_mean,BF1_std,BF10_mean,BF10_std,BFc_mean,BFc_std,build,recipe_sha256,tool_version,profile,size,epochs
without memory,offline,Offline (upper bound),0,1,1,1,80.0000,0.0000,40.0000,0.0000,90.0000,0.0000,,,,,,,,,,,,
without memory,finetune,Fine-tuning,0,3,3,1,58.3333,2.3570,29.1667,1.1785,100.0000,0.0000,20.0000,8.1650,10.0000,4.0825,0.0000,0.0000,,,,,,
with memory,replay,Memory Replay,0,2,2,1,75.0000,5.0000,37.5000,2.5000,50.0000,0.0000,-5.0000,5.0000,-2.5000,2.5000,0.0000,0.0000,,,,,,
"""
# the v1 fixtures record no build, tool version or protocol: the stamp says so
STAMP = "build ? · recipe sha256 ? · jcl-gen ? · profile ? · size ? px · ? epochs/task"


def test_table_reproduces_the_hand_computed_table():
    rows = table_rows(collect_results([DATA]), CATALOGUE)
    assert [r["method"] for r in rows] == ["offline", "finetune", "replay"]
    assert rows[1]["orders"] == [0, 1, 2] and rows[1]["seeds"] == [None]  # v1: no seed
    assert rows[1]["runs"] == 3 and rows[1]["build"] == "(not recorded)"
    assert markdown_table(rows) == EXPECTED_MARKDOWN
    assert csv_table(rows) == EXPECTED_CSV


def test_without_known_methods_rows_are_named_and_placed_by_their_files():
    # the v1 fixtures record no label and no memory flag: every method is an "other" one, by name
    results = collect_results([DATA])
    rows = table_rows(results)
    assert [(r["section"], r["method"], r["label"]) for r in rows] == [
        ("other", "finetune", "finetune"),
        ("other", "offline", "offline"),
        ("other", "replay", "replay"),
    ]
    for r in results:
        r["label"], r["memory"] = f"My {r['method']}", r["method"] == "replay"
    rows = table_rows(results)
    assert [(r["section"], r["label"]) for r in rows] == [
        ("without memory", "My finetune"),
        ("without memory", "My offline"),
        ("with memory", "My replay"),
    ]
    # a method the table knows keeps its catalogue label and place; the numbers are the same
    known = table_rows(results, CATALOGUE)
    assert [r["label"] for r in known] == ["Offline (upper bound)", "Fine-tuning", "Memory Replay"]
    assert {r["method"]: r["A1"] for r in known} == {r["method"]: r["A1"] for r in rows}


def test_the_trainers_report_module_knows_the_catalogue(tmp_path):
    # jacquard_cl_gen.train.report (the report's module until 0.2.0): the same functions, the
    # trainer's catalogue bound, so old scripts get the paper's labels without passing it
    from jacquard_cl_gen.train import report as trainer_report

    results = collect_results([DATA])
    assert trainer_report.table_rows(results) == table_rows(results, CATALOGUE)
    assert trainer_report.validation_curves(results) == validation_curves(
        results, methods=CATALOGUE
    )
    assert trainer_report.method_label("replay") == "Memory Replay"
    made = trainer_report.make_report([DATA], tmp_path / "rep")
    assert made["files"][0].read_text() == f"_{STAMP}_\n\n" + EXPECTED_MARKDOWN


def test_figure6_curves_average_over_orders():
    offline, finetune, replay = validation_curves(collect_results([DATA]), methods=CATALOGUE)
    assert [c["method"] for c in (offline, finetune, replay)] == ["offline", "finetune", "replay"]
    assert finetune["mean"] == pytest.approx([50.0, 70.0]) and finetune["runs"] == 3
    assert replay["mean"] == pytest.approx([70.0, 80.0])
    assert replay["std"] == pytest.approx([10.0, 10.0])
    assert offline["mean"] == pytest.approx([90.0])


def test_cli_report_writes_table_and_figure(tmp_path):
    files = sorted(DATA.glob("*.json"))
    result = CliRunner().invoke(main, ["report", *map(str, files), "-o", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "rep" / "table1.md").read_text() == f"_{STAMP}_\n\n" + EXPECTED_MARKDOWN
    assert (tmp_path / "rep" / "table1.csv").read_text() == EXPECTED_CSV
    assert "Memory Replay" in result.output
    png = tmp_path / "rep" / "figure6.png"
    pytest.importorskip("matplotlib")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_runs_without_torch(tmp_path):
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "from jacquard_cl_gen.cli import main\n"
        f"main(['-q', 'report', {str(DATA)!r}, '-o', {str(tmp_path)!r}])\n"
    )
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "table1.md").read_text() == f"_{STAMP}_\n\n" + EXPECTED_MARKDOWN


def test_duplicate_and_bad_results_are_one_line_errors(tmp_path):
    (tmp_path / "a.json").write_text((DATA / "replay-order0.json").read_text())
    (tmp_path / "b.json").write_text((DATA / "replay-order0.json").read_text())
    with pytest.raises(
        JclError,
        match=r"b.json: a second result for method replay order 0 seed "
        r"\(not recorded\) \(the first: .*a.json\)",
    ):
        make_report([tmp_path], tmp_path / "out", methods=CATALOGUE)
    bad = json.loads((DATA / "replay-order0.json").read_text())
    bad["matrices"]["class"] = [[1.5, 0.2], [0.1, 0.1]]
    (tmp_path / "b.json").write_text(json.dumps(bad))
    result = CliRunner().invoke(main, ["report", str(tmp_path / "b.json")])
    assert result.exit_code == 2
    assert (
        "b.json: matrices.class_accuracy" in result.output and len(result.output.splitlines()) == 1
    )
    result = CliRunner().invoke(main, ["report", str(tmp_path / "nothing-here")])
    assert result.exit_code != 0


def _v2(source: str, **changes) -> dict:
    """A fixture as a version 2 file (score-file names, a ten_grasp_any matrix, a build)."""
    result = json.loads((DATA / source).read_text())
    result["format_version"] = 2
    for part in ("matrices", "validation"):
        result[part]["class_accuracy"] = result[part].pop("class")
        result[part]["ten_grasp_any"] = result[part]["one_grasp"]
    result["build"] = {
        "build": "jacquard-cl-tiny",
        "build_version": "2.0.0",
        "recipe_sha256": "ab" * 32,
        "image_size": 64,
        "classes": ["a", "b"],
    }
    result.update(tool_version="9.9.9", profile="cpu", size=32, epochs_per_task=1)
    result.update(changes)
    return result


def test_version_1_and_2_files_give_the_same_table(tmp_path):
    names = sorted(p.name for p in DATA.glob("*.json"))
    assert all(json.loads((DATA / n).read_text())["format_version"] == 1 for n in names)
    for name in names:
        (tmp_path / name).write_text(json.dumps(_v2(name)))
    old, new = (
        table_rows(collect_results([DATA]), CATALOGUE),
        table_rows(collect_results([tmp_path]), CATALOGUE),
    )
    assert [{k: v for k, v in r.items() if k not in ("provenance", "build")} for r in old] == [
        {k: v for k, v in r.items() if k not in ("provenance", "build")} for r in new
    ]
    assert {r["build"] for r in new} == {"jacquard-cl-tiny 2.0.0 abababababab"}
    report = make_report([tmp_path], tmp_path / "rep", methods=CATALOGUE)
    assert report["stamp"] == (
        "build jacquard-cl-tiny 2.0.0 · recipe sha256 abababababab · "
        "jcl-gen 9.9.9 · profile cpu · size 32 px · 1 epochs/task"
    )
    assert (tmp_path / "rep" / "table1.md").read_text().startswith(f"_{report['stamp']}_\n")


def test_a_method_of_ones_own_is_labelled_from_its_file(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps(_v2("finetune-order0.json")))
    mine = _v2(
        "finetune-order0.json",
        method="my-method",
        label="My method (ours)",
        memory=None,
        producer="recorder",
    )
    mine["matrices"]["class_accuracy"] = None  # a method without a class head
    mine["validation"]["class_accuracy"] = [None, None]
    (tmp_path / "b.json").write_text(json.dumps(mine))
    result = CliRunner().invoke(main, ["report", str(tmp_path), "-o", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    table = (tmp_path / "rep" / "table1.md").read_text()
    assert "| Other methods |" in table
    line = next(ln for ln in table.splitlines() if ln.startswith("| My method (ours) |"))
    assert line.split(" | ")[4] == ""  # Ac empty, not 0
    assert "My method (ours)" in (tmp_path / "rep" / "figure6.csv").read_text()


def test_figure6_layout(tmp_path):
    """All-zero quick curves of one run: a sane y-range, no ± over one run, distinct curves."""
    pytest.importorskip("matplotlib")
    from jacquard_cl_gen.score.figure6 import _y_range, plot_curves

    curves = [
        {
            "method": m,
            "mean": [0.0, 0.0, 0.0],
            "std": [0.0] * 3,
            "runs": 1,
            "quick": True,
            "label": m,
            "build": "b 1.0 abababababab",
            "memory": False,
        }
        for m in ("finetune", "ewc", "mine")
    ]
    low, high = _y_range(curves)
    assert low <= 0.0 < high and high - low >= 10.0
    import matplotlib.pyplot as plt

    titles = []
    original = plt.Axes.set_title
    plt.Axes.set_title = lambda self, text, *a, **k: (
        titles.append(text) or original(self, text, *a, **k)
    )
    try:
        plot_curves(curves, tmp_path / "f.png", stamp="build x")
        curves[0]["runs"] = 4
        plot_curves(curves, tmp_path / "f.png", stamp="build x")
    finally:
        plt.Axes.set_title = original
    assert titles == [
        "Validation accuracy after each task (one run)",
        "Validation accuracy after each task (mean ± std over 1-4 runs, orders × seeds)",
    ]
    assert _y_range([{"mean": [40.0, 41.0]}]) == (35.5, 45.5)


def _run(source: str, method: str, order: int, seed, **changes) -> dict:
    """A version 2 run of ``method`` with ``source``'s matrices, at ``order`` and ``seed``."""
    result = _v2(source, method=method, order=order, name=f"{method}-order{order}", **changes)
    result["config"] = {"seed": seed, "epochs": 1}
    return result


def _write(folder: Path, result: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{result['name']}.json"
    path.write_text(json.dumps(result))
    return path


def test_seeds_and_orders_are_averaged_in_one_row(tmp_path):
    """Final A1 of the four runs: 60, 60 (seed 0, orders 0 and 1), 80, 70 (seed 1), read from
    two seed folders as a sweep with --seeds 0,1 writes them: 67.5 ± 8.3 over N = 4."""
    _write(tmp_path / "seed0", _run("finetune-order0.json", "finetune", 0, 0))
    _write(tmp_path / "seed0", _run("finetune-order1.json", "finetune", 1, 0))
    _write(tmp_path / "seed1", _run("replay-order0.json", "finetune", 0, 1))
    _write(tmp_path / "seed1", _run("replay-order1.json", "finetune", 1, 1))
    result = CliRunner().invoke(
        main,
        ["report", str(tmp_path / "seed0"), str(tmp_path / "seed1"), "-o", str(tmp_path / "r")],
    )
    assert result.exit_code == 0, result.output
    line = next(
        ln for ln in (tmp_path / "r" / "table1.md").read_text().splitlines() if "Fine" in ln
    )
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:3] == ["Fine-tuning", "4 (2 × 2)", "67.5 ± 8.3"]
    assert cells[-2:] == ["jacquard-cl-tiny 2.0.0 abababababab", "no"]
    csv_row = (tmp_path / "r" / "table1.csv").read_text().splitlines()[1].split(",")
    assert csv_row[3:9] == ["0", "4", "2", "2", "67.5000", "8.2916"]
    figure = (tmp_path / "r" / "figure6.csv").read_text().splitlines()
    # validation 1-GA after task 1: 50, 60, 80, 60 -> 62.5 ± 10.9
    assert figure[1].split(",")[4:] == ["1", "62.5000", "10.8972", "4"]

    # the sweep's folder itself: its seed<S>/ folders are read (a link there is not followed)
    (tmp_path / "elsewhere").mkdir()
    _write(tmp_path / "elsewhere", _run("offline-order0.json", "offline", 0, 2))
    (tmp_path / "seed2").symlink_to(tmp_path / "elsewhere")
    report = make_report([tmp_path, tmp_path / "seed1"], tmp_path / "r2", methods=CATALOGUE)
    assert [(r["method"], r["runs"], r["seeds"]) for r in report["rows"]] == [
        ("finetune", 4, [0, 1])
    ]

    # one seed short of the grid: said in the row; the same (order, seed) twice: refused
    (tmp_path / "seed1" / "finetune-order1.json").unlink()
    rows = table_rows(collect_results([tmp_path / "seed0", tmp_path / "seed1"]), CATALOGUE)
    assert rows[0]["runs"] == 3 and rows[0]["seeds"] == [0, 1] and rows[0]["orders"] == [0, 1]
    assert "| 3 (2 × 2, 1 missing) |" in markdown_table(rows)
    _write(tmp_path / "again", _run("replay-order1.json", "finetune", 1, 0))
    result = CliRunner().invoke(
        main,
        ["report", str(tmp_path / "seed0"), str(tmp_path / "again"), "-o", str(tmp_path / "x")],
    )
    assert result.exit_code == 2 and len(result.output.splitlines()) == 1
    assert "a second result for method finetune order 1 seed 0" in result.output
    assert "again/finetune-order1.json" in result.output and not (tmp_path / "x").exists()


def test_a_sweep_with_tasks_k_over_two_orders_is_one_build(tmp_path):
    """--tasks 2 on orders [T0, T1, ...] and [T0, T2, ...]: other task lists, the same build."""
    _write(tmp_path, _run("finetune-order0.json", "finetune", 0, 0, tasks=["T0", "T1"]))
    _write(tmp_path, _run("finetune-order1.json", "finetune", 1, 0, tasks=["T0", "T2"]))
    report = make_report([tmp_path], tmp_path / "r", methods=CATALOGUE)
    (row,) = report["rows"]
    assert row["runs"] == 2 and row["orders"] == [0, 1] and row["A1"][0] == pytest.approx(60.0)
    # what was built still decides: another recipe is another build
    _write(tmp_path, _run("replay-order0.json", "replay", 0, 0, tasks=["T0", "T1"]))
    other = json.loads((tmp_path / "replay-order0.json").read_text())
    other["build"]["recipe_sha256"] = "cd" * 32
    (tmp_path / "replay-order0.json").write_text(json.dumps(other))
    with pytest.raises(JclError, match="recipe sha256 abababababab vs cdcdcdcdcdcd\\); report"):
        make_report([tmp_path], tmp_path / "r2", methods=CATALOGUE)


def test_mix_builds_puts_one_method_of_two_builds_side_by_side(tmp_path):
    pytest.importorskip("matplotlib")
    _write(tmp_path / "a", _run("finetune-order0.json", "finetune", 0, 0))
    other = _run("finetune-order1.json", "finetune", 0, 0, quick=True)
    other["build"].update(recipe_sha256="cd" * 32, build_version="2.1.0")
    _write(tmp_path / "b", other)
    paths = [tmp_path / "a", tmp_path / "b"]
    with pytest.raises(JclError, match="different builds \\(build name jacquard-cl-tiny 2.0.0 vs "):
        make_report(paths, tmp_path / "r", methods=CATALOGUE)
    report = make_report(paths, tmp_path / "r", mix_builds=True, methods=CATALOGUE)
    assert [(r["label"], r["build"], r["quick"]) for r in report["rows"]] == [
        ("Fine-tuning", "jacquard-cl-tiny 2.0.0 abababababab", False),
        ("Fine-tuning", "jacquard-cl-tiny 2.1.0 cdcdcdcdcdcd", True),
    ]
    table = (tmp_path / "r" / "table1.md").read_text()
    assert "| jacquard-cl-tiny 2.0.0 abababababab | no |" in table
    assert "| jacquard-cl-tiny 2.1.0 cdcdcdcdcdcd | yes |" in table
    figure = (tmp_path / "r" / "figure6.csv").read_text()
    assert "finetune,Fine-tuning,jacquard-cl-tiny 2.1.0 cdcdcdcdcdcd,1,2,80.0000" in figure
    from jacquard_cl_gen.score.figure6 import _label

    assert [_label(c, several_builds=True) for c in report["curves"]] == [
        "Fine-tuning [jacquard-cl-tiny 2.0.0 abababababab]",
        "Fine-tuning [jacquard-cl-tiny 2.1.0 cdcdcdcdcdcd] (--quick)",
    ]


def test_a_trainers_seeds_report_as_one_row(quick_run, tmp_path):
    """The real `train --quick` file as seed 0 and again as seed 1 (the seed it records)."""
    out, result = quick_run
    for seed in (0, 1):
        again = dict(result, config={**result["config"], "seed": seed})
        _write(tmp_path / f"seed{seed}", again)
    done = CliRunner().invoke(
        main,
        ["report", str(tmp_path / "seed0"), str(tmp_path / "seed1"), "-o", str(tmp_path / "r")],
    )
    assert done.exit_code == 0, done.output
    line = next(ln for ln in done.output.splitlines() if ln.startswith("| Fine-tuning |"))
    sha = result["build"]["recipe_sha256"][:12]
    assert "| 2 (1 × 2) |" in line and line.endswith(f"| jacquard-cl-tiny 2.0.0 {sha} | yes |")


def test_a_smoke_test_is_a_row_of_its_own(tmp_path):
    """A --quick run of the same method, order and seed is not averaged with the real run."""
    _write(tmp_path / "a", _run("finetune-order0.json", "finetune", 0, 0))
    _write(tmp_path / "b", _run("finetune-order1.json", "finetune", 0, 0, quick=True))
    rows = table_rows(collect_results([tmp_path / "a", tmp_path / "b"]), CATALOGUE)
    assert [(r["quick"], r["runs"], r["A1"][0]) for r in rows] == [
        (False, 1, pytest.approx(60.0)),
        (True, 1, pytest.approx(60.0)),
    ]
    table = markdown_table(rows)
    assert [ln.rsplit("|", 2)[-2].strip() for ln in table.splitlines() if "Fine" in ln] == [
        "no",
        "yes",
    ]
    assert "Rows from `--quick` runs are smoke tests" in table


@pytest.fixture(scope="module")
def scenario_results(tiny_sample, tmp_path_factory):
    """Two recorded online runs on a tiny class-incremental build (tests/support/scenario_runs.py):
    a stub that forgets every earlier task and one that remembers all."""
    from tests.support.scenario_runs import build_scenario, record_run

    root = tmp_path_factory.mktemp("scenario-report")
    build = build_scenario("class-incremental", tiny_sample, root / "build")
    folder = root / "results"
    folder.mkdir()
    record_run(build, folder / "ft.json", method="finetune", forget=True, online=True)
    record_run(
        build,
        folder / "all.json",
        method="mine",
        label="Remembers all",
        forget=False,
        online=True,
        memory=True,
    )
    return folder


def test_report_gives_each_scenario_its_own_table_and_keeps_table1(scenario_results, tmp_path):
    # the paper's results alone, then beside a class-incremental run of 5 tasks (not 2)
    alone = make_report([DATA], tmp_path / "alone", methods=CATALOGUE)
    mixed = make_report([DATA, scenario_results], tmp_path / "mixed", methods=CATALOGUE)
    for name in ("table1.md", "table1.csv", "figure6.csv"):
        assert (tmp_path / "mixed" / name).read_bytes() == (tmp_path / "alone" / name).read_bytes()
    assert (tmp_path / "alone" / "table1.md").read_text() == f"_{STAMP}_\n\n" + EXPECTED_MARKDOWN
    assert [p.name for p in alone["tables"]] == ["table1.md"]
    assert [p.name for p in mixed["tables"]] == ["table1.md", "class-incremental.md"]
    rows = {r["method"]: r for r in mixed["scenarios"]["class-incremental"]["rows"]}
    forgets, remembers = rows["finetune"], rows["mine"]
    # by hand: the forgetting stub's 1-GA matrix is the identity (5 tasks)
    assert forgets["ACC1"] == (pytest.approx(20.0), 0.0)
    assert forgets["BWT1"][0] == pytest.approx(-100.0) and forgets["F1"][0] == pytest.approx(100.0)
    assert forgets["FWT1"][0] == pytest.approx(0.0)  # b = 0 and a[j-1][j] = 0
    # anytime: per task two points of 2 samples; task 0: 0 then 1, task t: 1/(t+1) twice
    auc = (1 + 2 * (1 / 2 + 1 / 3 + 1 / 4 + 1 / 5)) * 2 / 20
    assert forgets["A_AUC1"][0] == pytest.approx(100 * auc)
    assert remembers["ACC1"][0] == pytest.approx(100.0) and remembers["F1"][0] == 0.0
    table = (tmp_path / "mixed" / "class-incremental.md").read_text()
    assert table.startswith("## Scenario: class-incremental (class head: seen; no task labels)")
    assert "| Fine-tuning | 1 (1 × 1) | 20.0 | " in table and "| -100.0 | " in table
    assert f"| {100 * auc:.1f} | jacquard-cl-class-incremental" in table
    assert "| Fine-tuning | 0.0 / 100.0 | 0.0 / 0.0 |" in table  # airplane kept by class 0 logits
    assert "over the classes seen so far" in table
    assert "A1 (%)" not in table  # Table 1's columns stay in Table 1
    csv_lines = (tmp_path / "mixed" / "class-incremental.csv").read_text().splitlines()
    assert csv_lines[0].startswith("scenario,method,label,quick,runs,ACC1_mean")
    assert csv_lines[1].startswith("class-incremental,finetune,Fine-tuning,0,1,20.0000")
    curves = (tmp_path / "mixed" / "class-incremental-anytime.csv").read_text().splitlines()
    assert len(curves) == 1 + 2 * 10 and curves[1] == "finetune,Fine-tuning,0,2,0,0.0000"
    pytest.importorskip("matplotlib")
    png = tmp_path / "mixed" / "class-incremental-anytime.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_prints_every_scenarios_table(scenario_results, tmp_path):
    result = CliRunner().invoke(
        main, ["report", str(DATA), str(scenario_results), "-o", str(tmp_path / "rep")]
    )
    assert result.exit_code == 0, result.output
    assert result.output.index("Methods without memory") < result.output.index(
        "## Scenario: class-incremental"
    )
    assert "wrote " + str(tmp_path / "rep" / "class-incremental-anytime.csv") in result.output


def test_scenario_texts_are_plain_text_and_cells_stay_cells(scenario_results, tmp_path):
    from tests.support.scenario_runs import record_run

    folder = tmp_path / "results"
    folder.mkdir()
    label = r"$\frac{1}{$ | mine"
    build = scenario_results.parent / "build"
    record_run(build, folder / "m.json", method="m", label=label, forget=False, online=True)
    make_report([folder], tmp_path / "rep")
    table = (tmp_path / "rep" / "class-incremental.md").read_text()
    assert r"| $\frac{1}{$ \| mine | 1 (1 × 1) |" in table
    assert r"$\frac{1}{$ | mine" in (tmp_path / "rep" / "class-incremental-anytime.csv").read_text()
    pytest.importorskip("matplotlib")  # mathtext would fail on the label: drawn as text
    png = tmp_path / "rep" / "class-incremental-anytime.png"
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_scenario_report_runs_without_torch(scenario_results, tmp_path):
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "from jacquard_cl_gen.cli import main\n"
        f"main(['-q', 'report', {str(scenario_results)!r}, '-o', {str(tmp_path)!r}])\n"
    )
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "class-incremental.md").read_text().startswith("## Scenario: class-inc")
    assert not (tmp_path / "table1.md").exists()  # no domain-incremental result: no Table 1
