"""What a build's scenario (``docs/scenarios.md``) sets on its Avalanche benchmark: which
streams carry task labels, and which classes each experience holds.

Avalanche's own benchmarks say both on their experiences, and stock strategies and models read
them there rather than from the data:

- ``task_labels`` (and ``task_label``) exist on the experiences of a task-aware benchmark only
  (``with_task_labels``, ``task_incremental_benchmark``; ``nc_benchmark(task_labels=True)``).
  Their presence is what switches a strategy to its task-balanced loader and its task-aware
  forward (``avalanche_forward(model, x, t)``, which a ``MultiTaskModule`` such as
  ``MultiHeadClassifier`` splits by task), and what a ``MultiTaskModule`` adapts its heads to.
- ``classes_in_this_experience``, ``previous_classes``, ``classes_seen_so_far`` and
  ``future_classes`` are what ``IncrementalClassifier`` grows to (``max + 1``),
  ``MultiHeadClassifier`` sizes a task's head by, and several plugins and metrics read.
  ``class_incremental_benchmark`` derives them from the labels found in each experience's data;
  here they are the build's own record of each task's classes, so a small split that misses a
  class changes nothing. They are lists in label order, as ``nc_benchmark``'s experiences give
  them.

Class labels are the build's in every experience (Avalanche's default,
``class_ids_from_zero_in_each_exp=False``): the packed target and the evaluation core score
against the build's labels, so a per-task head is one restricted to the experience's
``classes_in_this_experience`` rather than one renumbered from 0.
"""

from __future__ import annotations

from copy import copy
from typing import Mapping, Optional, Sequence

from avalanche.benchmarks.scenarios.generic_scenario import CLScenario, EagerCLStream
from avalanche.benchmarks.scenarios.task_aware import with_task_labels

from ..errors import ArgumentError

#: which of the scenario's task-label settings each Avalanche stream follows: validation is an
#: evaluation, so it is given the task id exactly when the test is
LABEL_SETTING = {"train": "train", "valid": "test", "test": "test"}


def stream_task_labels(build, scenario: Optional[Mapping], task_labels) -> dict:
    """Whether each stream's experiences carry task labels: ``{"train", "valid", "test"}``.

    Parameters
    ----------
    build : str or Path
        The build (named in the error message).
    scenario : mapping or None
        The build's scenario record (``data.scenario``); None for a build without one.
    task_labels : bool or None
        ``grasp_benchmark``'s argument. None takes the scenario's setting (no task labels
        without a scenario). On a build without a scenario, True gives every stream task labels
        (the paper's build records no task-label setting to contradict); on a scenario build an
        explicit value must be the scenario's, at training and at test.

    Raises
    ------
    ArgumentError
        ``task_labels`` neither a bool nor None, or contradicting the build's scenario.
    """
    if task_labels is not None and not isinstance(task_labels, bool):
        raise ArgumentError(f"task_labels must be True, False or None, got {task_labels!r}")
    if scenario is None:
        given = bool(task_labels)
        return {stream: given for stream in LABEL_SETTING}
    recorded = scenario["task_labels"]
    if task_labels is not None and (recorded["train"], recorded["test"]) != (task_labels,) * 2:
        raise ArgumentError(
            f"{build}: task_labels={task_labels} contradicts the build's scenario "
            f"({scenario['type']}: task labels at training {_yes(recorded['train'])}, at test "
            f"{_yes(recorded['test'])}); leave task_labels out to take the scenario's, or build "
            f"a recipe whose scenario.task_labels says otherwise (docs/scenarios.md)"
        )
    return {stream: bool(recorded[setting]) for stream, setting in LABEL_SETTING.items()}


def _yes(value: bool) -> str:
    return "yes" if value else "no"


def with_stream_task_labels(benchmark: CLScenario, labelled: Mapping[str, bool]) -> CLScenario:
    """``benchmark`` with Avalanche's task-aware attributes (``task_labels``, ``task_label``) on
    the experiences of the streams ``labelled`` names True; the others are left without, as
    on a benchmark that gives no task labels."""
    streams = [
        with_task_labels(stream) if labelled[name] else stream
        for name, stream in benchmark.streams.items()
    ]
    return CLScenario(streams)


def with_classes(benchmark: CLScenario, classes: Sequence[Sequence[int]]) -> CLScenario:
    """``benchmark`` whose experience ``i`` of every stream holds the class labels
    ``classes[i]``: ``classes_in_this_experience`` (those, sorted), ``previous_classes`` (of
    the experiences before it), ``classes_seen_so_far`` (both), ``future_classes`` (of the
    experiences after it, not seen so far); lists in label order."""
    streams = []
    for name, stream in benchmark.streams.items():
        experiences = list(stream)
        if len(experiences) != len(classes):
            raise ArgumentError(
                f"{name} stream: {len(experiences)} experiences, classes for {len(classes)}"
            )
        decorated = []
        for position, experience in enumerate(experiences):
            own = set(classes[position])
            before = set().union(*classes[:position])
            after = set().union(*classes[position + 1 :])
            experience = copy(experience)
            experience.classes_in_this_experience = sorted(own)
            experience.previous_classes = sorted(before)
            experience.classes_seen_so_far = sorted(own | before)
            experience.future_classes = sorted(after - own - before)
            decorated.append(experience)
        streams.append(EagerCLStream(name, decorated))
    return CLScenario(streams)
