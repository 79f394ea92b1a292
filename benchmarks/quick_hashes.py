"""Fingerprint of every method's ``train --quick`` result and weights: run it before and after a change.

Not a timing. Builds the tiny sample build (``jcl-gen build tiny --sample tiny``) in a temporary
folder, then runs ``jcl-gen train BUILD --quick --threads 1`` for every method of the catalogue,
plus the options that take other paths through the trainer (``--tasks 2``, ``--weights tasks``,
a ``--grid``, a run stopped after a task and resumed from its checkpoint), and prints one line per
output file: the sha256 of the result JSON without the fields that differ between two identical
runs (tool, torch and Python versions, the device line with its thread count) and the sha256 of
each weights file's content without its version fields (the tensors by name, dtype, shape and
bytes). A refactor of the trainer must leave every line unchanged::

    python benchmarks/quick_hashes.py > before.txt   # on the old code
    python benchmarks/quick_hashes.py > after.txt    # on the new code
    diff before.txt after.txt

The committed ``benchmarks/quick_hashes.txt`` is this output on the code before the trainer was
split into steps (issue 33).
"""

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

VOLATILE_RESULT = ("tool_version", "torch_version", "python", "device")
VOLATILE_WEIGHTS = ("tool_version", "torch_version")


def _cli(*args: str) -> None:
    from click.testing import CliRunner

    from jacquard_cl_gen.cli import main

    outcome = CliRunner().invoke(main, list(args), catch_exceptions=False)
    if outcome.exit_code != 0:
        sys.exit(f"jcl-gen {' '.join(args)} failed:\n{outcome.output}")


def _update(digest, value) -> None:
    import torch

    if isinstance(value, dict):
        for key in sorted(value):
            digest.update(f"\0key {key}".encode())
            _update(digest, value[key])
    elif isinstance(value, torch.Tensor):
        array = np.ascontiguousarray(value.detach().cpu().numpy())
        digest.update(f"\0tensor {array.dtype.str}{array.shape}".encode())
        digest.update(array.tobytes())
    else:
        digest.update(json.dumps(value, sort_keys=True).encode())


def result_hash(path: Path) -> str:
    """sha256 of a result JSON without the fields that vary between identical runs."""
    result = json.loads(path.read_text())
    for key in VOLATILE_RESULT:
        result.pop(key, None)
    return hashlib.sha256(json.dumps(result, sort_keys=True).encode()).hexdigest()


def weights_hash(path: Path) -> str:
    """sha256 of a weights file's content (tensors included) without its version fields."""
    from jacquard_cl_gen.train.checkpoint import read_hashed

    content = read_hashed(path, "weights")
    for key in VOLATILE_WEIGHTS:
        content.pop(key, None)
    digest = hashlib.sha256()
    _update(digest, content)
    return digest.hexdigest()


def _outputs(label: str, out: Path) -> list:
    lines = []
    for path in sorted(out.glob("*.json")):
        lines.append(f"{label:<24} {path.name:<40} {result_hash(path)}")
    for path in sorted(out.glob("*.weights.pt")):
        lines.append(f"{label:<24} {path.name:<40} {weights_hash(path)}")
    return lines


def _stopped_and_resumed(build: Path, out: Path) -> None:
    """A run stopped after its first task (as a kill would), then resumed by the CLI."""
    from jacquard_cl_gen.train.config import TrainConfig, quick_config
    from jacquard_cl_gen.train.loop import train_run

    class Stop(Exception):
        pass

    def stop(position: int) -> None:
        raise Stop

    config = quick_config(TrainConfig(method="replay", tasks=3))
    try:
        train_run(build, config, out, device="cpu", on_task_end=stop)
    except Stop:
        pass
    _cli("train", str(build), "--quick", "--threads", "1", "--device", "cpu", "--tasks", "3",
         "--method", "replay", "-o", str(out))  # fmt: skip


def quick_hashes(root: Path) -> list:
    from jacquard_cl_gen.train.catalogue import CATALOGUE

    build = root / "build"
    _cli("build", "tiny", "--sample", "tiny", "--out", str(build))
    common = ("--quick", "--threads", "1", "--device", "cpu")
    runs = [(entry.name, ("--method", entry.name)) for entry in CATALOGUE]
    runs += [
        ("finetune --tasks 2", ("--method", "finetune", "--tasks", "2")),
        ("ewc --weights tasks", ("--method", "ewc", "--tasks", "2", "--weights", "tasks")),
        ("ewc --grid", ("--method", "ewc", "--tasks", "2", "--grid", "1,100")),
    ]
    lines = []
    for n, (label, options) in enumerate(runs):
        out = root / f"run{n}"
        _cli("train", str(build), *common, *options, "-o", str(out))
        lines += _outputs(label, out)
    out = root / "resumed"
    _stopped_and_resumed(build, out)
    lines += _outputs("replay stop+resume", out)
    return lines


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as folder:
        for line in quick_hashes(Path(folder)):
            print(line)
