"""``jcl-gen predict``: run saved weights on a build and write the file ``jcl-gen score`` reads.

The network runs at the size it was trained at (every split resized as the trainer
resizes it) with the precision it was trained with, exactly as the trainer's own
evaluation does (``evaluate.predict``). Per task of the build:

- trained at the build's ``image_size``: the four predicted maps (``quality``, ``cos``,
  ``sin``, ``width``) as the network output them, so ``score`` decodes them itself;
- trained at another size S: the maps are decoded at S with the canonical decoder
  (``width_scale`` = the W at S, as in training) and the ten strongest grasp rows are
  written in the build's pixels (x, y, opening and jaw × ``image_size / S``), because
  ``score`` wants maps at the build's size and resampling maps would change what is
  decoded.

``class_logits`` (when the build has the model's number of classes) and ``sample_id`` are
written too. ``score`` of this file gives the numbers of the trainer's last test row
(tested in ``tests/e2e/test_train_weights.py``).
"""

from pathlib import Path
from typing import Optional, Sequence

from ..progress import echo, progress
from .config import TrainError


def predict_build(
    build,
    weights,
    output,
    *,
    split: str = "test",
    device: str = "auto",
    batch_size: int = 16,
    workers: int = 0,
    tasks: Optional[Sequence[str]] = None,
) -> dict:
    """Write predictions of the model in ``weights`` for every task of ``build``.

    Parameters
    ----------
    build : str or Path
        Build folder or ``.h5`` (any recipe; its classes should be the training build's).
    weights : str or Path
        A ``.weights.pt`` file written by ``jcl-gen train``.
    output : str or Path
        ``.h5`` / ``.hdf5`` or ``.npz`` predictions file (``docs/metrics.md``).
    split : {"test", "val", "train"}
    device : {"auto", "cpu", "cuda", "cuda:N"}
    batch_size, workers : int
        Inference batch size and DataLoader workers (the output does not depend on them).
    tasks : sequence of str, optional
        Only these tasks (default all of the build's).

    Returns
    -------
    dict
        ``path`` (the file written), ``tasks``, ``size`` (network input), ``predicted``
        (``"maps"`` or ``"grasps"``), ``class_logits`` (bool).
    """
    from .. import data
    from .loop import resolve_device
    from .weights import load_weights

    if split not in ("test", "val", "train"):
        raise TrainError(f"--split {split}: choose test, val or train")
    if batch_size < 1 or workers < 0:
        raise TrainError(
            f"--batch-size must be >= 1 and --workers >= 0, got {batch_size}, {workers}"
        )
    dev = resolve_device(device)
    model, meta = load_weights(weights, dev)
    build_tasks = data.tasks(build)
    chosen = list(tasks) if tasks else build_tasks
    unknown = [t for t in chosen if t not in build_tasks]
    if unknown:
        raise TrainError(f"{build}: no task {unknown[0]!r} (tasks: {', '.join(build_tasks)})")
    with_logits = _with_logits(build, weights, meta)
    sets, kind = _predict_sets(
        model, meta, build, chosen, split, dev, batch_size, workers, with_logits
    )
    path = _write(output, sets)
    return {
        "path": path,
        "tasks": chosen,
        "size": int(meta["size"]),
        "predicted": kind,
        "class_logits": with_logits,
    }


def _with_logits(build, weights, meta: dict) -> bool:
    """Whether class logits are written: the model has the build's number of classes (a line
    says so when not, or when the class names differ)."""
    from .. import data

    classes = list(data.classes(build))
    with_logits = len(classes) == meta["n_classes"]
    if not with_logits:
        echo(
            f"{weights}: the model has {meta['n_classes']} classes, the build {len(classes)}: "
            f"class logits are not written (grasps only)"
        )
    elif classes != list(meta.get("classes", classes)):
        echo(
            f"{weights}: class names differ from the build's ({', '.join(meta['classes'])} vs "
            f"{', '.join(classes)}); logits are written by label index"
        )
    return with_logits


def _predict_sets(model, meta, build, chosen, split, dev, batch_size, workers, with_logits):
    """Prediction sets (task id -> arrays for ``write_predictions``) of one model, and their kind."""
    from ..score.evaluation import decode_maps, to_build_frame
    from ..torch_data import GraspDataset, collate
    from .evaluate import decode_config_for, predict

    size = int(meta["size"])
    sets, kind = {}, None
    heads = getattr(model, "head_tasks", None)  # a --multi-head model: each task its head
    missing = [t for t in chosen if heads is not None and t not in heads]
    if missing:
        raise TrainError(
            f"{build}: task {missing[0]!r} has no class head in these multi-head weights "
            f"(heads: {', '.join(heads)})"
        )
    for task_id in progress(chosen, desc="predicting", unit="task"):
        dataset = GraspDataset(build, task_id, split, size=size)
        if heads is not None:
            model.current_head = heads.index(task_id)
        maps, logits, _, _ = predict(model, dataset, collate, dev, batch_size, workers)
        arrays = {"sample_id": list(dataset.sample_ids)}
        if size == dataset.source_size:
            kind = "maps"
            arrays.update(quality=maps[:, 0], cos=maps[:, 1], sin=maps[:, 2], width=maps[:, 3])
        else:
            kind = "grasps"  # decoded at S by the evaluation core, then in the build's pixels
            rows = decode_maps(maps, decode_config_for(dataset))
            arrays["grasps"] = to_build_frame(rows, size, dataset.source_size)
        if with_logits:
            arrays["class_logits"] = logits
        dataset.close()
        sets[task_id] = arrays
    return sets, kind


