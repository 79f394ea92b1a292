"""Small words (issue 32, class 6): options that were taken at their word and recorded wrong,
error lines that a newline in an argument split, and ``verify`` reading through a link.

``train --tasks 99`` on a 10-task order trained 10 and recorded 99; ``record --epochs -5`` was
stamped on Table 1; ``verify 'a<newline>b'`` printed its error over three lines; ``verify``
hashed an output that linked outside the build folder and printed that file's size.
"""

import json
import shutil

import pytest

from tests.support.limited_cli import assert_one_line, run_jcl
from tests.support.unprivileged import as_nobody, give, run_as_nobody, shared_folder


def jcl(*args, timeout=300):
    return run_jcl(args, memory=4 << 30, timeout=timeout)


@pytest.mark.parametrize("tasks", [11, 99])
def test_train_refuses_more_tasks_than_the_order_has(build_dir, tmp_path, tasks):
    pytest.importorskip("torch")
    out = tmp_path / "run"
    proc = jcl(
        "train", build_dir, "-m", "finetune", "--quick", "--tasks", tasks, "--threads", "1",
        "-o", out,
    )  # fmt: skip
    assert_one_line(proc, f"--order 0 --tasks {tasks}: ", f"tasks {tasks}: order [", "has 10 tasks")
    assert not list(out.glob("*.json")) and not list(out.glob("*.pt"))


@pytest.mark.parametrize("epochs", ["-5", "-1"])
def test_record_refuses_negative_epochs(build_dir, tmp_path, epochs):
    out = tmp_path / "mine.json"
    proc = jcl("record", build_dir, tmp_path / "p.h5", "-o", out, "-m", "mine", "--epochs", epochs)
    assert_one_line(proc, "--epochs", f"{epochs} is not in the range x>=0")
    assert not out.exists()


@pytest.mark.parametrize(
    "args, shown",
    [
        (("verify", "{tmp}/no\nsuch\nbuild"), "no\\nsuch\\nbuild"),  # the library's own error
        (("info", "{tmp}/no\nsuch"), "no\\nsuch"),
        (("predict", "{tmp}", "{tmp}/w\r\nx.pt"), "w\\r\\nx.pt"),  # click's error on an argument
        (("verify", "{tmp}/clear\x1b[2J"), "clear\\x1b[2J"),  # a terminal escape, shown inert
    ],
)
def test_control_characters_in_an_argument_are_escaped_in_one_line(tmp_path, args, shown):
    proc = jcl(*[a.format(tmp=tmp_path) for a in args])
    line = assert_one_line(proc)
    assert shown in line, line


def test_verify_refuses_an_output_that_is_a_link_and_prints_nothing_of_its_target(
    build_dir, tmp_path
):
    out = tmp_path / "build"
    shutil.copytree(build_dir, out)
    outside = tmp_path / "outside.bin"
    outside.write_bytes(b"x" * 123_457)
    data = json.loads((out / "manifest.json").read_text())
    data["outputs"]["extra.bin"] = {"bytes": 123_457, "sha256": "0" * 64}
    (out / "manifest.json").write_text(json.dumps(data))
    (out / "extra.bin").symlink_to(outside)
    proc = run_jcl(("verify", out), memory=4 << 30, timeout=300, quiet=False)
    assert proc.returncode != 0
    text = proc.stdout + proc.stderr
    assert "extra.bin: output file is a symbolic link, not a regular file" in text, text
    assert "123457" not in text and "123_457" not in text


def test_an_unprivileged_train_refuses_too_many_tasks(build_dir, request):
    as_nobody("jacquard_cl_gen, torch")
    root = shared_folder(request)
    shutil.copytree(build_dir, root / "build")
    give(root)
    proc = run_as_nobody(
        "train", root / "build", "-m", "finetune", "--quick", "--tasks", "99",
        "-o", root / "run",
    )  # fmt: skip
    assert_one_line(proc, "--tasks 99", "has 10 tasks")
