"""The one frozen training configuration; every default lives here.

Torch-free, so that the CLI can validate options and ``report`` can read
configs without torch installed.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Tuple

from ..errors import JclError, TrainError
from ..seeds import train_seed
from . import catalogue


# Largest network input size accepted (pixels).
MAX_SIZE = 1024

# Table 1 order: without memory, then with memory (both from the catalogue).
METHODS_WITHOUT_MEMORY = catalogue.table_order(memory=False)
METHODS_WITH_MEMORY = catalogue.table_order(memory=True)
METHODS = catalogue.METHODS


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one training run (one method, one task order).

    A run is a pure function of (build, this config). Every field is recorded
    in the result JSON (:meth:`to_dict`); resuming requires an identical config. The method's
    own hyperparameters are part of it, no other method's: a method added to the catalogue
    changes no other method's config.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    order : int
        Index into the build's task orders.
    epochs : int
        Epochs per task (the paper's "iterations"): 20.
    lr : float
        Initial Adam learning rate, 5e-5.
    lr_decay : float
        Learning rate at epoch e (0-based, per task) is ``lr * lr_decay ** e``.
    batch_size : int
        Images per step (and per memory mini-batch), 8.
    size : int or None
        Network input size S in pixels; None = the build's image size.
    seed : int
        Root of every random generator of the run.
    class_weight : float
        Weight of the class cross-entropy added to the summed smooth-L1 map losses.
    positive_weight : float
        Weight of the extra angle and width terms averaged over the grasp pixels only
        (:func:`~.loss.grasp_loss`); 0 = GR-ConvNet's public loss alone (the paper profile).
    dropout : float
        Dropout probability before the four map heads (0 = off).
    augment : bool
        Rotation by k·90° and zoom 0.6–1.0 on training images (never on val/test).
    tasks : int or None
        Train on the first K tasks of the order only (smoke tests); evaluation
        still uses those K tasks.
    max_train, max_eval : int or None
        Use a seeded random subset of at most this many images per task for
        training / for validation and test (None = all).
    hyperparameters : mapping
        The values of the method's own hyperparameters by name, and no other method's: those its
        catalogue entry declares (:mod:`.catalogue`, with their defaults and ranges). Give the
        ones to change (``TrainConfig(method="ewc", hyperparameters={"ewc_lambda": 1e2})``); the
        others take their defaults. Recorded flat in :meth:`to_dict`, beside the common fields.
    quick : bool
        Set by :func:`quick_config`; recorded so quick results are never mistaken
        for the benchmark.
    profile : str
        Name of the :data:`PROFILES` entry the run started from (``paper`` by default);
        explicit options may have changed fields after it: the fields are the truth.
    precision : {"fp32", "bf16"}
        Compute precision of the network's forward passes (``train/speed.py``); weights,
        gradients and optimiser state are float32 either way.
    channels_last : bool
        NHWC memory format for the network (a speed switch; same maths, other kernels).
    multi_head : bool
        One class head per task, picked by the task id at training and test
        (``docs/training.md``, *Class heads*); only for builds that give task labels at
        training and test. Recorded only when on, so it is not in other runs' identity.
    online : bool
        The online protocol (:func:`online_config`): one pass over each task's training stream
        (``epochs`` must be 1), the test accuracy of every seen task measured every
        ``eval_every`` training samples and at each task's end (``RunResult.anytime``).
        Recorded only when set, so the epoch protocol's configs are what they were.
    eval_every : int or None
        Training samples between two measurements of the online protocol's curve (counted over
        the whole run); None when ``online`` is off.
    """

    method: str = "finetune"
    order: int = 0
    epochs: int = 20
    lr: float = 5e-5
    lr_decay: float = 0.9
    batch_size: int = 8
    size: Optional[int] = None
    seed: int = 0
    class_weight: float = 1.0
    positive_weight: float = 0.0
    dropout: float = 0.0
    augment: bool = True
    tasks: Optional[int] = None
    max_train: Optional[int] = None
    max_eval: Optional[int] = None
    hyperparameters: Mapping[str, object] = field(default=None, hash=False)
    quick: bool = False
    profile: str = "paper"
    precision: str = "fp32"
    channels_last: bool = False
    multi_head: bool = False
    online: bool = False
    eval_every: Optional[int] = None

    def __post_init__(self):
        if self.method not in METHODS:
            raise TrainError(f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}")
        object.__setattr__(self, "hyperparameters", _own_values(self.method, self.hyperparameters))
        positive = ("epochs", "batch_size")
        for name in positive:
            if getattr(self, name) < 1:
                raise TrainError(f"option {name} must be >= 1, got {getattr(self, name)}")
        for name in ("tasks", "max_train", "max_eval", "size"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise TrainError(f"option {name} must be >= 1, got {value}")
        if self.size is not None and self.size % 4:
            raise TrainError(f"option size must be a multiple of 4, got {self.size}")
        if self.profile not in PROFILES:
            raise TrainError(
                f"unknown profile {self.profile!r}; choose one of {', '.join(PROFILES)}"
            )
        for name in ("lr", "lr_decay"):
            if not getattr(self, name) > 0:
                raise TrainError(f"option {name} must be > 0, got {getattr(self, name)}")
        for name in ("class_weight", "positive_weight"):
            if not getattr(self, name) >= 0:
                raise TrainError(f"option {name} must be >= 0, got {getattr(self, name)}")
        if self.precision not in ("fp32", "bf16"):
            raise TrainError(f"option precision must be fp32 or bf16, got {self.precision!r}")
        if self.size is not None and self.size > MAX_SIZE:
            # activations grow with S²: 1024 px (Jacquard's own resolution) needs ~30 GB at batch 8
            raise TrainError(
                f"option size must be <= {MAX_SIZE} (Jacquard's resolution), got {self.size}"
            )
        for name, value in self.to_dict().items():
            if isinstance(value, float) and not math.isfinite(value):
                raise TrainError(f"option {name} must be a finite number, got {value}")
        if not 0.0 <= self.dropout < 1.0:
            raise TrainError(f"option dropout must be in [0, 1), got {self.dropout}")
        _check_online(self)

    def to_dict(self) -> dict:
        """Every field by name, the method's hyperparameters flat in the place of the
        ``hyperparameters`` field (the form results, checkpoints and weights record)."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name == "hyperparameters":
                out.update(self.hyperparameters)
            elif f.name == "multi_head" and not self.multi_head:
                continue  # off: the identity of every run from before the option
            elif f.name not in ONLINE_FIELDS or self.online:
                out[f.name] = getattr(self, f.name)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        """The config :meth:`to_dict` recorded; also one recorded before a run kept only its
        own method's hyperparameters (the other methods' values are dropped)."""
        data = recorded_config(data)
        method = data.get("method", cls.method)
        entry = catalogue.method_entry(method) if isinstance(method, str) else None
        own = {h.name for h in entry.hyperparameters} if entry else set()
        names = _COMMON
        unknown = sorted(set(data) - names - own, key=str)
        if unknown:
            raise TrainError(f"unknown training option {unknown[0]!r} in config")
        values = {k: v for k, v in data.items() if k in own}
        return cls(**{k: v for k, v in data.items() if k in names}, hyperparameters=values)

    def replace(self, **changes) -> "TrainConfig":
        """A copy with ``changes``: common fields and the method's hyperparameters by name.

        A new ``method`` starts from its own defaults. A hyperparameter of another method is
        refused in one line naming the methods it belongs to.
        """
        method = changes.get("method", self.method)
        values = {} if method != self.method else dict(self.hyperparameters)
        for name in [k for k in changes if k not in _COMMON]:
            values[name] = changes.pop(name)
        if "hyperparameters" in changes:
            values.update(changes.pop("hyperparameters") or {})
        return dataclasses.replace(self, **changes, hyperparameters=values)

    @property
    def entry(self) -> catalogue.MethodEntry:
        """The method's catalogue entry."""
        return catalogue.method_entry(self.method)

    @property
    def uses_memory(self) -> bool:
        return self.entry.memory

    def run_name(self) -> str:
        """File stem of this run's result: ``<method>-order<N>``."""
        return f"{self.method}-order{self.order}"