def predict_run(
    build,
    weights: Sequence,
    output,
    *,
    split: str = "test",
    device: str = "auto",
    batch_size: int = 16,
    workers: int = 0,
) -> dict:
    """Predictions of a run's per-task weights on every task of its order: one file with
    ``after/<i>`` rows, whose ``jcl-gen score`` is the run's whole accuracy matrix.

    Parameters
    ----------
    build : str or Path
    weights : sequence of path
        ``<run>.after0.weights.pt``, ``<run>.after1.weights.pt``, ... (``jcl-gen train
        --weights tasks``), one per training position, in any order: each file says its
        position and the tasks it was trained on.
    output : str or Path
        ``.h5`` / ``.hdf5`` or ``.npz``.
    split, device, batch_size, workers
        As :func:`predict_build`.

    Returns
    -------
    dict
        ``path``, ``order`` (task ids), ``rows``, ``size``, ``predicted``, ``class_logits``.

    Raises
    ------
    TrainError
        Files of different runs, a position missing or twice, a task not in the build.
    """
    from .. import data
    from .loop import resolve_device

    if split not in ("test", "val", "train"):
        raise TrainError(f"--split {split}: choose test, val or train")
    dev = resolve_device(device)
    loaded, order = _run_weights(weights, dev)
    build_tasks = data.tasks(build)
    unknown = [t for t in order if t not in build_tasks]
    if unknown:
        raise TrainError(
            f"{build}: no task {unknown[0]!r} of the run's order (tasks: {', '.join(build_tasks)})"
        )
    with_logits = len(data.classes(build)) == loaded[0][3]["n_classes"]
    after, kind = [], None
    for _position, _path, model, meta in progress(loaded, desc="predicting", unit="weights"):
        sets, kind = _predict_sets(
            model, meta, build, order, split, dev, batch_size, workers, with_logits
        )
        after.append(sets)
    path = _write(output, None, after=after, order=order)
    return {
        "path": path,
        "order": order,
        "rows": len(after),
        "size": int(loaded[0][3]["size"]),
        "predicted": kind,
        "class_logits": with_logits,
    }


def _run_weights(weights: Sequence, dev) -> tuple:
    """The per-task weights of one run, by position: ``[(after, path, model, meta), ...]`` and
    the run's order; files of other runs, a position missing or twice refused in one line."""
    from .weights import load_weights

    loaded = []
    for path in weights:
        model, meta = load_weights(path, dev)
        loaded.append((int(meta["after"]), str(path), model, meta))
    loaded.sort(key=lambda item: item[0])
    order = list(loaded[-1][3]["tasks"])
    for expected, (after, path, _, meta) in enumerate(loaded):
        if after != expected:
            raise TrainError(
                f"{path}: weights after position {after}, expected after{expected} "
                f"(give one weights file per position 0..{len(loaded) - 1})"
            )
        if list(meta["tasks"]) != order[: after + 1] and list(meta["tasks"]) != order:
            raise TrainError(
                f"{path}: trained on {', '.join(meta['tasks'])}, not the first "
                f"{after + 1} task(s) of {', '.join(order)}: weights of another run"
            )
        if meta["build"] != loaded[0][3]["build"] or meta["config"] != loaded[0][3]["config"]:
            raise TrainError(
                f"{path}: weights of another run than {loaded[0][1]} (build or config differ)"
            )
    return loaded, order


def _write(output, sets, **run) -> Path:
    """``write_predictions`` with a failed write (full disk, read-only folder) as one line."""
    from ..score.predictions import write_predictions

    output = Path(output)
    if output.suffix.lower() not in (".h5", ".hdf5", ".npz"):
        raise TrainError(f"-o {output}: the predictions file must end in .h5, .hdf5 or .npz")
    try:
        return write_predictions(output, sets, **run)
    except OSError as exc:
        raise TrainError(
            f"{output}: cannot write the predictions "
            f"({exc.strerror or str(exc).splitlines()[0]}); nothing was written "
            f"there"
        ) from None
