"""Trained weights with the config they were trained with: ``<out>/<run>.weights.pt``.

The file is the hashed container of ``checkpoint.py`` (kind ``weights``), its content
loadable with ``torch.load(weights_only=True)``::

    format          "jacquard-cl-weights", format_version 1
    config          every TrainConfig field (dict)
    model           GraspNet state_dict (float32 tensors)
    n_classes, in_channels, size, width_scale    what the network expects and outputs
    classes         class names of the training build, in label order
    build           name, version, recipe_sha256 of the training build
    tasks           task ids trained, in order; ``after`` = the 0-based position of the last
    tool_version, torch_version

``jcl-gen predict BUILD WEIGHTS`` runs such a file on any build with the same classes.

A bare state dict of the reference network (``torch.save(model.state_dict(), "a0.pt")``
from your own loop, Avalanche's ``GraspModel`` or GR-ConvNet's names) becomes such a file
with :func:`import_weights` or ``jcl-gen weights import a0.pt BUILD -o a0.weights.pt``.

``jcl-gen train --init FILE`` starts a run from a state dict instead of the seeded
initialisation: a GR-ConvNet ``state_dict()`` (its tensor names are mapped 1:1 onto ours by
:data:`GRCONVNET_NAMES`), a GraspNet state dict or such a weights file (:func:`load_init`).
"""

import errno
import hashlib
import math
import os
import pickle
import stat
import typing
from pathlib import Path
from typing import Dict, Optional, Tuple

import torch

from .. import __version__
from .checkpoint import MAGIC, read_hashed, unsafe_global, write_hashed
from .config import MAX_SIZE, TrainConfig, TrainError

WEIGHTS_FORMAT = "jacquard-cl-weights"
WEIGHTS_FORMAT_VERSION = 1
#: keys every weights file holds (``save_weights`` writes each)
REQUIRED = (
    "config",
    "model",
    "n_classes",
    "in_channels",
    "size",
    "width_scale",
    "classes",
    "build",
    "tasks",
    "after",
)
#: the type of each TrainConfig field, to check a stored config before it is built
CONFIG_TYPES = typing.get_type_hints(TrainConfig)
OPTIONAL_INT = Optional[int]


def weights_path(out_dir, name: str, after: Optional[int] = None) -> Path:
    """``<out>/<name>.weights.pt`` (final) or ``<out>/<name>.after<i>.weights.pt`` (after position i)."""
    suffix = "" if after is None else f".after{after}"
    return Path(out_dir) / f"{name}{suffix}.weights.pt"


def save_weights(
    path, model, config: TrainConfig, *, source, tasks, after: int, width_scale: float
) -> Path:
    """Write ``model``'s weights with ``config`` and what a predictor needs (see module doc)."""
    state = {k: v.detach().to("cpu", copy=True).contiguous() for k, v in model.state_dict().items()}
    content = {
        "format": WEIGHTS_FORMAT,
        "format_version": WEIGHTS_FORMAT_VERSION,
        "config": config.to_dict(),
        "model": state,
        "n_classes": int(source.n_classes),
        "in_channels": 4,
        "size": int(source.size),
        "width_scale": float(width_scale),
        "classes": list(source.classes),
        "build": {k: source.info[k] for k in ("build", "build_version", "recipe_sha256")},
        "tasks": list(tasks),
        "after": int(after),
        "tool_version": str(__version__),
        "torch_version": str(torch.__version__),
    }
    if getattr(model, "task_heads", None) is not None:  # --multi-head: which head is whose
        content["task_heads"] = {
            "tasks": list(source.task_ids),
            "classes": [list(h) for h in model.task_heads],
        }
    return write_hashed(path, content, "weights")


