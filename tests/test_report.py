"""Table 1 / Figure 6 from hand-made result JSONs (tests/data/report/) with known numbers.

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
from jacquard_cl_gen.train.report import (
    csv_table,
    make_report,
    markdown_table,
    table_rows,
    validation_curves,
)
from jacquard_cl_gen.score.results import collect_results

DATA = Path(__file__).parent / "data" / "report"

# Computed by hand from the fixture matrices (last row; population std over orders).
EXPECTED_MARKDOWN = """\
| Methods without memory | orders | A1 (%) | A10 (%) | Ac (%) | BF1 (%) | BF10 (%) | BFc (%) |
| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |
| Offline (upper bound) | 1 | 80.0 | 40.0 | 90.0 |  |  |  |
| Fine-tuning | 3 | 58.3 ± 2.4 | 29.2 ± 1.2 | 100.0 ± 0.0 | 20.0 ± 8.2 | 10.0 ± 4.1 | 0.0 ± 0.0 |

| Methods with memory | orders | A1 (%) | A10 (%) | Ac (%) | BF1 (%) | BF10 (%) | BFc (%) |
| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |
| Memory Replay | 2 | 75.0 ± 5.0 | 37.5 ± 2.5 | 50.0 ± 0.0 | -5.0 ± 5.0 | -2.5 ± 2.5 | 0.0 ± 0.0 |
"""

EXPECTED_CSV = """\
section,method,label,orders,quick,A1_mean,A1_std,A10_mean,A10_std,Ac_mean,Ac_std,BF1_mean,BF1_std,BF10_mean,BF10_std,BFc_mean,BFc_std,build,recipe_sha256,tool_version,profile,size,epochs
without memory,offline,Offline (upper bound),1,0,80.0000,0.0000,40.0000,0.0000,90.0000,0.0000,,,,,,,,,,,,
without memory,finetune,Fine-tuning,3,0,58.3333,2.3570,29.1667,1.1785,100.0000,0.0000,20.0000,8.1650,10.0000,4.0825,0.0000,0.0000,,,,,,
with memory,replay,Memory Replay,2,0,75.0000,5.0000,37.5000,2.5000,50.0000,0.0000,-5.0000,5.0000,-2.5000,2.5000,0.0000,0.0000,,,,,,
"""
# the v1 fixtures record no build, tool version or protocol: the stamp says so
STAMP = "build ? · recipe sha256 ? · jcl-gen ? · profile ? · size ? px · ? epochs/task"


def test_table_reproduces_the_hand_computed_table():
    rows = table_rows(collect_results([DATA]))
    assert [r["method"] for r in rows] == ["offline", "finetune", "replay"]
    assert rows[1]["orders"] == [0, 1, 2]
    assert markdown_table(rows) == EXPECTED_MARKDOWN
    assert csv_table(rows) == EXPECTED_CSV


def test_figure6_curves_average_over_orders():
    curves = validation_curves(collect_results([DATA]))
    assert list(curves) == ["offline", "finetune", "replay"]
    assert curves["finetune"]["mean"] == pytest.approx([50.0, 70.0])
    assert curves["replay"]["mean"] == pytest.approx([70.0, 80.0])
    assert curves["replay"]["std"] == pytest.approx([10.0, 10.0])
    assert curves["offline"]["mean"] == pytest.approx([90.0])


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
    with pytest.raises(JclError, match="second result for method replay order 0"):
        make_report([tmp_path], tmp_path / "out")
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
    old, new = table_rows(collect_results([DATA])), table_rows(collect_results([tmp_path]))
    assert [{k: v for k, v in r.items() if k != "provenance"} for r in old] == [
        {k: v for k, v in r.items() if k != "provenance"} for r in new
    ]
    report = make_report([tmp_path], tmp_path / "rep")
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
    """All-zero quick curves on one order: a sane y-range, no ± over one order, distinct curves."""
    pytest.importorskip("matplotlib")
    from jacquard_cl_gen.train.figure6 import _y_range, plot_curves

    curves = {
        m: {
            "mean": [0.0, 0.0, 0.0],
            "std": [0.0] * 3,
            "orders": 1,
            "quick": True,
            "label": m,
            "memory": False,
        }
        for m in ("finetune", "ewc", "mine")
    }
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
    finally:
        plt.Axes.set_title = original
    assert titles == ["Validation accuracy after each task (one order)"]
    curves["finetune"]["orders"] = 3
    assert _y_range({"a": {"mean": [40.0, 41.0]}}) == (35.5, 45.5)
