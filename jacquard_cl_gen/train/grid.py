"""λ grid search for the methods whose catalogue entry gives a hyperparameter grid values
(Online EWC's ``ewc_lambda``, SI's ``si_c``).

Each value is trained on a short schedule (``grid_epochs`` epochs per task,
everything else as the final run), scored by the mean 1-GA of the final model
over every task's **validation** set, and the best value (first on ties) is
used for the full run. The short runs are written under ``<out>/grid/`` and
the grid is recorded in the final result under ``"grid"``. A short run whose result is
already there with the same config is not trained again (a requeued sweep job resumes the
grid where it stopped).
"""

from pathlib import Path
from typing import Sequence

import numpy as np

from .catalogue import grid_parameters
from .. import fileio
from ..errors import JclError
from .config import TrainConfig, TrainError, recorded_config
from .loop import check_run_outputs, stop_signals, train_run, use_threads

# method -> the hyperparameter its grid searches (the catalogue's ``grid`` entries)
GRID_PARAMETER = grid_parameters()


def run_training(build, config: TrainConfig, out_dir, *, grid=None, grid_epochs: int = 2,
                 **options) -> dict:  # fmt: skip
    """What ``jcl-gen train`` runs: :func:`grid_search` over ``grid`` (values of the method's
    grid hyperparameter) when given, else :func:`~.loop.train_run`; ``options`` go to them
    (``threads``, ``device``, ``workers``, ``compile``, ``weights``, ``cache``, ``init``)."""
    if grid:
        return grid_search(build, config, grid, out_dir, grid_epochs=grid_epochs, **options)
    return train_run(build, config, out_dir, **options)


def grid_search(
    build,
    config: TrainConfig,
    values: Sequence[float],
    out_dir,
    *,
    grid_epochs: int = 2,
    threads=None,
    **options,
) -> dict:
    """Pick ``config``'s regularisation strength from ``values`` by validation; run it fully.

    ``options`` (``device``, ``workers``, ``compile``, ``weights``, ``cache``, ``init``) are
    passed to :func:`~.loop.train_run` (the short grid runs keep no weights); ``threads`` is
    set once, before the first short run (:func:`~.loop.use_threads`). The final run's outputs
    are checked before the grid starts.

    Returns
    -------
    dict
        The final run's result (with ``grid`` = values, scores, parameter, chosen value).
    """
    if config.method not in GRID_PARAMETER:
        raise TrainError(
            f"--grid applies to {' and '.join(GRID_PARAMETER)}, not to method {config.method}"
        )
    use_threads(threads)
    check_run_outputs(out_dir, config.run_name())
    with stop_signals(), fileio.output_folder(out_dir, "results", TrainError):
        grid = _search(build, config, values, out_dir, grid_epochs, options)
        final = config.replace(**{grid["parameter"]: grid["chosen"]})
        return train_run(build, final, out_dir, extra={"grid": grid}, **options)


def _search(build, config: TrainConfig, values, out_dir, grid_epochs: int, options: dict) -> dict:
    """The short runs of the grid (those already finished are read back); the grid record."""
    parameter = GRID_PARAMETER[config.method]
    short_options = {**options, "weights": "none"}
    scores = []
    for value in values:
        short = config.replace(**{parameter: float(value)}, epochs=min(config.epochs, grid_epochs))
        name = f"{config.run_name()}-{parameter}-{value:g}"
        fileio.make_own_folder(Path(out_dir) / "grid", "grid search", TrainError)
        result = _finished(Path(out_dir) / "grid" / f"{name}.json", short, options.get("init"))
        if result is None:
            result = train_run(build, short, Path(out_dir) / "grid", name=name, **short_options)
        scores.append(float(np.mean(result["final_validation"]["one_grasp"])))
    return {
        "parameter": parameter,
        "values": [float(v) for v in values],
        "scores": scores,
        "chosen": float(values[int(np.argmax(scores))]),
        "grid_epochs": min(config.epochs, grid_epochs),
        "criterion": "mean final validation 1-GA over all tasks",
    }


def _finished(path: Path, config: TrainConfig, init):
    """The result at ``path`` when it is one of ``config`` (and ``init``), else None (then it is
    retrained)."""
    from ..score.results import read_result
    from .weights import init_identity

    if not path.is_file():
        return None
    try:
        result = read_result(path).to_dict()
    except JclError:  # not a readable result of ours: retrained
        return None
    same_init = (result.get("init") or {}).get("sha256") == (
        init_identity(init)["sha256"] if init is not None else None
    )
    same_config = recorded_config(result.get("config")) == config.to_dict()
    return result if same_config and same_init else None