def import_weights(state, build, output, *, size: Optional[int] = None) -> Path:
    """A state dict of the reference network -> a weights file ``jcl-gen predict`` takes.

    Parameters
    ----------
    state : str, Path or dict of tensors
        A :class:`~.model.GraspNet` ``state_dict()`` (class head included), in memory or as a
        file written by ``torch.save``: GraspNet's names, Avalanche's ``GraspModel`` wrapper
        (``model.`` prefix), DataParallel's ``module.`` prefix, GR-ConvNet's names, or nested
        under ``state_dict`` / ``model``. Files are read with ``torch.load(weights_only=True)``.
    build : str or Path
        The build the network was trained on (folder or ``.h5``): its classes, width scale and
        provenance go into the file.
    output : str or Path
        The weights file to write (``.weights.pt``; temporary name, then renamed).
    size : int, optional
        Network input size ``S`` the network was trained at (default the build's image size);
        the width maps are read back with the build's W at ``S``, as the trainer trains them.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    TrainError
        One line: not a state dict, a tensor that does not fit the network, a class head
        for another number of classes than the build's, or a size the trainer does not take.

    Examples
    --------
    >>> torch.save(model.state_dict(), "a0.pt")                        # doctest: +SKIP
    >>> import_weights("a0.pt", "out/", "a0.weights.pt", size=32)     # doctest: +SKIP
    PosixPath('a0.weights.pt')
    """
    from .. import data
    from .model import GraspNet

    where = f"weights import {state if isinstance(state, (str, Path)) else 'state dict'}"
    if isinstance(state, (str, Path)) and not Path(state).is_file():
        raise TrainError(f"{where}: not a regular file")
    names, layout = (
        read_init(state, where) if isinstance(state, (str, Path)) else _named(state, where)
    )
    info = data.info(build)
    classes = list(info.classes)
    _check_class_head(names.get("classifier.weight"), info, where)
    try:
        config = TrainConfig(size=size)  # every other field its default: the network's shape
    except TrainError as exc:
        raise TrainError(f"{where}: {exc}") from None
    network = GraspNet(n_classes=len(classes), in_channels=4, dropout=config.dropout)
    _fit(network, names, layout, where)
    size = int(size) if size is not None else int(info.image_size)
    content = _imported_content(network, config, info, size, layout)
    _check_content(output, content)
    return write_hashed(output, content, "weights")


def _check_class_head(head, info, where: str) -> None:
    """Refuse, in one line, a class head whose rows are not the build's classes."""
    classes = list(info.classes)
    if not torch.is_tensor(head) or head.ndim != 2 or head.shape[0] != len(classes):
        rows = head.shape[0] if torch.is_tensor(head) and head.ndim == 2 else "no"
        raise TrainError(
            f"{where}: the class head has {rows} rows, the build {info.name} has "
            f"{len(classes)} classes (a GraspNet state dict with its classifier is needed)"
        )


def _imported_content(network, config: TrainConfig, info, size: int, layout: str) -> dict:
    """What an imported weights file holds (the module doc's fields; no tasks trained here)."""
    from ..score.results import build_provenance

    classes = list(info.classes)
    provenance = build_provenance(info)
    return {
        "format": WEIGHTS_FORMAT,
        "format_version": WEIGHTS_FORMAT_VERSION,
        "config": config.to_dict(),
        "model": network.state_dict(),
        "n_classes": len(classes),
        "in_channels": 4,
        "size": size,
        "width_scale": float(info.width_scale) * size / int(info.image_size),
        "classes": classes,
        "build": {k: provenance[k] for k in ("build", "build_version", "recipe_sha256")},
        "tasks": [],
        "after": -1,
        "imported": {"layout": layout},
        "tool_version": str(__version__),
        "torch_version": str(torch.__version__),
    }


def _fit(network: torch.nn.Module, names: Dict[str, torch.Tensor], layout: str, where: str):
    """Load ``names`` into ``network``: every tensor of both, with the same shapes (one line)."""
    expected = network.state_dict()
    for name in sorted(set(expected) | set(names)):
        if name not in names:
            raise TrainError(f"{where}: tensor {name} of the network is not in it ({layout})")
        if name not in expected:
            raise TrainError(f"{where}: tensor {name} ({layout}) is not one of the network's")
        if tuple(names[name].shape) != tuple(expected[name].shape):
            raise TrainError(
                f"{where}: tensor {name}: expected shape {tuple(expected[name].shape)}, "
                f"found {tuple(names[name].shape)}"
            )
    network.load_state_dict({k: v.to(expected[k].dtype) for k, v in names.items()})


