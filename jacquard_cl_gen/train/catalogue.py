"""The catalogue of continual-learning methods: one entry per method, torch-free.

Everything that names a method is derived from :data:`CATALOGUE`: the training config's
hyperparameters and their checks (:mod:`.config`), the plugin built for a run (:mod:`.methods`),
the ``jcl-gen train`` options and help, the λ grid (:mod:`.grid`) and Table 1's grids
(``jcl-gen sweep``), the cost estimate of ``sweep --dry-run``, and Table 1's rows, labels and
sections (:mod:`.report`). Adding a method is its plugin file in ``train/methods/`` and its
entry here, hyperparameters included (docs/training.md, "Adding a method").

Examples
--------
>>> from jacquard_cl_gen.train.catalogue import method_entry, table_order
>>> method_entry("ewc").label, method_entry("ewc").grid
('Online EWC', 'ewc_lambda')
>>> method_entry("ewc").defaults()
{'ewc_lambda': 10000.0, 'ewc_gamma': 1.0, 'ewc_fisher_samples': None}
>>> table_order(memory=True)
('replay', 'agem', 'lwf-mem', 'podnet-mem')
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional, Tuple

from ..errors import JclError


@dataclass(frozen=True)
class Hyperparameter:
    """One hyperparameter of a method, declared once with the method (its entry).

    A run records the values of its own method's hyperparameters only (in its config, by name),
    so a hyperparameter added to one method changes no other method's runs.

    Attributes
    ----------
    name : str
        Its name in the run's config and the plugin's constructor keyword.
    default : float, int or None
        The value a run uses unless told otherwise.
    help : str
        One line for ``jcl-gen train --help`` (the default is appended).
    kind : {"float", "int"}
        The value's type (an int is accepted for a float and stored as a float).
    option : str or None
        The ``jcl-gen train`` option that sets it; None: ``--`` and the name with dashes.
    minimum : float
        Smallest value accepted.
    strict : bool
        True: the value must be greater than ``minimum``; False: at least ``minimum``.
    optional : bool
        The value may be None (``ewc_fisher_samples``: None = every training image).
    grid : tuple of float
        The values ``jcl-gen sweep`` searches by validation for Table 1 (``--grid``); at most
        one hyperparameter of a method has them.
    quick : float, int or None
        The value ``--quick`` sets (None: ``--quick`` leaves it alone).
    """

    name: str
    default: object
    help: str
    kind: str = "float"
    option: Optional[str] = None
    minimum: float = 0.0
    strict: bool = False
    optional: bool = False
    grid: Tuple[float, ...] = ()
    quick: object = None

    @property
    def flag(self) -> str:
        """The ``jcl-gen train`` option."""
        return self.option or "--" + self.name.replace("_", "-")

    def check(self, value) -> Optional[str]:
        """None when ``value`` is acceptable, else the reason in a few words."""
        if value is None:
            return None if self.optional else "must be set"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"must be a number, got {value!r}"
        if self.kind == "int" and not isinstance(value, int):
            return f"must be an integer, got {value!r}"
        ok = value > self.minimum if self.strict else value >= self.minimum
        if ok:
            return None
        return f"must be {'>' if self.strict else '>='} {self.minimum:g}, got {value}"

    def coerce(self, value):
        """``value`` as stored: a float hyperparameter given as an int becomes a float."""
        if self.kind == "float" and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        return value


@dataclass(frozen=True)
class TaskEndPass:
    """Single-image forward and backward passes a method makes over training images after each
    task (Online EWC's Fisher), counted by ``jcl-gen sweep --dry-run``'s estimate.

    Attributes
    ----------
    limit : str or None
        The hyperparameter that caps the images per pass (its None value: every image); None:
        every training image of the task.
    """

    limit: Optional[str] = None

    def images(self, values: Mapping, n: int) -> int:
        """Images in one pass over a task of ``n`` training images, for hyperparameter
        ``values``."""
        cap = values.get(self.limit) if self.limit else None
        return n if cap is None else min(n, int(cap))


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
        Whether it keeps training images of finished tasks (Table 1's two sections); a memory
        method declares the ``buffer_per_task`` hyperparameter (:data:`BUFFER`), which its
        plugin's base class turns into the replay buffer.
    plugin : str
        ``"module:Class"`` of its plugin under ``jacquard_cl_gen.train.methods`` (imported only
        when a run starts, since plugins need torch). The class takes the run's config and
        this entry's hyperparameters as keywords.
    summary : str
        One line for ``jcl-gen train --help``.
    hyperparameters : tuple of Hyperparameter
        The values the method reads beyond the common config: they are its run's config's
        ``hyperparameters``, passed to its plugin's constructor.
    joint : bool
        True: one training stage over all tasks' training sets at once (the offline upper
        bound), one row in its accuracy matrices.
    step_cost : float
        A training step's cost relative to fine-tuning's (extra forward and backward passes),
        for ``jcl-gen sweep --dry-run``'s estimate.
    task_end_pass : TaskEndPass or None
        The passes it makes after each task, for the same estimate.
    """

    name: str
    label: str
    memory: bool
    plugin: str
    summary: str
    hyperparameters: Tuple[Hyperparameter, ...] = ()
    joint: bool = False
    step_cost: float = 1.0
    task_end_pass: Optional[TaskEndPass] = None

    @property
    def grid(self) -> Optional[str]:
        """The hyperparameter that ``--grid`` searches (by validation), if any."""
        searched = [h.name for h in self.hyperparameters if h.grid]
        return searched[0] if searched else None

    @property
    def table1_grid(self) -> Tuple[float, ...]:
        """The values of :attr:`grid` that ``jcl-gen sweep`` searches for Table 1 by default."""
        return next((h.grid for h in self.hyperparameters if h.grid), ())

    def defaults(self) -> dict:
        """Hyperparameter name → default, in declaration order."""
        return {h.name: h.default for h in self.hyperparameters}

    def hyperparameter(self, name: str) -> Optional[Hyperparameter]:
        """The declaration of hyperparameter ``name``, or None when the method has none."""
        return next((h for h in self.hyperparameters if h.name == name), None)


# Shared by the memory methods: the buffer's size.
BUFFER = Hyperparameter(
    "buffer_per_task",
    20,
    "Memory methods: images kept per finished task.",
    kind="int",
    option="--buffer",
    minimum=1,
)
_TEMPERATURE = Hyperparameter(
    "temperature", 2.0, "LwF: softmax temperature of the class distillation.", strict=True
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
        joint=True,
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
        (
            Hyperparameter("ewc_lambda", 1e4, "Online EWC strength λ.", grid=_TABLE1_GRID),
            Hyperparameter("ewc_gamma", 1.0, "Online EWC Fisher decay γ."),
            Hyperparameter(
                "ewc_fisher_samples",
                None,
                "Online EWC: training images for the Fisher (unset: all).",
                kind="int",
                minimum=1,
                optional=True,
                quick=16,
            ),
        ),
        task_end_pass=TaskEndPass(limit="ewc_fisher_samples"),
    ),
    MethodEntry(
        "si",
        "SI",
        False,
        "si:SI",
        "a path-integral-weighted pull towards earlier weights",
        (
            Hyperparameter("si_c", 1.0, "SI strength c.", grid=_TABLE1_GRID),
            Hyperparameter("si_xi", 0.1, "SI damping ξ."),
        ),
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
        (BUFFER,),
        step_cost=2.0,
    ),
    MethodEntry(
        "agem",
        "A-GEM",
        True,
        "agem:AGEM",
        "gradients projected so the memory's loss does not rise",
        (BUFFER,),
        step_cost=2.0,
    ),
    MethodEntry(
        "lwf-mem",
        "LwF",
        True,
        "lwf:LwFMemory",
        "LwF distilled on memory batches",
        (BUFFER, _TEMPERATURE),
        step_cost=2.0,
    ),
    MethodEntry(
        "podnet-mem",
        "PodNet",
        True,
        "podnet:PodNetMemory",
        "PodNet distilled on memory batches",
        (BUFFER,),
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
            seen.setdefault(h.name, h)
    return tuple(seen.values())


def methods_with(name: str) -> Tuple[str, ...]:
    """The methods that have hyperparameter ``name``, in catalogue order."""
    return tuple(e.name for e in CATALOGUE if e.hyperparameter(name) is not None)


def grid_parameters() -> dict:
    """Method name → the hyperparameter its ``--grid`` searches, for the methods that have one."""
    return {entry.name: entry.grid for entry in CATALOGUE if entry.grid}


def table1_grids() -> dict:
    """Method name → the values ``jcl-gen sweep`` searches by default, for the grid methods."""
    return {entry.name: entry.table1_grid for entry in CATALOGUE if entry.grid}


def check_catalogue(entries: Tuple[MethodEntry, ...]) -> None:
    """Raise :class:`~jacquard_cl_gen.errors.JclError` naming the entry when the catalogue
    contradicts itself (checked at import, so that a new entry's mistake shows on the first
    command, not in a run)."""
    names, declared = set(), {}
    for entry in entries:
        where = f"train/catalogue.py: method {entry.name!r}"
        if entry.name in names:
            raise JclError(f"{where} is listed twice")
        names.add(entry.name)
        module, _, cls = entry.plugin.partition(":")
        if not module or not cls:
            raise JclError(f"{where}: plugin must be 'module:Class', got {entry.plugin!r}")
        own = [h.name for h in entry.hyperparameters]
        if len(own) != len(set(own)):
            raise JclError(f"{where} declares a hyperparameter twice")
        if sum(bool(h.grid) for h in entry.hyperparameters) > 1:
            raise JclError(f"{where}: at most one hyperparameter may have grid values")
        if entry.memory != (BUFFER.name in own):
            raise JclError(
                f"{where}: a method with memory declares {BUFFER.name} (catalogue.BUFFER), "
                f"one without does not"
            )
        if entry.task_end_pass and entry.task_end_pass.limit not in (None, *own):
            raise JclError(f"{where}: task_end_pass limit is not one of its hyperparameters")
        for h in entry.hyperparameters:
            if h.kind not in ("float", "int"):
                raise JclError(f"{where}: hyperparameter {h.name} kind must be float or int")
            if h.check(h.default) is not None:
                raise JclError(f"{where}: default of {h.name} {h.check(h.default)}")
            if declared.setdefault(h.name, h) != h:
                raise JclError(
                    f"{where}: hyperparameter {h.name} is declared differently by another "
                    f"method; share one declaration"
                )


check_catalogue(CATALOGUE)
