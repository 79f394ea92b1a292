"""Checkpoints (``<out>/.<run name>.ckpt``) and the hashed file container they use.

A checkpoint is written after every epoch and after every task (atomically: a
temporary name, fsync, a rename). It holds the model, the method's state
(Fisher / Ω and anchors, buffer indices), the partial result, the identity of
the run (config, build, task order) and, inside a task, everything the rest of
that task depends on: the epochs done, the Adam state, the best epoch's
weights and scores, the model at the task's start (LwF / PodNet rebuild their
old model from it), the method's within-task state (SI's path integral), the
RNG states (torch CPU and CUDA, the memory sampler) and the step counter. A
restart with the same identity continues after the last finished epoch and
ends with the same result file as an uninterrupted run; any difference is
refused with one line, naming the first differing option.

Resuming cannot run code: a checkpoint holds tensors, dicts, lists, tuples,
numbers, strings and None only (:func:`plain`), and is read with
``torch.load(weights_only=True)``, whose unpickler rebuilds those types and
refuses every other global (a ``__reduce__`` that would call ``os.system`` is
refused before anything is called). The sha256 in the header is a checksum
against damage, not an authentication.

Container (checkpoints and saved weights, ``train/weights.py``)::

    line 1   b"jacquard-cl-torch <kind> 1\\n"       kind: checkpoint | weights
    line 2   sha256 of the payload, 64 hex digits, b"\\n"
    payload  torch.save() of the content (plain dicts, lists, numbers, strings, tensors)

The hash is checked before anything is unpickled, so a damaged or truncated
file is refused with one line instead of being resumed from (a flipped byte
inside a weight tensor is otherwise invisible to ``torch.load``).
"""

import hashlib
import io
import pickle
import re
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from .config import TrainError, recorded_config
from .. import fileio

MAGIC = b"jacquard-cl-torch"
CONTAINER_VERSION = 1
#: Largest checkpoint or weights file read. A paper-profile checkpoint (the model, Adam's two
#: moments, the best and the task-start weights, a method's Fisher / Ω and anchors) is about
#: 60 MB and a weights file 8 MB: far below, while a wrong file (a device, a 5 GB image) fails
#: at once instead of filling memory.
FILE_LIMIT = 1 << 30
#: A header line is far shorter; a file without a newline in its first bytes is not ours.
HEADER_LIMIT = 256


def checkpoint_path(out_dir, name: str) -> Path:
    return Path(out_dir) / f".{name}.ckpt"


def write_hashed(path, content: dict, kind: str) -> Path:
    """``torch.save`` ``content`` into the hashed container, atomically (temporary name + rename)."""
    buffer = io.BytesIO()
    torch.save(content, buffer)
    payload = buffer.getvalue()
    header = b"%s %s %d\n%s\n" % (
        MAGIC,
        kind.encode(),
        CONTAINER_VERSION,
        hashlib.sha256(payload).hexdigest().encode(),
    )
    return fileio.atomic_write(
        path, lambda tmp: tmp.write_bytes(header + payload), kind, TrainError
    )


def read_hashed(path, kind: str, device=None) -> dict:
    """Check the header and hash of a container file, then load its content.

    Parameters
    ----------
    path : str or Path
    kind : {"checkpoint", "weights"}
    device : torch.device or str, optional
        ``map_location`` (default CPU).

    Raises
    ------
    TrainError
        Not such a file, another kind, damaged (hash mismatch, truncated), or holding
        anything but tensors and plain containers, in one line.

    The payload is always unpickled with ``torch.load(weights_only=True)``: nothing in a
    container file can run code.
    """
    path = Path(path)
    hint = "delete it to start over" if kind == "checkpoint" else "get an intact copy"
    try:  # a FIFO, a device or a file past the limit: one line, nothing read
        blob = memoryview(fileio.read_regular_file(path, f"{kind} file", TrainError, FILE_LIMIT))
    except MemoryError:
        raise TrainError(f"{path}: the {kind} file does not fit in memory") from None
    head, sep, rest = _split_line(blob)
    parts = bytes(head).split(b" ")
    if not sep or len(parts) != 3 or parts[0] != MAGIC:
        raise TrainError(f"{path}: not a jcl-gen {kind} file (no jacquard-cl-torch header); {hint}")
    if parts[1].decode(errors="replace") != kind:
        raise TrainError(
            f"{path}: a jcl-gen {parts[1].decode(errors='replace')} file, not a {kind} file"
        )
    if parts[2] != str(CONTAINER_VERSION).encode():
        raise TrainError(
            f"{path}: {kind} container version {parts[2].decode(errors='replace')} "
            f"is not {CONTAINER_VERSION}"
        )
    digest, sep, payload = _split_line(rest)
    if not sep or hashlib.sha256(payload).hexdigest().encode() != bytes(digest):
        raise TrainError(
            f"{path}: damaged {kind} (sha256 of its content does not match the "
            f"recorded hash); {hint}"
        )
    try:
        return torch.load(io.BytesIO(payload), map_location=device or "cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise TrainError(
            f"{path}: refused: the {kind} holds {unsafe_global(exc)}, not only "
            f"tensors, containers, numbers and strings (loading it could run code); "
            f"{hint}"
        ) from None
    except Exception as exc:  # an intact hash over content torch cannot read: a foreign writer
        raise TrainError(f"{path}: unreadable {kind} ({exc.__class__.__name__}); {hint}") from None


def _split_line(data: memoryview) -> tuple:
    """``bytes.partition(b"\\n")`` of a memoryview, without copying the rest (a payload of
    hundreds of MB is not held twice)."""
    end = bytes(data[:HEADER_LIMIT]).find(b"\n")
    if end < 0:
        return data, b"", data[len(data) :]
    return data[:end], b"\n", data[end + 1 :]


