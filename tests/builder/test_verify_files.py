"""``verify --sources`` with the metadata outside the Jacquard root, as the real release keeps it.

The ShapeNet ``metadata.csv`` of the real release lives elsewhere; the manifest records it by its
bare name. ``verify`` takes the file as ``build`` does: ``--metadata``, else the file under the
root, else ``$SHAPENET_METADATA``.
"""

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from jacquard_cl_gen.cli import main


def run(*args, env=None):
    return CliRunner().invoke(main, [str(a) for a in args], env=env)


@pytest.fixture(scope="module")
def apart(tiny_sample, tmp_path_factory):
    """A build of the tiny recipe whose metadata file lay outside the root: (out, root, metadata)."""
    base = tmp_path_factory.mktemp("apart")
    root, metadata = base / "jacquard", base / "shapenet" / "metadata.csv"
    shutil.copytree(tiny_sample, root)
    metadata.parent.mkdir()
    shutil.move(root / "metadata.csv", metadata)
    out = base / "out"
    result = run(
        "build",
        "tiny",
        "--jacquard-root",
        root,
        "--metadata",
        metadata,
        "--out",
        out,
        "--workers",
        "1",
    )
    assert result.exit_code == 0, result.output
    return out, root, metadata


def test_metadata_outside_the_root_verifies_with_metadata(apart):
    out, root, metadata = apart
    result = run(
        "verify", out, "--sources", root, "--metadata", metadata, env={"SHAPENET_METADATA": ""}
    )
    assert result.exit_code == 0, result.output
    assert result.output.startswith("OK:") and "source files" in result.output
    # as build reads it: $SHAPENET_METADATA when nothing is under the root
    result = run("verify", out, "--sources", root, env={"SHAPENET_METADATA": str(metadata)})
    assert result.exit_code == 0, result.output
    # the metadata alone
    result = run("verify", out, "--metadata", metadata)
    assert result.exit_code == 0 and "1 source files" in result.output, result.output


def test_without_the_metadata_the_mismatch_says_how_to_give_it(apart):
    out, root, _ = apart
    result = run("verify", out, "--sources", root, env={"SHAPENET_METADATA": ""})
    assert result.exit_code == 1
    assert (
        f"MISMATCH metadata metadata.csv: missing under {root} (give it with --metadata or "
        "$SHAPENET_METADATA)" in result.output
    ), result.output


def test_another_metadata_file_is_a_mismatch(apart, tmp_path):
    out, root, metadata = apart
    other = tmp_path / "metadata.csv"
    other.write_bytes(metadata.read_bytes() + b"\n")
    result = run("verify", out, "--sources", root, "--metadata", other)
    assert result.exit_code == 1
    assert "MISMATCH metadata metadata.csv: sha256/size differ from the manifest" in result.output
    result = run("verify", out, "--sources", root, "--metadata", tmp_path / "absent.csv")
    assert result.exit_code == 2 and "--metadata does not exist" in result.output, result.output
    result = run("verify", out, "--sources", root, "--metadata", tmp_path)
    assert result.exit_code == 2, result.output  # a folder: click refuses it in one line


def test_an_unprivileged_user_verifies_with_the_metadata_apart(apart, request):
    import tempfile

    from tests.support.limited_cli import (
        open_to_all,
        package_pythonpath,
        run_jcl,
        unprivileged_prefix,
    )

    prefix = unprivileged_prefix()
    out, root, metadata = apart
    base = Path(tempfile.mkdtemp(prefix="jcl-verify-"))  # not below pytest's root-only folder
    request.addfinalizer(lambda: shutil.rmtree(base, ignore_errors=True))
    for path in (out, root, metadata.parent):
        shutil.copytree(path, base / path.name)
    open_to_all(base)
    env = {"HOME": str(base), "PATH": "/usr/bin:/bin", "SHAPENET_METADATA": ""}
    args = ["verify", base / "out", "--sources", base / root.name]
    proc = run_jcl(
        [*args, "--metadata", base / "shapenet" / "metadata.csv"],
        memory=1 << 31,
        timeout=120,
        prefix=prefix,
        env={**env, "PYTHONPATH": package_pythonpath()},
    )
    assert proc.returncode == 0 and proc.stdout.startswith("OK:"), proc.stdout + proc.stderr
    proc = run_jcl(
        args,
        memory=1 << 31,
        timeout=120,
        prefix=prefix,
        env={**env, "PYTHONPATH": package_pythonpath()},
    )
    assert proc.returncode == 1 and "give it with --metadata" in proc.stdout, proc.stdout