# The online protocol's fields: recorded (results, checkpoint identity, weights) only when
# ``online`` is set, so that every epoch-protocol run keeps the identity it had before them.
ONLINE_FIELDS = ("online", "eval_every")


def _check_online(config: TrainConfig) -> None:
    """The online protocol's options, and the methods it cannot run (from their catalogue
    entries: a joint stage, a pass over the training images after each task)."""
    if not config.online:
        if config.eval_every is not None:
            raise TrainError(
                "option eval_every (--eval-every) needs the online protocol (--online)"
            )
        return
    if config.eval_every is None or config.eval_every < 1:
        raise TrainError(f"option eval_every must be >= 1 with --online, got {config.eval_every}")
    if config.epochs != 1:
        raise TrainError(
            f"option epochs must be 1 with --online (one pass over each task's stream), "
            f"got {config.epochs}"
        )
    entry = config.entry
    if entry.joint:
        raise TrainError(
            f"method {config.method} cannot run --online: it trains one joint stage on all "
            f"tasks' data over epochs, not a stream of tasks"
        )
    if entry.task_end_pass is not None:
        raise TrainError(
            f"method {config.method} cannot run --online: it makes a second pass over each "
            f"task's training images after the task (its importance estimate), not one pass"
        )


# The fields every method shares (the hyperparameters are the method's, by name).
_COMMON = frozenset(f.name for f in dataclasses.fields(TrainConfig)) - {"hyperparameters"}
for _spec in catalogue.hyperparameters():
    if _spec.name in _COMMON:
        raise JclError(
            f"train/catalogue.py: hyperparameter {_spec.name!r} of "
            f"{', '.join(catalogue.methods_with(_spec.name))} is a common TrainConfig field; "
            f"rename it"
        )


