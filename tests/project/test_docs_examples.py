"""Every fenced shell and Python block of the README, docs/ and manifests/README.md runs.

The examples test is marked ``docs`` (deselected by default; ``.ci/run`` runs ``pytest -m docs``);
the check that every block says what it is runs in the default suite. Each page runs in a
fresh folder, block after block in page order, as a reader would type them: shell blocks with
``bash -e -o pipefail`` (every command must exit 0), Python blocks as a script in a new process
(so a name used but never defined fails). Each folder holds copies of ``recipes/``, ``manifests/``
and ``benchmarks/``, and a page that builds nothing finds the build the README's first command
makes (``out/``), as its reader would.

The demo sample and the paper's recipe take minutes, so the blocks run on the tiny sample:
``$JCL_CACHE`` points at a cache whose ``sample-demo-seed0-v2`` is ``jcl-gen sample --scale tiny``,
and :data:`SUBSTITUTIONS` rewrites the names that depend on the scale (each with its reason).

Which blocks run:
- ``bash``, ``sh``: run; ``python``: run; ``yaml``: parsed; ``text`` (layouts, outputs, synopses),
  ``matlab``, ``julia``: not run (no runtime here);
- a block without a language fails the test: say what it is;
- ``<!-- docs-test: skip REASON -->`` on the line above a fence skips that block, visibly;
- a Python block importing a framework that is not installed (TensorFlow, JAX, Avalanche) and a
  shell block calling a tool that is not on PATH (``h5dump``) are skipped, naming it.
"""

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
PAGES = [
    ROOT / "README.md",
    *sorted((ROOT / "docs").glob("*.md")),
    ROOT / "manifests" / "README.md",
]
RUN = {"bash", "sh", "python", "yaml"}
NOT_RUN = {"text", "matlab", "julia"}
SKIP_MARK = re.compile(r"<!--\s*docs-test:\s*skip\s+(.+?)\s*-->")
#: (text in a block, replacement, why): the same commands on the tiny sample
SUBSTITUTIONS = [
    ("pip install . && ", "", "the tests run inside the installed package (.ci/run installs it)"),
    ('scale="demo"', 'scale="tiny"', "the demo sample takes minutes and 700 MB"),
    (
        "jcl-gen build default",
        "jcl-gen build tiny",
        "the paper's recipe needs 150 scenes per category; "
        "the shipped recipe tiny is the same ten tasks on 8, at 64 px",
    ),
    (
        "--manifest jacquard-cl-sample",
        "--manifest tiny-sample",
        "the shipped tiny manifest by name",
    ),
    ("jacquard-cl.h5", "jacquard-cl-tiny.h5", "the tiny recipe's name"),
    ('-c "1,224,224,3"', '-c "1,64,64,3"', "one image at the tiny recipe's 64 px"),
    (
        "--method replay --quick",
        "--method replay --quick --tasks 2",
        "the smoke test on two tasks, not ten "
        "(minutes of CPU); the same code runs, and report reads the 2 x 2 matrices",
    ),
    ("~/.cache/jacquard-cl-gen", "$JCL_CACHE", "the test's cache (holding the tiny sample)"),
    (
        "/data/ShapeNetSem/metadata.csv",
        "$JCL_CACHE/sample-demo-seed0-v2/metadata.csv",
        "the sample stands in for the real release",
    ),
    ("/data/Jacquard", "$JCL_CACHE/sample-demo-seed0-v2", "the same"),
]
#: external programs a shell block may call; missing ones skip the block (.ci/run installs hdf5-tools)
TOOLS = ("h5dump", "h5ls", "cffconvert")
BLOCK_TIMEOUT_S = 900