def load_weights(path, device=None) -> Tuple[torch.nn.Module, dict]:
    """The model of a weights file (eval mode, its precision switch applied) and the file's content.

    Raises
    ------
    TrainError
        Damaged, not a weights file (a bare state dict: how to import it), or of an unknown
        format version (one line).
    """
    from .model import GraspNet
    from .speed import SpeedSettings

    _refuse_bare_torch_file(path)
    content = read_hashed(path, "weights", device)
    if not isinstance(content, dict) or content.get("format") != WEIGHTS_FORMAT:
        raise TrainError(f"{path}: not a jcl-gen weights file (format != {WEIGHTS_FORMAT!r})")
    if content.get("format_version") != WEIGHTS_FORMAT_VERSION:
        raise TrainError(
            f"{path}: weights format_version {content.get('format_version')} "
            f"is not {WEIGHTS_FORMAT_VERSION}"
        )
    _check_content(path, content)
    config = TrainConfig.from_dict(content["config"])
    heads = content.get("task_heads")
    model = GraspNet(
        n_classes=content["n_classes"],
        in_channels=content["in_channels"],
        dropout=config.dropout,
        task_heads=None if heads is None else heads["classes"],
    )
    model.head_tasks = None if heads is None else list(heads["tasks"])
    try:
        model.load_state_dict(content["model"])
    except (RuntimeError, KeyError) as exc:
        raise TrainError(
            f"{path}: weights do not fit the network ({str(exc).splitlines()[0][:160]})"
        ) from None
    SpeedSettings(precision=config.precision, channels_last=config.channels_last).prepare_model(
        model
    )
    model.to(device or "cpu").eval()
    return model, {**content, "config": config}


def _head(path, size: int) -> bytes:
    """The first ``size`` bytes of the regular file ``path``: a FIFO is not waited on, a device
    not read (OSError, as for a missing file)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    with os.fdopen(fd, "rb") as stream:
        if not stat.S_ISREG(os.fstat(stream.fileno()).st_mode):
            raise OSError(errno.EINVAL, "not a regular file")
        return stream.read(size)


def _refuse_bare_torch_file(path) -> None:
    """A file ``torch.save`` wrote (a zip or a pickle) is refused with how to import it."""
    try:
        head = _head(path, 4)
    except OSError:
        return  # read_hashed says why
    if head[:4] == b"PK\x03\x04" or head[:1] == b"\x80":
        raise TrainError(
            f"{path}: a bare torch file (a state dict?), not a jcl-gen weights file; "
            f"make one with: jcl-gen weights import {path} BUILD -o model.weights.pt "
            f"[--size S] (docs/training.md)"
        )


def _check_content(path, content: dict) -> None:
    """What the network is built from, checked before anything is allocated (one line each).

    ``n_classes`` must be the row count of the stored class head and ``in_channels`` 4, so a
    file cannot ask for a network larger than the tensors it holds; ``size`` is a network input
    size the trainer accepts (a multiple of 4, at most ``MAX_SIZE``); ``width_scale`` a positive
    number of pixels.
    """
    missing = [k for k in REQUIRED if k not in content]
    if missing:
        raise TrainError(f"{path}: weights file lacks {', '.join(missing)}")
    if not isinstance(content["config"], dict) or not isinstance(content["model"], dict):
        raise TrainError(f"{path}: weights 'config' and 'model' must be dicts")
    _check_config_types(path, content["config"])
    for key in ("n_classes", "in_channels", "size"):
        value = content[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise TrainError(
                f"{path}: weights {key} must be an integer, got {type(value).__name__}"
            )
    head = content["model"].get("classifier.weight", content["model"].get("classifiers.0.weight"))
    rows = head.shape[0] if isinstance(head, torch.Tensor) and head.ndim == 2 else None
    if content["n_classes"] < 1 or content["n_classes"] != rows:
        raise TrainError(
            f"{path}: weights n_classes {content['n_classes']} does not match the stored "
            f"class head ({rows} rows)"
        )
    if content["in_channels"] != 4:
        raise TrainError(
            f"{path}: weights in_channels {content['in_channels']}, expected 4 (depth, R, G, B)"
        )
    size = content["size"]
    if not (4 <= size <= MAX_SIZE and size % 4 == 0):
        raise TrainError(
            f"{path}: weights size {size}: the network input size must be a multiple of 4 "
            f"in 4..{MAX_SIZE}"
        )
    scale = content["width_scale"]
    if (
        isinstance(scale, bool)
        or not isinstance(scale, (int, float))
        or not (math.isfinite(scale) and scale > 0)
    ):
        raise TrainError(
            f"{path}: weights width_scale must be a positive number of pixels, got {scale!r}"
        )
    _check_run(path, content)
    _check_task_heads(path, content)


def _check_task_heads(path, content: dict) -> None:
    """A multi-head file's ``task_heads``: task ids and each head's classes, one per head."""
    heads = content.get("task_heads")
    if heads is None:
        return
    n = content["n_classes"]
    ok = (
        isinstance(heads, dict)
        and _names(heads.get("tasks"))
        and isinstance(heads.get("classes"), list)
        and len(heads["classes"]) == len(heads["tasks"])
        and all(
            isinstance(h, list)
            and h
            and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c < n for c in h)
            for h in heads["classes"]
        )
    )
    if not ok:
        raise TrainError(
            f"{path}: weights task_heads must give task ids and, per head, class labels in "
            f"0..{n - 1}"
        )


def _names(value) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) and v for v in value)


def _check_run(path, content: dict) -> None:
    """The run's classes, tasks and position (what ``predict`` prints and orders files by)."""
    classes, tasks, after = content["classes"], content["tasks"], content["after"]
    if not _names(classes) or len(classes) != content["n_classes"]:
        raise TrainError(
            f"{path}: weights classes must be a list of {content['n_classes']} class names "
            f"(n_classes), got {_shown(classes)}"
        )
    if "imported" in content and tasks == [] and after == -1:
        pass  # a state dict made into a weights file (import_weights): trained elsewhere
    elif not _names(tasks) or not tasks:
        raise TrainError(f"{path}: weights tasks must be a list of task ids, got {_shown(tasks)}")
    elif isinstance(after, bool) or not isinstance(after, int) or not 0 <= after < len(tasks):
        raise TrainError(
            f"{path}: weights after must be a position 0..{len(tasks) - 1} in its tasks, "
            f"got {_shown(after)}"
        )
    if not isinstance(content["build"], dict):
        raise TrainError(f"{path}: weights build must be a dict, got {_shown(content['build'])}")