def _own_values(method: str, given) -> dict:
    """The hyperparameters of ``method``: ``given`` checked, the rest its defaults, in the
    entry's order; a value the method does not have is refused in one line."""
    entry = catalogue.method_entry(method)
    given = dict(given or {})
    for name in given:
        if entry.hyperparameter(name) is None:
            owners = catalogue.methods_with(name)
            spec = next((h for h in catalogue.hyperparameters() if h.name == name), None)
            if spec is None:
                raise TrainError(f"unknown training option {name!r}")
            raise TrainError(
                f"option {name} ({spec.flag}) is a hyperparameter of "
                f"{', '.join(owners)}, not of method {method}"
            )
    values = {}
    for spec in entry.hyperparameters:
        value = spec.coerce(given.get(spec.name, spec.default))
        reason = spec.check(value)
        if reason:
            raise TrainError(f"option {spec.name} {reason}")
        values[spec.name] = value
    return values


def recorded_config(data: dict) -> dict:
    """A recorded config (a result's, a checkpoint's, a weights file's) as this version
    records it: the values of other methods' hyperparameters dropped, which jcl-gen up to
    0.2.0 recorded in every run's config (``ewc_lambda`` in a fine-tuning run). A record of a
    method outside the catalogue, or not a dict, comes back unchanged."""
    entry = catalogue.method_entry(data.get("method")) if isinstance(data, dict) else None
    if entry is None:
        return data
    own = {h.name for h in entry.hyperparameters}
    foreign = {h.name for h in catalogue.hyperparameters()} - own
    return {k: v for k, v in data.items() if k not in foreign}