def unsafe_global(exc: Exception) -> str:
    """What a ``weights_only`` load refused, from its message: ``an object of posix.system``."""
    found = re.search(r"unsupported(?: global:)? GLOBAL ([\w.]+)", str(exc), re.I)
    return f"an object of {found.group(1)}" if found else "an object that is not plain data"


def plain(value, where: str = "state"):
    """``value`` in the types ``torch.load(weights_only=True)`` rebuilds: tensors, dicts with
    string or integer keys, lists, tuples, str, bytes, int, float, bool and None (numpy scalars
    become Python numbers).

    Raises
    ------
    TrainError
        For any other object (a checkpoint never holds one: reading it back would need code).
    """
    if value is None or isinstance(value, (bool, int, float, str, bytes)) or torch.is_tensor(value):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if not isinstance(key, (str, int)):
                raise TrainError(f"checkpoint state {where}: key {key!r} is not a string")
            out[key] = plain(item, f"{where}.{key}")
        return out
    if isinstance(value, (list, tuple)):
        items = [plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if isinstance(value, tuple) else items
    raise TrainError(
        f"checkpoint state {where}: a {type(value).__name__} cannot be stored "
        f"(tensors, containers, numbers and strings only)"
    )


# what each top-level entry of a checkpoint must be (checked before any of it is used)
CHECKPOINT_KEYS = {
    "identity": dict,
    "done": int,
    "model": dict,
    "method": dict,
    "partial": dict,
    "task": (dict, type(None)),
    "timing": dict,
}


# ... and of the ``task`` entry written after each epoch
TASK_KEYS = {
    "epoch": int,
    "optimiser": dict,
    "best": dict,
    "best_model": dict,
    "log": list,
    "times": list,
    "rng": dict,
    "method": dict,
    "start_model": dict,
    "seconds": (int, float),
}
PARTIAL_KEYS = {"rows": dict, "validation": dict, "epochs": list}


def _check_entries(path, state: dict, keys: dict, where: str) -> None:
    for key, kind in keys.items():
        value = state.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise TrainError(
                f"{path}: not a checkpoint of this tool version (entry "
                f"{where}{key!r} missing or of another type); delete it to start over"
            )


def check_state_dict(path, what: str, state: dict, reference: dict) -> None:
    """Refuse in one line a stored state dict whose names or shapes differ from ``reference``."""
    for name, tensor in reference.items():
        found = state.get(name)
        if not torch.is_tensor(found) or tuple(found.shape) != tuple(tensor.shape):
            shape = tuple(found.shape) if torch.is_tensor(found) else type(found).__name__
            raise TrainError(
                f"{path}: checkpoint {what} does not fit the network ({name}: "
                f"expected {tuple(tensor.shape)}, found {shape}); delete it to "
                f"start over"
            )
    extra = sorted(set(state) - set(reference), key=str)
    if extra:
        raise TrainError(
            f"{path}: checkpoint {what} has the unknown tensor {extra[0]!r}; "
            f"delete it to start over"
        )


def save_checkpoint(
    path,
    *,
    identity: dict,
    done: int,
    model_state: dict,
    method_state: dict,
    partial: dict,
    task: Optional[dict] = None,
    timing: Optional[dict] = None,
) -> None:
    """Write the checkpoint through a temporary file and a rename.

    ``done`` tasks are finished; ``task`` (None between tasks) is the state inside task
    ``done`` after its last finished epoch (see the module doc).
    """
    content = {
        "identity": identity,
        "done": done,
        "model": model_state,
        "method": method_state,
        "partial": partial,
        "task": task,
        "timing": timing or {},
    }
    write_hashed(path, plain(content, "checkpoint"), "checkpoint")


def load_checkpoint(path, identity: dict, device=None) -> Optional[dict]:
    """The checkpoint at ``path`` (tensors on ``device``, default CPU) if any.

    Raises :class:`TrainError` when it is damaged, holds anything but plain data, has
    another layout or belongs to another run.
    """
    path = Path(path)
    if not path.exists():
        return None
    state = read_hashed(path, "checkpoint", device)
    if not isinstance(state, dict):
        raise TrainError(
            f"{path}: not a checkpoint of this tool (its content is not a dict); "
            f"delete it to start over"
        )
    _check_entries(path, state, CHECKPOINT_KEYS, "")
    _check_entries(path, state["partial"], PARTIAL_KEYS, "partial.")
    if state["task"] is not None:
        _check_entries(path, state["task"], TASK_KEYS, "task.")
    saved = state["identity"]
    if isinstance(saved, dict) and "config" in saved:
        # jcl-gen up to 0.2.0 recorded every method's hyperparameters in every run's config:
        # the others' values are no part of this run
        saved = {**saved, "config": recorded_config(saved["config"])}
    for key in sorted(set(saved) | set(identity), key=str):
        if saved.get(key) != identity.get(key):
            detail = ""
            if isinstance(saved.get(key), dict) and isinstance(identity.get(key), dict):
                diff = sorted(
                    (
                        k
                        for k in set(saved[key]) | set(identity[key])
                        if saved[key].get(k) != identity[key].get(k)
                    ),
                    key=str,
                )
                detail = (
                    f" (option {diff[0]}: {saved[key].get(diff[0])!r} there, "
                    f"{identity[key].get(diff[0])!r} now)"
                    if diff
                    else ""
                )
            raise TrainError(
                f"{path}: checkpoint of a different run, {key} differs{detail}; "
                f"use the same options or delete it"
            )
    return state
