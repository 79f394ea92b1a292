"""The plan of a sweep: which runs make Table 1, their configs and where their results go.

Torch-free (``--status`` and the refusal of a differing sweep need no torch).
A run is one result file, exactly what ``jcl-gen train`` would write for the same
options: ``<out>/<method>-order<N>.json``, or ``<out>/seed<S>/...`` when the plan
has several seeds (``jcl-gen report`` reads one folder per seed).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Tuple

from ..catalogue import table1_grids
from ..config import (
    METHODS,
    TrainConfig,
    TrainError,
    profile_config,
    quick_config,
    recorded_config,
)

# The paper's λ grids (§4.2 "grid search"; docs/training.md, Reproducing Table 1).
TABLE1_GRIDS = table1_grids()  # method -> λ values searched by default (the catalogue's)
STATE_DIR = ".sweep"


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep trains (the defaults are the paper's Table 1).

    Attributes
    ----------
    build : str
        Build folder (absolute).
    out : str
        Results folder (absolute).
    methods : tuple of str
    orders : tuple of int or None
        None = every task order of the build.
    seeds : tuple of int
    grids : tuple of (method, values)
        λ grids chosen by validation (``jcl-gen train --grid``); methods without one
        train at their config's λ.
    grid_epochs : int
    profile : str
    quick : bool
    tasks : int or None
        Only the first K tasks (smoke tests).
    epochs : int or None
        Epochs per task over the profile's.
    init : str or None
        A state dict every run starts from (``--init``; absolute path).
    weights : str
    """

    build: str
    out: str
    methods: Tuple[str, ...] = METHODS
    orders: Optional[Tuple[int, ...]] = None
    seeds: Tuple[int, ...] = (0,)
    grids: Tuple[Tuple[str, Tuple[float, ...]], ...] = tuple(TABLE1_GRIDS.items())
    grid_epochs: int = 2
    profile: str = "paper"
    quick: bool = False
    tasks: Optional[int] = None
    epochs: Optional[int] = None
    init: Optional[str] = None
    weights: str = "final"

    def __post_init__(self):
        for method in self.methods:
            if method not in METHODS:
                raise TrainError(
                    f"--methods: unknown method {method!r}; choose from {', '.join(METHODS)}"
                )
        if not self.methods or not self.seeds or (self.orders is not None and not self.orders):
            raise TrainError("a sweep needs at least one method, order and seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise TrainError(f"--seeds: a seed is listed twice ({self.seeds})")

    def to_dict(self) -> dict:
        data = dataclasses.asdict(self)
        data["grids"] = {m: list(v) for m, v in self.grids}
        return data

    @classmethod
    def from_dict(cls, data: dict, where: str = "sweep plan") -> "SweepPlan":
        """The plan :meth:`to_dict` wrote (``.sweep/plan.json``); one line naming the first
        field that is missing or of the wrong type."""
        if not isinstance(data, dict):
            raise TrainError(f"{where}: not a sweep plan (a JSON object)")
        values = {}
        for spec in dataclasses.fields(cls):
            if spec.name not in data:
                raise TrainError(f"{where}: no {spec.name!r}")
            values[spec.name] = _plan_field(spec.name, data[spec.name], where)
        return cls(**values)

    @property
    def state_dir(self) -> Path:
        return Path(self.out) / STATE_DIR


def _plan_field(name: str, value, where: str):
    """One field of a recorded plan, as the dataclass holds it (lists back to tuples)."""

    def wrong(expected):
        return TrainError(f"{where}: {name} is {json.dumps(value)[:80]}, expected {expected}")

    def ints(items):
        if not isinstance(items, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in items
        ):
            raise wrong("a list of integers")
        return tuple(items)

    if name in ("build", "out", "profile", "weights"):
        if not isinstance(value, str):
            raise wrong("a string")
        return value
    if name == "methods":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise wrong("a list of method names")
        return tuple(value)
    if name == "seeds" or (name == "orders" and value is not None):
        return ints(value)
    if name == "grids":
        if not isinstance(value, dict) or not all(
            isinstance(v, list) and all(isinstance(x, (int, float)) for x in v)
            for v in value.values()
        ):
            raise wrong("a mapping of method to a list of numbers")
        return tuple((m, tuple(float(x) for x in v)) for m, v in value.items())
    if name == "quick":
        if not isinstance(value, bool):
            raise wrong("true or false")
        return value
    if name in ("grid_epochs", "tasks", "epochs"):
        if value is None and name != "grid_epochs":
            return None
        if not isinstance(value, int) or isinstance(value, bool):
            raise wrong("an integer")
        return value
    if name == "init":
        if value is not None and not isinstance(value, str):
            raise wrong("a path or null")
        return value
    return value


@dataclass(frozen=True)
class Run:
    """One run of a sweep: one result file."""

    id: str  # unique in the sweep: "<method>-order<N>" [+ "-seed<S>"]
    config: TrainConfig
    out: str  # folder of the result file
    grid: Optional[Tuple[float, ...]]
    grid_epochs: int
    init: Optional[str]
    weights: str

    @property
    def result_path(self) -> Path:
        return Path(self.out) / f"{self.config.run_name()}.json"

    @property
    def checkpoint_path(self) -> Path:
        return Path(self.out) / f".{self.config.run_name()}.ckpt"


def make_config(
    method: str,
    order: int,
    seed: int,
    profile: str,
    quick: bool,
    tasks: Optional[int] = None,
    **given,
) -> TrainConfig:
    """The config ``jcl-gen train`` builds from the same options (profile, then quick, then
    explicit options)."""
    config = profile_config(
        TrainConfig(method=method, order=order, seed=seed, tasks=tasks), profile
    )
    if quick:
        config = quick_config(config)
    return config.replace(**{k: v for k, v in given.items() if v is not None})


def expand(plan: SweepPlan, n_orders: int) -> List[Run]:
    """One :class:`Run` per (seed, order, method), in Table 1 order within each order."""
    orders = plan.orders if plan.orders is not None else tuple(range(n_orders))
    for order in orders:
        if not 0 <= order < n_orders:
            raise TrainError(
                f"--orders: order {order} is not one of the build's "
                f"{n_orders} task orders (0..{n_orders - 1})"
            )
    grids = dict(plan.grids)
    runs = []
    for seed in plan.seeds:
        out = Path(plan.out) if len(plan.seeds) == 1 else Path(plan.out) / f"seed{seed}"
        for order in orders:
            for method in plan.methods:
                config = make_config(
                    method, order, seed, plan.profile, plan.quick, plan.tasks, epochs=plan.epochs
                )
                suffix = f"-seed{seed}" if len(plan.seeds) > 1 else ""
                runs.append(
                    Run(
                        id=f"{config.run_name()}{suffix}",
                        config=config,
                        out=str(out),
                        grid=tuple(grids[method]) if method in grids else None,
                        grid_epochs=plan.grid_epochs,
                        init=plan.init,
                        weights=plan.weights,
                    )
                )
    return runs


def first_difference(there: dict, now: dict, prefix: str = "") -> Optional[str]:
    """``"key: A there, B now"`` for the first (sorted) differing key of two dicts, or None."""
    for key in sorted(set(there) | set(now), key=str):
        a, b = there.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            inner = first_difference(a, b, f"{prefix}{key}.")
            if inner:
                return inner
        elif a != b:
            return f"{prefix}{key}: {json.dumps(a)} there, {json.dumps(b)} now"
    return None


def check_result(run: Run, result: dict, build_info: dict) -> None:
    """Refuse (one line) a result already at ``run.result_path`` made with another config or
    build than ``run``'s; with a grid, the λ it chose may differ, the grid values may not."""
    config = run.config.to_dict()
    for key in ("config", "build", "grid", "init"):
        if result.get(key) is not None and not isinstance(result[key], dict):
            raise TrainError(
                f"{run.result_path}: not a result of this sweep ({key} is "
                f"{type(result[key]).__name__}, not a mapping); use another --out or move it away"
            )
    found = dict(recorded_config(result.get("config") or {}))
    if run.grid is not None:
        from ..grid import GRID_PARAMETER

        parameter = GRID_PARAMETER[run.config.method]
        found.pop(parameter, None)
        config.pop(parameter, None)
        grid = result.get("grid") or {}
        values = grid.get("values")
        if not isinstance(values, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
        ):
            values = None
        if values is None or [float(v) for v in values] != list(run.grid):
            config["grid"], found["grid"] = list(run.grid), grid.get("values")
    diff = first_difference(found, config)
    if diff is None:
        build = result.get("build") or {}
        diff = first_difference(
            {k: build.get(k) for k in ("build", "recipe_sha256")},
            {k: build_info.get(k) for k in ("build", "recipe_sha256")},
            "build ",
        )
    if diff is None and (result.get("init") or {}).get("sha256") != run_init_sha(run):
        diff = "init differs"
    if diff is not None:
        raise TrainError(
            f"{run.result_path}: a result of another config is already there "
            f"({diff}); use another --out or move it away"
        )


def run_init_sha(run: Run) -> Optional[str]:
    """sha256 of the run's ``--init`` file (what its result records), None without one."""
    if run.init is None:
        return None
    digest = hashlib.sha256()
    try:
        with open(run.init, "rb") as stream:
            for block in iter(lambda: stream.read(1 << 20), b""):
                digest.update(block)
    except OSError as exc:
        raise TrainError(f"--init {run.init}: cannot read it ({exc.strerror or exc})") from None
    return digest.hexdigest()
