"""Between-task checkpoints: ``<out>/.<run name>.ckpt``, written atomically.

A checkpoint holds the model after the last finished task (its selected
best-validation weights), the method's state (Fisher / Ω and anchors, buffer
indices), the partial result and the identity of the run (config, build,
task order). A restart with the same identity continues after that task; any
difference is refused with one line, naming the first differing option.
"""
import os
from pathlib import Path
from typing import Optional

import torch

from .config import TrainError


def checkpoint_path(out_dir, name: str) -> Path:
    return Path(out_dir) / f".{name}.ckpt"


def save_checkpoint(path, *, identity: dict, done: int, model_state: dict,
                    method_state: dict, partial: dict) -> None:
    """Write the checkpoint through a temporary file and a rename."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"identity": identity, "done": done, "model": model_state,
                "method": method_state, "partial": partial}, tmp)
    os.replace(tmp, path)


def load_checkpoint(path, identity: dict, device=None) -> Optional[dict]:
    """The checkpoint at ``path`` (tensors on ``device``, default CPU) if any.

    Raises :class:`TrainError` when it belongs to another run.
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        state = torch.load(path, map_location=device or "cpu", weights_only=False)
    except Exception as exc:  # a truncated or foreign file
        raise TrainError(f"{path}: unreadable checkpoint ({exc.__class__.__name__}); "
                         f"delete it to start over") from None
    saved = state.get("identity", {})
    for key in sorted(set(saved) | set(identity)):
        if saved.get(key) != identity.get(key):
            detail = ""
            if isinstance(saved.get(key), dict) and isinstance(identity.get(key), dict):
                diff = sorted(k for k in set(saved[key]) | set(identity[key])
                              if saved[key].get(k) != identity[key].get(k))
                detail = f" (option {diff[0]}: {saved[key].get(diff[0])!r} there, " \
                         f"{identity[key].get(diff[0])!r} now)" if diff else ""
            raise TrainError(f"{path}: checkpoint of a different run, {key} differs{detail}; "
                             f"use the same options or delete it")
    return state
