"""``jcl-gen sweep``: every run of Table 1 through submitit (Slurm job arrays, or N local jobs).

``plan`` (torch-free) expands the options into runs; ``job`` is what a submitted job
runs; ``executors`` makes the submitit executors; ``start`` submits, skips, refuses and
reports; ``wait`` waits for the jobs of a start; ``estimate`` prices a plan from a measured
step time (``--dry-run``).
"""

from .plan import SweepPlan, Run, expand, make_config
from .start import LocalSettings, start_sweep, sweep_status

__all__ = [
    "SweepPlan",
    "Run",
    "expand",
    "make_config",
    "LocalSettings",
    "start_sweep",
    "sweep_status",
]