@dataclass(frozen=True)
class Block:
    page: Path
    line: int  # 1-based line of the opening fence
    language: str
    text: str
    skip: str  # reason from a docs-test: skip mark, or ""

    @property
    def name(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def read_blocks(page: Path) -> list:
    """The fenced blocks of a Markdown page, in order."""
    lines, blocks, i = page.read_text(encoding="utf-8").splitlines(), [], 0
    while i < len(lines):
        opening = re.match(r"^\s*(`{3,}|~{3,})\s*([\w+-]*)", lines[i])
        if not opening:
            i += 1
            continue
        fence, end = opening.group(1), i + 1
        while end < len(lines) and not lines[end].strip().startswith(fence):
            end += 1
        mark = SKIP_MARK.search(lines[i - 1]) if i else None
        blocks.append(
            Block(
                page,
                i + 1,
                opening.group(2).lower(),
                "\n".join(lines[i + 1 : end]) + "\n",
                mark.group(1) if mark else "",
            )
        )
        i = end + 1
    return blocks


def substitute(text: str) -> str:
    for old, new, _ in SUBSTITUTIONS:
        text = text.replace(old, new)
    return text


def _missing_imports(code: str) -> list:
    names = re.findall(r"^\s*(?:import|from)\s+([A-Za-z_]\w*)", code, flags=re.M)
    return sorted({n for n in names if importlib.util.find_spec(n) is None})


def _missing_tools(script: str) -> list:
    return [
        tool
        for tool in TOOLS
        if re.search(rf"(^|[\s;&|(]){tool}\b", script, flags=re.M) and shutil.which(tool) is None
    ]


def _builds(page: Path) -> bool:
    return any(
        b.language in ("bash", "sh") and not b.skip and "jcl-gen build" in b.text
        for b in read_blocks(page)
    )


# -- the environment: a cache holding the tiny sample, and the README's first build -----------------


def _env(cache: Path) -> dict:
    env = dict(os.environ, JCL_CACHE=str(cache), MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.pop("JACQUARD_ROOT", None)
    env.pop("SHAPENET_METADATA", None)
    return env


@pytest.fixture(scope="session")
def docs_env(tmp_path_factory):
    """``(cache, build)``: the tiny sample as the cached demo sample, and ``out/`` built from it."""
    base = tmp_path_factory.mktemp("docs")
    cache = base / "cache"
    env = _env(cache)
    subprocess.run(
        [
            "jcl-gen",
            "-q",
            "sample",
            str(cache / "sample-demo-seed0-v2"),
            "--scale",
            "tiny",
            "--seed",
            "0",
        ],
        check=True,
        env=env,
        cwd=base,
        timeout=BLOCK_TIMEOUT_S,
    )
    first = read_blocks(ROOT / "README.md")[0]
    assert "jcl-gen build" in first.text and "--sample" in first.text, first.name
    workspace = _workspace(base / "first-build")
    subprocess.run(
        ["bash", "-e", "-o", "pipefail", "-c", substitute(first.text)],
        check=True,
        env=env,
        cwd=workspace,
        timeout=BLOCK_TIMEOUT_S,
    )
    return cache, workspace / "out"


def _workspace(folder: Path, build: Path = None) -> Path:
    folder.mkdir(parents=True)
    for name in ("recipes", "manifests", "benchmarks"):  # copies: a block may write into them
        shutil.copytree(ROOT / name, folder / name)
    if build is not None:
        shutil.copytree(build, folder / "out")
    return folder


# -- the tests ------------------------------------------------------------------------------------


def test_every_block_says_what_it_is():
    untagged = [b.name for page in PAGES for b in read_blocks(page) if not b.language]
    assert not untagged, (
        "fenced blocks without a language (bash/sh/python to have them run, "
        f"text for layouts, outputs and synopses): {untagged}"
    )
    unknown = [
        f"{b.name} ({b.language})"
        for page in PAGES
        for b in read_blocks(page)
        if b.language not in RUN and b.language not in NOT_RUN
    ]
    assert not unknown, f"blocks in a language this test does not know: {unknown}"


def test_skip_marks_give_a_reason():
    for page in PAGES:
        for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if "docs-test:" in line:
                assert SKIP_MARK.search(line), (
                    f"{page.relative_to(ROOT)}:{number}: use <!-- docs-test: skip REASON -->"
                )


def test_every_substitution_is_used():
    """A substitution that matches no block any more is stale: the docs changed under it."""
    texts = [
        b.text for page in PAGES for b in read_blocks(page) if b.language in RUN and not b.skip
    ]
    unused = [old for old, _, _ in SUBSTITUTIONS if not any(old in text for text in texts)]
    assert not unused, f"substitutions that match no block: {unused}"


@pytest.mark.docs
@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_page_examples_run(page, docs_env, tmp_path, record_property):
    cache, build = docs_env
    workspace = _workspace(tmp_path / "work", None if _builds(page) else build)
    env, ran, skipped = _env(cache), [], []
    for block in read_blocks(page):
        if block.language not in RUN:
            continue
        if block.skip:
            skipped.append(f"{block.name}: {block.skip}")
            continue
        text = substitute(block.text)
        if block.language == "yaml":
            yaml.safe_load(text)
            ran.append(block.name)
            continue
        missing = _missing_imports(text) if block.language == "python" else _missing_tools(text)
        if missing:
            skipped.append(f"{block.name}: needs {', '.join(missing)} (not installed)")
            continue
        command = (
            [sys.executable, "-c", text]
            if block.language == "python"
            else ["bash", "-e", "-o", "pipefail", "-c", text]
        )
        try:
            done = subprocess.run(
                command,
                cwd=workspace,
                env=env,
                capture_output=True,
                text=True,
                timeout=BLOCK_TIMEOUT_S,
            )
        except subprocess.TimeoutExpired:
            pytest.fail(f"{block.name}: still running after {BLOCK_TIMEOUT_S} s")
        assert done.returncode == 0, (
            f"{block.name} ({block.language}) exited {done.returncode}\n--- block as run:\n{text}"
            f"--- stdout (end):\n{done.stdout[-3000:]}\n--- stderr (end):\n{done.stderr[-3000:]}"
        )
        ran.append(block.name)
    record_property("ran", ran)
    record_property("skipped", skipped)
    print(f"{page.relative_to(ROOT)}: ran {len(ran)} blocks; skipped {len(skipped)}")
    for line in skipped:
        print(f"  skipped {line}")
    if not ran:
        pytest.skip("; ".join(skipped) or "no shell or Python block")