def _shown(value) -> str:
    if isinstance(value, (list, tuple, dict)) and len(value) > 8:
        return f"a {type(value).__name__} of {len(value)} items"
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"


def _check_config_types(path, config: dict) -> None:
    """Every known field of a stored config has its field's type (``TrainConfig`` checks the
    values, and names an unknown field)."""
    wanted = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
    for name, kind in CONFIG_TYPES.items():
        if name not in config:
            continue
        value = config[name]
        integer = isinstance(value, int) and not isinstance(value, bool)
        if kind == OPTIONAL_INT:
            ok = value is None or integer
        elif kind is float:
            ok = integer or isinstance(value, float)
        elif kind is int:
            ok = integer
        else:
            ok = isinstance(value, kind)
        if not ok:
            raise TrainError(
                f"{path}: weights config.{name} must be "
                f"{wanted.get(kind, 'an integer or null')}, got {_shown(value)}"
            )


# GR-ConvNet (skumra/robotic-grasping, inference/models/grconvnet3.py) module names → ours; the
# tensors under them have the same shapes (our Sequential(conv, bn, relu) = their conv + bn).
GRCONVNET_NAMES = {
    "conv1": "conv1.0",
    "bn1": "conv1.1",
    "conv2": "conv2.0",
    "bn2": "conv2.1",
    "conv3": "conv3.0",
    "bn3": "conv3.1",
    **{f"res{k}": f"res.{k - 1}" for k in range(1, 6)},
    "conv4": "deconv1.0",
    "bn4": "deconv1.1",
    "conv5": "deconv2.0",
    "bn5": "deconv2.1",
    "conv6": "deconv3",
    "pos_output": "heads.quality",
    "cos_output": "heads.cos",
    "sin_output": "heads.sin",
    "width_output": "heads.width",
}


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def init_identity(path) -> dict:
    """What a run started from ``--init`` records: the file's name and sha256."""
    path = Path(path)
    if not path.is_file():
        raise TrainError(f"--init {path}: no such file")
    try:
        return {"file": path.name, "sha256": _file_sha256(path)}
    except OSError as exc:
        raise TrainError(f"--init {path}: cannot read it ({exc.strerror or exc})") from None


