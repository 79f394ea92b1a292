"""The recipe's ``scenario:`` section and each task's ``scenes:`` restriction (docs/scenarios.md).

A recipe without ``scenario:`` is the paper's domain-incremental benchmark: every task holds
every selected scene. With it, each task may restrict its scenes by category, by object group
(disjoint groups of the selected objects) and by view (the release's scene number 0-4), and the
parser checks here, before anything is read, that the tasks fit the named scenario.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass

#: the scenarios a recipe may name (docs/scenarios.md has the table)
SCENARIOS = (
    "domain-incremental",
    "class-incremental",
    "object-incremental",
    "pose-incremental",
    "nic",
)
#: the view numbers of a Jacquard object (its scene prefixes: five poses)
VIEWS = tuple(range(5))
#: which restriction every task must give in each scenario, and must not share with another
REQUIRED = {
    "class-incremental": "categories",
    "object-incremental": "object_groups",
    "pose-incremental": "views",
}
SCENES_KEYS = ("categories", "object_groups", "views")


@dataclass(frozen=True)
class TaskScenes:
    """Which selected scenes one task holds; ``None`` in a field means no restriction there.

    ``categories``: class names; ``object_groups``: group indexes (0-based, of
    :attr:`ScenarioSpec.object_groups`); ``views``: scene numbers 0-4.
    """

    categories: tuple | None = None
    object_groups: tuple | None = None
    views: tuple | None = None

    def to_dict(self) -> dict:
        return {key: _listed(getattr(self, key)) for key in SCENES_KEYS}


@dataclass(frozen=True)
class ScenarioSpec:
    """A recipe's ``scenario:`` section, validated against its tasks.

    Attributes
    ----------
    type : str
        One of :data:`SCENARIOS`.
    task_labels_train, task_labels_test : bool
        Whether a learner is given the task id while training / at test time.
    shared_scenes : bool
        Whether a scene may be in more than one task (default: only in ``domain-incremental``).
    object_groups, group_seed : int, int
        How many disjoint object groups the selected objects of each category are dealt into
        (0: none), and the seed of the sha256 order that deals them.
    scenes : tuple of (task_id, TaskScenes)
        Each task's restriction, in recipe order.
    """

    type: str
    task_labels_train: bool
    task_labels_test: bool
    shared_scenes: bool
    object_groups: int
    group_seed: int
    scenes: tuple

    @property
    def class_head(self) -> str:
        """``"per-task"`` (task id at test), ``"seen"`` (classes seen so far) or ``"all"``."""
        if self.task_labels_test:
            return "per-task"
        return "seen" if self.type in ("class-incremental", "nic") else "all"

    def task_scenes(self, task_id: str) -> TaskScenes:
        return dict(self.scenes)[task_id]

    def to_dict(self) -> dict:
        """JSON-ready, as recorded in the build file, the manifest and croissant.json."""
        return {
            "type": self.type,
            "task_labels": {"train": self.task_labels_train, "test": self.task_labels_test},
            "shared_scenes": self.shared_scenes,
            "class_head": self.class_head,
            "object_groups": {"count": self.object_groups, "seed": self.group_seed},
            "tasks": {task_id: spec.to_dict() for task_id, spec in self.scenes},
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, allow_nan=False)


def _listed(value):
    return None if value is None else list(value)


def read_scenario(ctx, value, tasks, raw_scenes, categories) -> ScenarioSpec | None:
    """The :class:`ScenarioSpec` of a recipe, or None without ``scenario:``.

    ``raw_scenes``: ``{task index: the task's raw scenes: value}``; ``categories``: the recipe's
    category names (None for ``categories: {top: N}``).
    """
    if value is None:
        if raw_scenes:
            index = min(raw_scenes)
            raise ctx.error(
                ("tasks", index, "scenes"),
                "restricts the task's scenes, which needs a top-level scenario: section "
                "(docs/scenarios.md)",
            )
        return None
    path = ("scenario",)
    value = ctx.mapping(
        value, path, ("type", "task_labels", "shared_scenes", "object_groups"), required=("type",)
    )
    kind = ctx.choice(value["type"], path + ("type",), SCENARIOS)
    train, test = _task_labels(ctx, value.get("task_labels", False), path + ("task_labels",))
    shared = value.get("shared_scenes", kind == "domain-incremental")
    shared = ctx.boolean(shared, path + ("shared_scenes",))
    groups, group_seed = _object_groups(ctx, value.get("object_groups"), path + ("object_groups",))
    scenes = []
    for index, task in enumerate(tasks):
        where = ("tasks", index, "scenes")
        spec = _task_scenes(ctx, raw_scenes.get(index), where, categories, groups)
        need = REQUIRED.get(kind)
        if need is not None and getattr(spec, need) is None:
            raise ctx.error(
                ("tasks", index),
                f"a {kind} task must say scenes.{need} (which {need.replace('_', ' ')} it brings)",
            )
        if kind == "nic" and spec.categories is None and spec.object_groups is None:
            raise ctx.error(
                ("tasks", index),
                "a nic task must say scenes.categories or scenes.object_groups (what it brings)",
            )
        scenes.append((task.id, spec))
    _check_disjoint(ctx, kind, scenes)
    _check_cover(ctx, scenes, categories, groups, shared)
    return ScenarioSpec(kind, train, test, shared, groups, group_seed, tuple(scenes))


def _task_labels(ctx, value, path) -> tuple:
    if isinstance(value, dict):
        value = ctx.mapping(value, path, ("train", "test"))
        return (
            ctx.boolean(value.get("train", False), path + ("train",)),
            ctx.boolean(value.get("test", False), path + ("test",)),
        )
    given = ctx.boolean(value, path)
    return given, given


def _object_groups(ctx, value, path) -> tuple:
    if value is None:
        return 0, 0
    value = ctx.mapping(value, path, ("count", "seed"), required=("count",))
    count = ctx.number(value["count"], path + ("count",), 2, 64, integer=True)
    return count, ctx.number(value.get("seed", 0), path + ("seed",), 0, integer=True)


def _task_scenes(ctx, value, where, categories, groups) -> TaskScenes:
    if value is None:
        return TaskScenes()
    value = ctx.mapping(value, where, SCENES_KEYS)
    found = {}
    if value.get("categories") is not None:
        key = where + ("categories",)
        if categories is None:
            raise ctx.error(key, "needs the categories listed by name (not categories: {top: N})")
        found["categories"] = _items(
            ctx, value["categories"], key, lambda v, p: _category(ctx, v, p, categories)
        )
    if value.get("object_groups") is not None:
        key = where + ("object_groups",)
        if not groups:
            raise ctx.error(key, "needs scenario.object_groups: {count: N} (how many groups)")
        found["object_groups"] = _items(
            ctx,
            value["object_groups"],
            key,
            lambda v, p: ctx.number(v, p, 0, groups - 1, integer=True),
        )
    if value.get("views") is not None:
        found["views"] = _items(
            ctx,
            value["views"],
            where + ("views",),
            lambda v, p: ctx.number(v, p, VIEWS[0], VIEWS[-1], integer=True),
        )
    return TaskScenes(**found)


def _items(ctx, value, path, read) -> tuple:
    items = ctx.sequence(value, path, min_length=1)
    out = []
    for i, item in enumerate(items):
        got = read(item, path + (i,))
        if got in out:
            raise ctx.error(path + (i,), f"{got!r} is listed twice")
        out.append(got)
    return tuple(out)


def _category(ctx, value, path, categories) -> str:
    from jacquard_cl_gen.recipe.fields import suggestion

    name = ctx.string(value, path)
    if name not in categories:
        raise ctx.error(path, f"unknown category {name!r}{suggestion(name, list(categories))}")
    return name


def _check_disjoint(ctx, kind, scenes) -> None:
    """Class-, object- and pose-incremental tasks never share what they bring."""
    need = REQUIRED.get(kind) or ("categories" if kind == "nic" else None)
    if need is None:
        return
    owner = {}
    for index, (_, spec) in enumerate(scenes):
        for i, item in enumerate(getattr(spec, need) or ()):
            if item in owner:
                raise ctx.error(
                    ("tasks", index, "scenes", need, i),
                    f"{item!r} is already in tasks[{owner[item]}]: {kind} tasks must not "
                    f"share {need.replace('_', ' ')}",
                )
            owner[item] = index


def _check_cover(ctx, scenes, categories, groups, shared) -> None:
    """Every selected scene is in a task, and in one only unless ``shared_scenes``.

    Checked over the cells category x object group x view that the restrictions can name
    (categories only when a task names some).
    """
    by_category = categories is not None and any(s.categories for _, s in scenes)
    axes = (
        tuple(categories) if by_category else (None,),
        tuple(range(groups)) if groups else (None,),
        VIEWS,
    )
    taken = {}
    for index, (_, spec) in enumerate(scenes):
        for cell in itertools.product(*axes):
            if not _holds(spec, cell):
                continue
            if cell in taken and not shared:
                raise ctx.error(
                    ("tasks", index, "scenes"),
                    f"shares scenes ({_cell(cell)}) with tasks[{taken[cell]}]; a scene is in one "
                    "task only unless scenario.shared_scenes is true",
                )
            taken.setdefault(cell, index)
    for cell in itertools.product(*axes):
        if cell not in taken:
            raise ctx.error(
                ("scenario",),
                f"no task holds the scenes of {_cell(cell)}: every selected scene must be in a task",
            )


def _holds(spec: TaskScenes, cell) -> bool:
    return all(
        allowed is None or item is None or item in allowed
        for allowed, item in zip((spec.categories, spec.object_groups, spec.views), cell)
    )


def _cell(cell) -> str:
    category, group, view = cell
    words = [] if category is None else [f"category {category!r}"]
    words += [] if group is None else [f"object group {group}"]
    return ", ".join(words + [f"view {view}"])
