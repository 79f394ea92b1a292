"""Predictions files of a run -> the result file ``jcl-gen report`` reads (``jcl-gen record``).

Each file is scored by :func:`~jacquard_cl_gen.score.score_predictions`, exactly as
``jcl-gen score`` scores it; the rows go into a :class:`~.recorder.Recorder`, which writes
the result file with its provenance.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Mapping, Optional, Sequence, Union

import numpy as np

from .. import data
from .evaluation import METRIC_NAMES, pooled
from .outputs import RecorderError
from .recorder import Recorder
from .results import RunResult, write_result


def record_predictions(
    build,
    predictions: Sequence,
    output,
    *,
    method: str,
    validation: Optional[Sequence] = None,
    label: Optional[str] = None,
    order: Union[int, Sequence[str], None] = None,
    joint: bool = False,
    decode: str = "canonical",
    width_scale=None,
    **provenance,
) -> dict:
    """Predictions files of a run -> the result file (what ``jcl-gen record`` calls).

    Parameters
    ----------
    build : str or Path
    predictions : sequence of path
        Either one file with ``after/<i>`` rows and its ``order`` attribute, or one file
        per training position, file ``i`` holding ``tasks/<task_id>`` for every task of
        the order after training ``order[0..i]`` (``docs/metrics.md``).
    output : str or Path
        The result JSON to write.
    method, label, joint, decode, width_scale
        As :class:`Recorder` and :func:`~jacquard_cl_gen.score.score_predictions`.
    validation : sequence of path, optional
        Validation-split predictions, one file per position holding at least the
        current task (Figure 6's curve); without them the curve stays empty.
    order : int or sequence of str, optional
        The run's order; default the predictions file's ``order`` (one file with
        ``after/`` rows) or the build's order 0.
    **provenance
        ``config``, ``profile``, ``epochs``, ``quick``, ``name``, ``memory``, ``size``.

    Returns
    -------
    dict
        The result, as written.
    """
    from .scoring import score_predictions

    files = [Path(p) for p in predictions]
    if not files:
        raise RecorderError("record: no predictions files given")

    def score(path, split="test", trained=None):
        return score_predictions(
            build, path, split=split, decode=decode, width_scale=width_scale, trained=trained
        )

    def trained_at(i):
        """Position i's files were written after training the order's first i + 1 tasks (all
        of them for a joint run): on a scenario build, what the class prediction may name."""
        return ids if joint else ids[: i + 1]

    first = score(files[0])
    if "run" in first:  # one file with after/<i> rows: its order is the run's
        if len(files) > 1:
            raise RecorderError(
                f"{files[0]}: holds after/ rows; give it alone, not with "
                f"{len(files) - 1} more file(s)"
            )
        run = first["run"]
        order_ids = list(run["order"])
        if order is not None and not isinstance(order, (list, tuple)):
            stated = data.resolve_order(build, order)[1]
            if stated[: len(order_ids)] != order_ids:
                raise RecorderError(
                    f"{files[0]}: its order {', '.join(order_ids)} is not order "
                    f"{order} of the build ({', '.join(stated)})"
                )
        none = [[None] * len(order_ids) for _ in range(run["rows"])]
        rows = [
            {
                t: {m: run["matrices"].get(m, none)[i][j] for m in METRIC_NAMES}
                for j, t in enumerate(order_ids)
            }
            for i in range(run["rows"])
        ]
        order, tasks, ids = order_ids, None, order_ids
    else:  # one file per training position (or one for a joint run)
        order = 0 if order is None else order
        ids = data.resolve_order(build, order)[1]

        if data.scenario(build) is not None:
            first = score(files[0], trained=trained_at(0))
        rows = [first["tasks"]] + [
            score(p, trained=trained_at(i))["tasks"] for i, p in enumerate(files[1:], 1)
        ]
        if joint:  # the order's tasks the file holds
            order, tasks = [t for t in ids if t in rows[0]], None
        else:
            tasks = min(len(rows), len(ids))
    recorder = Recorder(
        build,
        method=method,
        label=label,
        order=order,
        tasks=tasks,
        joint=joint,
        decode=decode,
        producer="jcl-gen record",
        **provenance,
    )
    if len(rows) != recorder.positions:
        raise RecorderError(
            f"{files[0]}: {len(rows)} row(s) of predictions for "
            f"{recorder.positions} training position(s) of order "
            f"{', '.join(recorder.task_ids)}"
        )
    vals = [Path(p) for p in (validation or [])]
    if vals and len(vals) != len(rows):
        raise RecorderError(f"record: {len(vals)} validation file(s) for {len(rows)} row(s)")
    for i, row in enumerate(rows):
        val = None
        if vals:
            tasks = score(vals[i], "val", trained=trained_at(i))["tasks"]
            current = recorder.task_ids if joint else [recorder.task_ids[i]]
            lacking = [t for t in current if t not in tasks]
            if lacking:
                raise RecorderError(
                    f"{vals[i]}: lacks tasks/{lacking[0]} (validation of the "
                    f"task trained at position {i})"
                )
            val = pooled([tasks[t] for t in current])
        lacking = [t for t in recorder.task_ids if t not in row]
        if lacking:
            where = files[0] if len(files) == 1 else files[i]
            raise RecorderError(
                f"{where}: lacks tasks/{lacking[0]} (every task of the order "
                f"{', '.join(recorder.task_ids)} after position {i})"
            )
        recorder.add_row(row, val)
    recorded = recorder.result()
    result = dataclasses.replace(
        recorded,
        decode=first["decode"],  # what score_predictions decoded with (its width scale)
        extra={**recorded.extra, "predictions": [p.name for p in files]},
    )
    write_result(output, result)
    return result.to_dict()


def describe(result: Union[Mapping, RunResult]) -> str:
    """One line about a result: method, label, rows x tasks, final 1-GA (for the CLI)."""
    result = result.to_dict() if isinstance(result, RunResult) else result
    matrix = result["matrices"]["one_grasp"]
    return (
        f"{result['method']} ({result.get('label', result['method'])}): {len(matrix)}x"
        f"{len(matrix[0])} matrices, final 1-GA {100 * np.mean(matrix[-1]):.1f} %, "
        f"order {json.dumps(result['tasks'])}"
    )
