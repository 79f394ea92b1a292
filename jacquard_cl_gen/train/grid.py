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
from .loop import train_run

# method -> the hyperparameter its grid searches (the catalogue's ``grid`` entries)
GRID_PARAMETER = grid_parameters()


def grid_search(
    build,
    config: TrainConfig,
    values: Sequence[float],
    out_dir,
    *,
    grid_epochs: int = 2,
    device: str = "auto",
    workers: int = 0,
    compile: bool = False,
    weights: str = "final",
    cache: bool = False,
    init=None,
) -> dict:
    """Pick ``config``'s regularisation strength from ``values`` by validation; run it fully.

    ``compile``, ``weights``, ``cache`` and ``init`` are passed to :func:`~.loop.train_run` (the short grid
    runs keep no weights).

    Returns
    -------
    dict
        The final run's result (with ``grid`` = values, scores, parameter, chosen value).
    """
    if config.method not in GRID_PARAMETER:
        raise TrainError(
            f"--grid applies to {' and '.join(GRID_PARAMETER)}, not to method {config.method}"
        )
    parameter = GRID_PARAMETER[config.method]
    scores = []
    for value in values:
        short = config.replace(**{parameter: float(value)}, epochs=min(config.epochs, grid_epochs))
        name = f"{config.run_name()}-{parameter}-{value:g}"
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        fileio.make_own_folder(Path(out_dir) / "grid", "grid search", TrainError)
        result = _finished(Path(out_dir) / "grid" / f"{name}.json", short, init)
        if result is None:
            result = train_run(
                build,
                short,
                Path(out_dir) / "grid",
                device=device,
                workers=workers,
                name=name,
                compile=compile,
                weights="none",
                cache=cache,
                init=init,
            )
        scores.append(float(np.mean(result["final_validation"]["one_grasp"])))
    chosen = float(values[int(np.argmax(scores))])
    final = config.replace(**{parameter: chosen})
    grid = {
        "parameter": parameter,
        "values": [float(v) for v in values],
        "scores": scores,
        "chosen": chosen,
        "grid_epochs": min(config.epochs, grid_epochs),
        "criterion": "mean final validation 1-GA over all tasks",
    }
    return train_run(
        build,
        final,
        out_dir,
        device=device,
        workers=workers,
        extra={"grid": grid},
        compile=compile,
        weights=weights,
        cache=cache,
        init=init,
    )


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
