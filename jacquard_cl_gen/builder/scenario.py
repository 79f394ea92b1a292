"""Which selected scenes each task of a scenario recipe holds (docs/scenarios.md).

The split of a scene is decided once, over the whole selection, as without a scenario; a task
then holds the scenes of each split that its ``scenes:`` restriction takes, in the split's
sample-id order. Object groups deal the selected objects of each category, in the order of
``sha256(f"{seed}:{object_id}")``, into ``count`` groups in turn.
"""

from __future__ import annotations

from ..errors import BuildError
from ..seeds import hash_order
from .store import SPLITS


def object_groups(scenario, candidates, plan) -> dict:
    """``{object_id: group}`` of the selected objects (empty when the scenario has no groups)."""
    if not scenario.object_groups:
        return {}
    owner = {row[0]: row[1] for row in candidates.rows}
    per_class = {}
    for split in SPLITS:
        for sample_id, label in plan[split]:
            per_class.setdefault(label, set()).add(owner[sample_id])
    groups = {}
    for label in sorted(per_class):
        for position, object_id in enumerate(
            hash_order(scenario.group_seed, sorted(per_class[label]))
        ):
            groups[object_id] = position % scenario.object_groups
    return groups


def task_members(recipe, candidates, plan) -> dict | None:
    """``{task_id: {split: (index into plan[split], ...)}}``, or None without a scenario.

    Raises
    ------
    BuildError
        A task that holds no scene of a split that is not empty (one line naming the task).
    """
    scenario = recipe.scenario
    if scenario is None:
        return None
    groups = object_groups(scenario, candidates, plan)
    owner = {row[0]: row[1] for row in candidates.rows}
    names = candidates.class_names
    members = {}
    for task_id, spec in scenario.scenes:
        members[task_id] = {}
        for split in SPLITS:
            members[task_id][split] = tuple(
                index
                for index, (sample_id, label) in enumerate(plan[split])
                if (spec.categories is None or names[label] in spec.categories)
                and (spec.object_groups is None or groups[owner[sample_id]] in spec.object_groups)
                and (spec.views is None or candidates.scenes[sample_id].scene in spec.views)
            )
        for split in SPLITS:
            if plan[split] and not members[task_id][split]:
                raise BuildError(
                    f"scenario: task {task_id} holds no {split} scene of this selection "
                    "(more scenes per category in select, or fewer tasks)"
                )
    return members


def scenario_record(recipe, candidates, plan, members) -> dict:
    """The scenario as recorded in the build file, the manifest and croissant.json: the recipe's
    section (:meth:`~jacquard_cl_gen.recipe.scenario.ScenarioSpec.to_dict`) with, per task, its
    classes (labels, in label order) and its scenes per split."""
    record = recipe.scenario.to_dict()
    for task_id, spec in record["tasks"].items():
        labels = sorted({plan[split][i][1] for split in SPLITS for i in members[task_id][split]})
        spec["classes"] = labels
        spec["scenes"] = {split: len(members[task_id][split]) for split in SPLITS}
    return record
