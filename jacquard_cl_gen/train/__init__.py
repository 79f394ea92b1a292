"""The reference trainer: GR-ConvNet with a class head, the paper's ten methods.

Torch is an optional extra. This package's ``__init__`` imports nothing so
that the torch-free parts (``catalogue``, ``config``, ``report``) load without
it; ``model``, ``loss``, ``loop``, ``evaluate``, ``buffer`` and ``methods``
need torch.

Entry points: :func:`jacquard_cl_gen.train.loop.train_run` (one method, one
order) and :func:`jacquard_cl_gen.train.report.make_report` (Table 1 and
Figure 6 from result JSONs: :func:`jacquard_cl_gen.score.report.make_report`
with this trainer's method catalogue).
"""

from .config import METHODS, TrainConfig, quick_config  # noqa: F401