# Training profiles (``--profile``): what each one sets over the TrainConfig defaults, in one
# place (documented in docs/training.md, with the measurements behind the cpu profile).
PROFILES = {
    # The paper's protocol as written (§4.2) with GR-ConvNet's public loss: 224 px (the build's
    # size), 20 epochs per task, Adam 5e-5 × 0.9 per epoch, class cross-entropy weight 1.
    "paper": dict(),
    # A CPU protocol that learns grasps on 2 cores: the paper's 20 epochs and 0.9 decay, but at
    # 64 px, from GR-ConvNet's own Adam rate (1e-3), with the grasp-pixel angle/width terms on
    # and the class term at 0.1 (the measurements behind each choice: docs/training.md).
    "cpu": dict(size=64, epochs=20, lr=1e-3, lr_decay=0.9, class_weight=0.1, positive_weight=1.0),
}


def profile_config(config: TrainConfig, profile: str) -> TrainConfig:
    """``config`` with the fields of ``PROFILES[profile]`` set and ``profile`` recorded."""
    if profile not in PROFILES:
        raise TrainError(f"--profile {profile}: choose one of {', '.join(PROFILES)}")
    return dataclasses.replace(config, profile=profile, **PROFILES[profile])


def describe_profile(config: TrainConfig) -> str:
    """One line with what the schedule of ``config`` is (printed at the start of a run)."""
    size = config.size if config.size is not None else "build size"
    quick = " (quick smoke test: not a benchmark result)" if config.quick else ""
    return (
        f"profile {config.profile}{quick}: size {size}, {config.epochs} epochs/task, "
        f"batch {config.batch_size}, Adam lr {config.lr:g} x {config.lr_decay:g}^epoch, "
        f"class weight {config.class_weight:g}, grasp-pixel weight {config.positive_weight:g}, "
        f"augment {'on' if config.augment else 'off'}"
        + (f", online: one pass, curve every {config.eval_every} samples" if config.online else "")
    )


# What --quick changes, in one place (documented in docs/training.md); a method's own
# hyperparameters declare their --quick value in the catalogue (``Hyperparameter.quick``).
QUICK = dict(size=32, epochs=1, max_train=16, max_eval=20, quick=True)


def quick_config(config: TrainConfig) -> TrainConfig:
    """The CPU smoke profile: 32 px, 1 epoch, 16 training and 20 val/test images per task, and
    the method's hyperparameters at their ``quick`` values (EWC: a 16-image Fisher)."""
    quick = {h.name: h.quick for h in config.entry.hyperparameters if h.quick is not None}
    return config.replace(**QUICK, **quick)


#: Training samples between two points of the online curve when ``--eval-every`` is not given:
#: ten batches of the default size.
EVAL_EVERY = 80


def online_config(config: TrainConfig, eval_every: Optional[int] = None) -> TrainConfig:
    """``config`` on the online protocol: one epoch per task (one pass over its stream), the
    accuracy curve measured every ``eval_every`` training samples (default :data:`EVAL_EVERY`).

    Raises
    ------
    TrainError
        For a method that cannot run in one pass (a joint stage, an extra pass after each
        task), in one line naming it and why.

    Examples
    --------
    >>> online_config(TrainConfig(method="replay"), 40).to_dict()["eval_every"]
    40
    >>> "online" in TrainConfig(method="replay").to_dict()
    False
    """
    every = EVAL_EVERY if eval_every is None else eval_every
    return config.replace(online=True, epochs=1, eval_every=every)


def derive_seed(*parts) -> int:
    """A 63-bit seed from ``sha256(":".join(parts))``: :func:`jacquard_cl_gen.seeds.train_seed`."""
    return train_seed(*parts)


def grid_values(text: str, option: str = "--grid") -> Tuple[float, ...]:
    """Parse ``"1e2,1e3,1e4"`` into floats; one-line error naming the option."""
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise TrainError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if not values or any(v < 0 for v in values):
        raise TrainError(f"{option}: expected non-negative numbers, got {text!r}")
    return values
