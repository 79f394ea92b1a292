"""The recipe as frozen dataclasses, and the parser that validates a whole recipe up front."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from jacquard_cl_gen.errors import RecipeError
from jacquard_cl_gen.recipe.fields import Context, suggestion, to_json, type_name
from jacquard_cl_gen.recipe import ops as table  # read at call time: the table is the one place
from jacquard_cl_gen.recipe.scenario import ScenarioSpec, read_scenario
from jacquard_cl_gen.recipe.yamltree import Tree, format_path
from jacquard_cl_gen.seeds import hash_order, task_seed
from jacquard_cl_gen.source.categories import CategorySpec, normalize_synset, object_key

NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.-]*"
OBJECT_PATTERN = NAME_PATTERN  # a folder name of the release: no separator, no ".."
#: Longest recipe ``name``: it names the output file (``<name>.h5``, and its temporary
#: ``<name>.h5.tmp-<pid>``), and a file system holds a file name to 255 bytes.
MAX_NAME_LENGTH = 128
#: Longest task id (an HDF5 group name, and part of file names of results and predictions).
MAX_TASK_ID_LENGTH = 64
DEPTHS = ("perfect", "stereo")
GROUP_BY = ("image", "object")


@dataclass(frozen=True)
class SourceSpec:
    """Where the Jacquard release and the category metadata are.

    Paths written relative in the recipe are resolved against the recipe's folder (the current
    folder for a recipe given as text) and stored absolute.
    """

    root: Path | None = None
    metadata: Path | None = None
    depth: str = "perfect"


@dataclass(frozen=True)
class SelectSpec:
    """How many scenes per category, and the seed of the sha256 ordering that picks them.

    ``per_category``: scenes kept per category, ``None`` for all there are (``per_category:
    all``). ``exactly``: a category with fewer scenes is an error (``per_category: 150``); when
    false (``all``, ``{at_most: N}``) such a category gives all it has.
    """

    per_category: int | None = 150
    seed: int = 0
    exactly: bool = True


@dataclass(frozen=True)
class SplitSpec:
    """Scenes per split (stratified by category, largest remainder) and how scenes group.

    ``train``, ``val``, ``test``: scene counts (``int``), or shares of the scenes selected
    (``fractions.Fraction``, from ``train: 0.6``; :attr:`proportional`), turned into counts by
    :func:`jacquard_cl_gen.builder.select.split_totals`.
    """

    train: int | Fraction
    val: int | Fraction
    test: int | Fraction
    group_by: str = "image"
    seed: int = 0

    @property
    def proportional(self) -> bool:
        """Whether the sizes are shares of the selection rather than counts."""
        return any(isinstance(v, Fraction) for v in (self.train, self.val, self.test))


@dataclass(frozen=True)
class TaskSpec:
    """One task: an id, a description, a seed and its (optional) operations.

    ``operations`` holds ``(key, spec)`` pairs in the order of
    :data:`~jacquard_cl_gen.recipe.ops.OPERATIONS`; :meth:`operation` gives one by its key
    (``task.operation("light")``), ``None`` when the task does not have it.
    """

    id: str
    description: str
    seed: int
    operations: tuple = ()

    def operation(self, key: str):
        """The spec of the task's operation ``key`` (a key of the operation table), or None
        when the task does not have that operation.

        Raises
        ------
        KeyError
            ``key`` is not an operation of the table.
        """
        if key not in table.OPERATION:
            raise KeyError(f"{key!r} is not a task operation ({', '.join(table.OPERATION)})")
        return dict(self.operations).get(key)

    def ops(self) -> dict:
        """The resolved operations with every parameter (defaults filled), JSON-ready.

        ``{"seed": int, "background": {...}, "light": {...}, "blur": {...}}`` with only the
        operations the task has; ``{"seed": ...}`` alone for the original task.
        """
        data = {"seed": self.seed}
        for key, spec in self.operations:
            data[key] = to_json(spec)
        return data

    def steps(self) -> tuple:
        """``((step, spec), ...)``: the render step of each operation the task has, in order."""
        return tuple((table.OPERATION[key].step, spec) for key, spec in self.operations)

    @property
    def changes_depth(self) -> bool:
        """Whether the task alters depth (only a blur with ``depth: true`` does)."""
        rows = ((table.OPERATION[key], spec) for key, spec in self.operations)
        return any(row.changes_depth is not None and row.changes_depth(spec) for row, spec in rows)


@dataclass(frozen=True)
class Recipe:
    """A validated recipe. Exactly one of ``categories`` / ``top`` is set."""

    path: Path | None
    text: str
    sha256: str
    name: str
    version: str
    source: SourceSpec
    categories: tuple | None
    top: int | None
    select: SelectSpec
    splits: SplitSpec
    image_size: int
    tasks: tuple
    orders: tuple
    #: the ``scenario:`` section (:class:`~jacquard_cl_gen.recipe.scenario.ScenarioSpec`), None
    #: for the paper's domain-incremental recipe without one
    scenario: ScenarioSpec | None = None

    @property
    def task_ids(self) -> tuple:
        return tuple(task.id for task in self.tasks)

    def task(self, task_id: str) -> TaskSpec:
        for task in self.tasks:
            if task.id == task_id:
                return task
        raise KeyError(task_id)


TOP_KEYS = (
    "name",
    "version",
    "source",
    "categories",
    "select",
    "splits",
    "image_size",
    "tasks",
    "orders",
    "scenario",
)


def default_task_seed(task_id: str) -> int:
    """The seed of a task that names none: :func:`jacquard_cl_gen.seeds.task_seed`."""
    return task_seed(task_id)


def build_recipe(tree: Tree, text: str, path: Path | None, filename: str) -> Recipe:
    """Validate the YAML tree and build the :class:`Recipe` (every error a RecipeError)."""
    ctx = Context(filename, tree)
    base_dir = path.parent if path is not None else Path.cwd()
    doc = ctx.mapping(
        tree.value if tree.value is not None else {},
        (),
        TOP_KEYS,
        required=("name", "version", "categories", "splits", "tasks"),
    )
    name = ctx.string(
        doc["name"],
        ("name",),
        NAME_PATTERN,
        "a file-safe name (letters, digits, _ . -)",
        max_length=MAX_NAME_LENGTH,
    )
    version = ctx.string(doc["version"], ("version",))
    source = _source(ctx, doc.get("source"), base_dir)
    categories, top = _categories(ctx, doc["categories"])
    select = _select(ctx, doc.get("select"))
    n_classes = top if top is not None else len(categories)
    most = None if select.per_category is None else select.per_category * n_classes
    splits = _splits(ctx, doc["splits"], most, select.exactly)
    image_size = ctx.number(doc.get("image_size", 224), ("image_size",), 8, 1024, integer=True)
    raw_scenes = {}
    tasks = _tasks(ctx, doc["tasks"], base_dir, raw_scenes)
    ids = [task.id for task in tasks]
    orders = _orders(ctx, doc.get("orders"), ids, hash_order)
    names = None if categories is None else tuple(c.name for c in categories)
    scenario = read_scenario(ctx, doc.get("scenario"), tasks, raw_scenes, names)
    return Recipe(
        path=path,
        text=text,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        name=name,
        version=version,
        source=source,
        categories=categories,
        top=top,
        select=select,
        splits=splits,
        image_size=image_size,
        tasks=tuple(tasks),
        orders=orders,
        scenario=scenario,
    )


def _source(ctx, value, base_dir) -> SourceSpec:
    value = ctx.mapping({} if value is None else value, ("source",), ("root", "metadata", "depth"))
    paths = {}
    for key in ("root", "metadata"):
        raw = value.get(key)
        if raw is None:
            paths[key] = None
        else:
            given = Path(ctx.string(raw, ("source", key))).expanduser()
            paths[key] = given if given.is_absolute() else (base_dir / given).absolute()
    depth = ctx.choice(value.get("depth", "perfect"), ("source", "depth"), DEPTHS)
    return SourceSpec(root=paths["root"], metadata=paths["metadata"], depth=depth)


def _categories(ctx, value, path=("categories",)):
    if isinstance(value, dict):
        ctx.mapping(value, path, ("top",), required=("top",))
        return None, ctx.number(value["top"], path + ("top",), 1, 1000, integer=True)
    items = ctx.sequence(value, path, min_length=1)
    specs, seen, owner = [], {}, {}
    for index, item in enumerate(items):
        where = path + (index,)
        item = ctx.mapping(
            item, where, ("name", "synsets", "labels", "objects"), required=("name",)
        )
        name = ctx.string(item["name"], where + ("name",))
        if name in seen:
            raise ctx.error(
                where + ("name",), f"category '{name}' already given at {path[0]}[{seen[name]}]"
            )
        seen[name] = index
        synsets = []
        for i, synset in enumerate(ctx.sequence(item.get("synsets", []), where + ("synsets",))):
            raw = ctx.tree.raw.get(
                where + ("synsets", i), synset
            )  # as written: 02691156 is not octal
            try:
                synsets.append(normalize_synset(str(raw)))
            except ValueError:
                raise ctx.error(
                    where + ("synsets", i), f"not a WordNet synset offset: {raw!r}"
                ) from None
        labels = tuple(
            ctx.string(label, where + ("labels", i))
            for i, label in enumerate(ctx.sequence(item.get("labels", []), where + ("labels",)))
        )
        objects = _category_objects(ctx, item.get("objects", []), where + ("objects",), owner)
        specs.append(
            CategorySpec(name=name, synsets=tuple(synsets), labels=labels, objects=objects)
        )
    return tuple(specs), None


def _category_objects(ctx, value, where, owner: dict) -> tuple:
    """Object ids as written (``0123`` stays text); an id in two categories is an error."""
    objects = []
    for i, raw_value in enumerate(ctx.sequence(value, where)):
        raw = ctx.tree.raw.get(where + (i,), raw_value)
        if isinstance(raw_value, (bool, list, dict)) or raw_value is None:
            raise ctx.error(
                where + (i,),
                f"must be an object id (a folder name of the release), got {type_name(raw_value)}",
            )
        object_id = ctx.string(
            str(raw), where + (i,), OBJECT_PATTERN, "an object id (letters, digits, _.-)"
        )
        key = object_key(object_id)
        if key in owner:
            raise ctx.error(
                where + (i,), f"object '{object_id}' is already in {format_path(owner[key])}"
            )
        owner[key] = where + (i,)
        objects.append(object_id)
    return tuple(objects)


def _select(ctx, value) -> SelectSpec:
    value = ctx.mapping({} if value is None else value, ("select",), ("per_category", "seed"))
    seed = ctx.number(value.get("seed", 0), ("select", "seed"), 0, integer=True)
    path, raw = ("select", "per_category"), value.get("per_category", 150)
    if raw == "all":
        return SelectSpec(per_category=None, seed=seed, exactly=False)
    if isinstance(raw, dict):
        ctx.mapping(raw, path, ("at_most",), required=("at_most",))
        most = ctx.number(raw["at_most"], path + ("at_most",), 1, integer=True)
        return SelectSpec(per_category=most, seed=seed, exactly=False)
    try:
        return SelectSpec(per_category=ctx.number(raw, path, 1, integer=True), seed=seed)
    except RecipeError as exc:
        # a number (1.5, or 1.5e0 read as one): its own words
        if isinstance(raw, (int, float)) or any(w in str(exc) for w in ("in quotes", "a number")):
            raise
        raise ctx.error(
            path,
            "must be a number of scenes (exactly that many per category), all, or "
            f"{{at_most: N}}; got {type_name(raw)} {raw!r}",
        ) from None


def _split_sizes(ctx, value, path) -> dict:
    """``train``, ``val``, ``test`` as counts (integers) or as shares (any written with a
    decimal point: all three are then shares, 0 may be written 0)."""
    keys = ("train", "val", "test")
    shares = any(isinstance(value[k], float) for k in keys)
    if not shares:
        return {
            k: ctx.number(value[k], path + (k,), 1 if k != "val" else 0, integer=True) for k in keys
        }
    sizes = {}
    for key in keys:
        given = value[key]
        if isinstance(given, int) and not isinstance(given, bool) and given != 0:
            raise ctx.error(
                path + (key,),
                f"is the count {given}, but the other sizes are shares of the selection "
                f"(0.6): give all three as counts or all three as shares",
            )
        share = ctx.number(given, path + (key,), 0, 1, lo_open=key != "val")
        sizes[key] = Fraction(repr(float(share)))  # the decimal written, exactly
    total = sum(sizes.values())
    if total > 1:
        raise ctx.error(path, f"train + val + test = {float(total)!r}: shares add up to at most 1")
    return sizes


def _splits(ctx, value, most, exactly) -> SplitSpec:
    path = ("splits",)
    value = ctx.mapping(
        value, path, ("train", "val", "test", "group_by", "seed"), required=("train", "val", "test")
    )
    sizes = _split_sizes(ctx, value, path)
    counted = sum(v for v in sizes.values() if not isinstance(v, Fraction))
    if most is not None and counted > most:
        what = "" if exactly else "at most "
        raise ctx.error(
            path,
            f"train + val + test = {counted} exceeds the {what}{most} scenes selected "
            "(select.per_category x categories)",
        )
    return SplitSpec(
        **sizes,
        group_by=ctx.choice(value.get("group_by", "image"), path + ("group_by",), GROUP_BY),
        seed=ctx.number(value.get("seed", 0), path + ("seed",), 0, integer=True),
    )


def _tasks(ctx, value, base_dir, raw_scenes) -> list:
    """The tasks; each task's raw ``scenes:`` (read with the scenario) into ``raw_scenes``."""
    items = ctx.sequence(value, ("tasks",), min_length=1)
    tasks, seen = [], {}
    for index, item in enumerate(items):
        where = ("tasks", index)
        item = ctx.mapping(
            item, where, ("id", "description", "seed", "scenes", *table.OPERATION), required=("id",)
        )
        if item.get("scenes") is not None:
            raw_scenes[index] = item["scenes"]
        task_id = ctx.string(
            item["id"],
            where + ("id",),
            NAME_PATTERN,
            "a valid task id (letters, digits, _ . -)",
            max_length=MAX_TASK_ID_LENGTH,
        )
        if task_id in seen:
            raise ctx.error(
                where + ("id",), f"duplicate task id '{task_id}' (also tasks[{seen[task_id]}])"
            )
        seen[task_id] = index
        description = item.get("description", "")
        if not isinstance(description, str):
            raise ctx.error(where + ("description",), "must be a string")
        seed = (
            ctx.number(item["seed"], where + ("seed",), 0, integer=True)
            if "seed" in item
            else default_task_seed(task_id)
        )
        operations = tuple(
            (row.key, row.read_spec(ctx, item[row.key], where + (row.key,), base_dir))
            for row in table.OPERATIONS
            if item.get(row.key) is not None
        )
        tasks.append(
            TaskSpec(id=task_id, description=description, seed=seed, operations=operations)
        )
    return tasks


def _orders(ctx, value, ids: list, hash_order) -> tuple:
    if value is None:
        return (tuple(ids),)
    items = ctx.sequence(value, ("orders",), min_length=1)
    orders = []
    for index, item in enumerate(items):
        where = ("orders", index)
        if isinstance(item, dict):
            ctx.mapping(item, where, ("seed",), required=("seed",))
            seed = ctx.number(item["seed"], where + ("seed",), 0, integer=True)
            orders.append(tuple(hash_order(seed, ids)))
            continue
        order = ctx.sequence(item, where)
        for i, task_id in enumerate(order):
            if task_id not in ids:
                raise ctx.error(where + (i,), f"unknown task {task_id!r}{suggestion(task_id, ids)}")
        duplicates = sorted({t for t in order if order.count(t) > 1})
        missing = [t for t in ids if t not in order]
        if duplicates or missing:
            what = ", ".join(
                filter(
                    None,
                    [
                        duplicates and f"repeats {', '.join(duplicates)}",
                        missing and f"misses {', '.join(missing)}",
                    ],
                )
            )
            raise ctx.error(where, f"is not a permutation of the tasks: {what}")
        orders.append(tuple(order))
    return tuple(orders)
