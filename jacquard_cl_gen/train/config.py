"""The one frozen training configuration; every default lives here.

Torch-free, so that the CLI can validate options and ``report`` can read
configs without torch installed.
"""
import dataclasses
import hashlib
from dataclasses import dataclass
from typing import Optional, Tuple

from ..errors import JclError


class TrainError(JclError):
    """A training run cannot start or resume (bad option, missing torch, config mismatch)."""


# Table 1 order: without memory, then with memory.
METHODS_WITHOUT_MEMORY = ("offline", "finetune", "ewc", "si", "lwf", "podnet")
METHODS_WITH_MEMORY = ("replay", "agem", "lwf-mem", "podnet-mem")
METHODS = METHODS_WITHOUT_MEMORY + METHODS_WITH_MEMORY


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one training run (one method, one task order).

    A run is a pure function of (build, this config). Every field is recorded
    in the result JSON; resuming requires an identical config.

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
    buffer_per_task : int
        Images stored per finished task by the memory methods.
    ewc_lambda, ewc_gamma : float
        Online EWC strength λ and Fisher decay γ.
    ewc_fisher_samples : int or None
        Training images used for the empirical Fisher (None = the whole train set).
    si_c, si_xi : float
        SI strength c and damping ξ.
    temperature : float
        Softmax temperature of the class-logit distillation (LwF, PodNet).
    quick : bool
        Set by :func:`quick_config`; recorded so quick results are never mistaken
        for the benchmark.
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
    dropout: float = 0.0
    augment: bool = True
    tasks: Optional[int] = None
    max_train: Optional[int] = None
    max_eval: Optional[int] = None
    buffer_per_task: int = 20
    ewc_lambda: float = 1e4
    ewc_gamma: float = 1.0
    ewc_fisher_samples: Optional[int] = None
    si_c: float = 1.0
    si_xi: float = 0.1
    temperature: float = 2.0
    quick: bool = False

    def __post_init__(self):
        if self.method not in METHODS:
            raise TrainError(f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}")
        positive = ("epochs", "batch_size", "buffer_per_task")
        for name in positive:
            if getattr(self, name) < 1:
                raise TrainError(f"option {name} must be >= 1, got {getattr(self, name)}")
        for name in ("tasks", "max_train", "max_eval", "ewc_fisher_samples", "size"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise TrainError(f"option {name} must be >= 1, got {value}")
        if self.size is not None and self.size % 4:
            raise TrainError(f"option size must be a multiple of 4, got {self.size}")
        if not 0.0 <= self.dropout < 1.0:
            raise TrainError(f"option dropout must be in [0, 1), got {self.dropout}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise TrainError(f"unknown training option {unknown[0]!r} in config")
        return cls(**data)

    @property
    def uses_memory(self) -> bool:
        return self.method in METHODS_WITH_MEMORY

    def run_name(self) -> str:
        """File stem of this run's result: ``<method>-order<N>``."""
        return f"{self.method}-order{self.order}"


# What --quick changes, in one place (documented in docs/training.md).
QUICK = dict(size=32, epochs=1, max_train=16, max_eval=20, ewc_fisher_samples=16, quick=True)


def quick_config(config: TrainConfig) -> TrainConfig:
    """The CPU smoke profile: 32 px, 1 epoch, 16 training and 20 val/test images per task."""
    return dataclasses.replace(config, **QUICK)


def derive_seed(*parts) -> int:
    """A 63-bit seed from ``sha256(":".join(parts))``, independent of any global RNG state."""
    digest = hashlib.sha256(":".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def grid_values(text: str, option: str = "--grid") -> Tuple[float, ...]:
    """Parse ``"1e2,1e3,1e4"`` into floats; one-line error naming the option."""
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise TrainError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if not values or any(v < 0 for v in values):
        raise TrainError(f"{option}: expected non-negative numbers, got {text!r}")
    return values
