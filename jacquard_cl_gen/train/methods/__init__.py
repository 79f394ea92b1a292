"""The paper's ten methods as plugins over one loop, registered by name."""
from ..config import METHODS, TrainConfig, TrainError
from .agem import AGEM
from .base import Method, TaskContext
from .ewc import EWC
from .finetune import Finetune, Offline
from .lwf import LwF, LwFMemory
from .podnet import PodNet, PodNetMemory
from .replay import Replay
from .si import SI

REGISTRY = {cls.name: cls for cls in (Offline, Finetune, EWC, SI, LwF, PodNet,
                                      Replay, AGEM, LwFMemory, PodNetMemory)}
assert tuple(REGISTRY) == METHODS


def make_method(config: TrainConfig) -> Method:
    """The plugin for ``config.method``."""
    try:
        return REGISTRY[config.method](config)
    except KeyError:
        raise TrainError(f"unknown method {config.method!r}") from None


__all__ = ["REGISTRY", "make_method", "Method", "TaskContext"]
