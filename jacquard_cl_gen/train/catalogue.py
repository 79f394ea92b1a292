"""The catalogue of continual-learning methods: one entry per method, torch-free.

Everything that names a method is derived from :data:`CATALOGUE`: the training config's checks
(:mod:`.config`), the plugin built for a run (:mod:`.methods`), the ``jcl-gen train`` options and
help, the λ grid (:mod:`.grid`), and Table 1's rows, labels and sections (:mod:`.report`). Adding a
method is its plugin file in ``train/methods/`` and its entry here (plus a
:class:`~.config.TrainConfig` field for each new hyperparameter).

Examples
--------
>>> from jacquard_cl_gen.train.catalogue import method_entry, table_order
>>> method_entry("ewc").label, method_entry("ewc").grid
('Online EWC', 'ewc_lambda')
>>> table_order(memory=True)
('replay', 'agem', 'lwf-mem', 'podnet-mem')
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple


@dataclass(frozen=True)
class Hyperparameter:
    """One method hyperparameter: a :class:`~.config.TrainConfig` field and its CLI option.

    Attributes
    ----------
    field : str
        The TrainConfig field (its default lives there, with the other defaults).
    option : str
        The ``jcl-gen train`` option that sets it.
    kind : {"float", "int"}
        The option's type.
    help : str
        One line for ``--help`` (the default is appended from TrainConfig).
    minimum : float
        Smallest value accepted.
    strict : bool
        True: the value must be greater than ``minimum``; False: at least ``minimum``.
    optional : bool
        The field may be None (``ewc_fisher_samples``: None = every training image).
    """

    field: str
    option: str
    kind: str
    help: str
    minimum: float = 0.0
    strict: bool = False
    optional: bool = False

    def check(self, value) -> Optional[str]:
        """None when ``value`` is acceptable, else the reason in a few words."""
        if value is None:
            return None if self.optional else "must be set"
        ok = value > self.minimum if self.strict else value >= self.minimum
        if ok:
            return None
        return f"must be {'>' if self.strict else '>='} {self.minimum:g}, got {value}"


@dataclass(frozen=True)
class MethodEntry:
    """One continual-learning method of Table 1.

    Attributes
    ----------
    name : str
        The ``--method`` value and the result file's ``method``.
    label : str
        Its row label in Table 1 and its legend in Figure 6 (the paper's words).
    memory : bool
        Whether it keeps training images of finished tasks (Table 1's two sections).
    plugin : str
        ``"module:Class"`` of its plugin under ``jacquard_cl_gen.train.methods`` (imported only
        when a run starts, since plugins need torch).
    summary : str
        One line for ``jcl-gen train --help``.
    hyperparameters : tuple of Hyperparameter
        The config fields the method reads beyond the common ones.
    grid : str or None
        The hyperparameter that ``--grid`` searches (by validation), if any.
    table1_grid : tuple of float
        The values of ``grid`` that ``jcl-gen sweep`` searches for Table 1 by default.
    step_cost : float
        A training step's cost relative to fine-tuning's (extra forward and backward passes),
        for ``jcl-gen sweep --dry-run``'s estimate.
    """

    name: str
    label: str
    memory: bool
    plugin: str
    summary: str
    hyperparameters: Tuple[Hyperparameter, ...] = ()
    grid: Optional[str] = None
    table1_grid: Tuple[float, ...] = ()
    step_cost: float = 1.0


_BUFFER = Hyperparameter(
    "buffer_per_task",
    "--buffer",
    "int",
    "Memory methods: images kept per finished task.",
    minimum=1,
)
_TEMPERATURE = Hyperparameter(
    "temperature",
    "--temperature",
    "float",
    "LwF: softmax temperature of the class distillation.",
    strict=True,
)
_EWC = (
    Hyperparameter("ewc_lambda", "--ewc-lambda", "float", "Online EWC strength λ."),
    Hyperparameter("ewc_gamma", "--ewc-gamma", "float", "Online EWC Fisher decay γ."),
    Hyperparameter(
        "ewc_fisher_samples",
        "--ewc-fisher-samples",
        "int",
        "Online EWC: training images for the Fisher (unset: all).",
        minimum=1,
        optional=True,
    ),
)
_SI = (
    Hyperparameter("si_c", "--si-c", "float", "SI strength c."),
    Hyperparameter("si_xi", "--si-xi", "float", "SI damping ξ."),
)

# The λ values searched by validation for Table 1 (the paper: "grid search"; our losses are
# per-pixel means, so the useful range is wide)
_TABLE1_GRID = (1e0, 1e2, 1e4, 1e6)

# Table 1's order: the methods without memory, then those with memory.
CATALOGUE: Tuple[MethodEntry, ...] = (
    MethodEntry(
        "offline",
        "Offline (upper bound)",
        False,
        "finetune:Offline",
        "all tasks' training sets at once (the upper bound)",
    ),
    MethodEntry(
        "finetune",
        "Fine-tuning",
        False,
        "finetune:Finetune",
        "the tasks in turn, nothing kept (the lower bound)",
    ),
    MethodEntry(
        "ewc",
        "Online EWC",
        False,
        "ewc:EWC",
        "a Fisher-weighted pull towards earlier weights",
        _EWC,
        grid="ewc_lambda",
        table1_grid=_TABLE1_GRID,
    ),
    MethodEntry(
        "si",
        "SI",
        False,
        "si:SI",
        "a path-integral-weighted pull towards earlier weights",
        _SI,
        grid="si_c",
        table1_grid=_TABLE1_GRID,
    ),
    MethodEntry(
        "lwf",
        "LwF without memory",
        False,
        "lwf:LwF",
        "the previous model distils into the current batch",
        (_TEMPERATURE,),
        step_cost=1.3,
    ),
    MethodEntry(
        "podnet",
        "PodNet without memory",
        False,
        "podnet:PodNet",
        "pooled-feature distillation of the previous model on the current batch",
        step_cost=1.3,
    ),
    MethodEntry(
        "replay",
        "Memory Replay",
        True,
        "replay:Replay",
        "a memory batch beside every current batch",
        (_BUFFER,),
        step_cost=2.0,
    ),
    MethodEntry(
        "agem",
        "A-GEM",
        True,
        "agem:AGEM",
        "gradients projected so the memory's loss does not rise",
        (_BUFFER,),
        step_cost=2.0,
    ),
    MethodEntry(
        "lwf-mem",
        "LwF",
        True,
        "lwf:LwFMemory",
        "LwF distilled on memory batches",
        (_BUFFER, _TEMPERATURE),
        step_cost=2.0,
    ),
    MethodEntry(
        "podnet-mem",
        "PodNet",
        True,
        "podnet:PodNetMemory",
        "PodNet distilled on memory batches",
        (_BUFFER,),
        step_cost=2.0,
    ),
)

_BY_NAME = {entry.name: entry for entry in CATALOGUE}
METHODS: Tuple[str, ...] = tuple(_BY_NAME)


def method_entry(name: str) -> Optional[MethodEntry]:
    """The entry of method ``name``, or None for a method outside the catalogue (a user's own,
    recorded with :mod:`jacquard_cl_gen.score.recorder` or Avalanche)."""
    return _BY_NAME.get(name)


def table_order(memory: bool) -> Tuple[str, ...]:
    """The catalogue's methods of one Table 1 section, in the paper's order."""
    return tuple(entry.name for entry in CATALOGUE if entry.memory == memory)


def hyperparameters() -> Tuple[Hyperparameter, ...]:
    """Every method hyperparameter once, in catalogue order (a shared one, e.g. ``--buffer``,
    appears once)."""
    seen = {}
    for entry in CATALOGUE:
        for h in entry.hyperparameters:
            seen.setdefault(h.field, h)
    return tuple(seen.values())


def grid_parameters() -> dict:
    """Method name → the hyperparameter its ``--grid`` searches, for the methods that have one."""
    return {entry.name: entry.grid for entry in CATALOGUE if entry.grid}


def table1_grids() -> dict:
    """Method name → the values ``jcl-gen sweep`` searches by default, for the grid methods."""
    return {entry.name: entry.table1_grid for entry in CATALOGUE if entry.grid}