def read_init(path, where: Optional[str] = None) -> Tuple[Dict[str, torch.Tensor], str]:
    """The state dict in an ``--init`` file, in our names, and the layout it was in.

    Accepted: a GR-ConvNet ``state_dict()`` saved with ``torch.save`` (its names, or with a
    ``module.`` prefix from DataParallel), a :class:`~.model.GraspNet` state dict, either one
    under a ``state_dict`` or ``model`` key, or a jcl-gen weights file. Read with
    ``torch.load(weights_only=True)``: a whole pickled model (GR-ConvNet's published
    ``torch.save(net)`` files) is refused; convert it where you trust it, see docs/training.md.
    """
    path = Path(path)
    where = where or f"--init {path}"
    try:
        head = _head(path, len(MAGIC))
    except OSError as exc:
        raise TrainError(f"{where}: cannot read it ({exc.strerror or exc})") from None
    if head == MAGIC:
        content = read_hashed(path, "weights")
    else:
        try:
            content = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as exc:
            raise TrainError(
                f"{where}: refused: holds {unsafe_global(exc)}, not a state "
                f"dict of tensors (a whole pickled model? save its state_dict() where you "
                f"trust it)"
            ) from None
        except Exception as exc:
            raise TrainError(
                f"{where}: not a torch state dict file ({type(exc).__name__})"
            ) from None
    return _named(content, where)


def _named(content, where: str) -> Tuple[Dict[str, torch.Tensor], str]:
    """A loaded state dict in our names, and its layout (``"jcl-gen"`` or ``"GR-ConvNet"``)."""
    for key in ("state_dict", "model"):
        if isinstance(content, dict) and isinstance(content.get(key), dict):
            content = content[key]
    if (
        not isinstance(content, dict)
        or not content
        or not all(isinstance(k, str) and torch.is_tensor(v) for k, v in content.items())
    ):
        raise TrainError(f"{where}: not a state dict (a dict of named tensors)")
    names = {k[len("module.") :] if k.startswith("module.") else k: v for k, v in content.items()}
    if all(k.startswith("model.") for k in names):  # Avalanche's GraspModel wraps the network
        names = {k[len("model.") :]: v for k, v in names.items()}
    if any(k.split(".")[0] in ("pos_output", "bn1", "res1") for k in names):
        mapped = {}
        for key, tensor in names.items():
            module, _, rest = key.partition(".")
            mapped[f"{GRCONVNET_NAMES.get(module, module)}.{rest}"] = tensor
        return mapped, "GR-ConvNet"
    return names, "jcl-gen"


def load_init(model: torch.nn.Module, path) -> str:
    """Load an ``--init`` state dict into ``model`` (in place); returns its layout name.

    Every tensor of the file must exist in the network with the same shape, and every
    network tensor must be in the file, except the class head (``classifier.*``), which
    GR-ConvNet does not have and which then keeps its initialisation.

    Raises
    ------
    TrainError
        One line: the first tensor that does not fit (name, expected shape, found shape),
        a missing or an unknown tensor.
    """
    state, layout = read_init(path)
    expected = model.state_dict()
    for name, tensor in sorted(state.items()):
        if name not in expected:
            raise TrainError(
                f"--init {path}: tensor {name} ({layout} layout) has no counterpart in the network"
            )
        if tuple(tensor.shape) != tuple(expected[name].shape):
            raise TrainError(
                f"--init {path}: tensor {name}: expected shape "
                f"{tuple(expected[name].shape)}, found {tuple(tensor.shape)}"
            )
    missing = sorted(k for k in expected if k not in state and not k.startswith("classifier."))
    if missing:
        raise TrainError(
            f"--init {path}: tensor {missing[0]} of the network is not in the "
            f"file ({layout} layout)"
        )
    model.load_state_dict({**expected, **{k: v.to(expected[k].dtype) for k, v in state.items()}})
    return layout
