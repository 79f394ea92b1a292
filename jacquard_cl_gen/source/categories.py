"""Recipe categories and how objects are matched to them.

Jacquard has no class labels; :mod:`.metadata` reads them from ShapeNet
metadata or a plain CSV. A category of the benchmark is a WordNet synset (the
paper regroups Jacquard "by WordNet synset"), a label, or a list of object ids
(for objects without metadata, such as those of the Jacquard sample archive).
"""

from __future__ import annotations

import re
from collections import Counter, defaultdict
from dataclasses import dataclass

from ..errors import ArgumentError
from .metadata import ObjectLabels, normalize_synset


def _label_key(text: str) -> str:
    """Labels compare without case, spaces, underscores or hyphens."""
    return re.sub(r"[\s_\-]+", "", text).lower()


def object_key(object_id: str) -> str:
    """Object ids compare without case or leading zeros (Jacquard drops one at times)."""
    return object_id.strip().lower().lstrip("0")


@dataclass(frozen=True)
class CategorySpec:
    """One benchmark category, as a recipe names it.

    Attributes
    ----------
    name : str
        The category name in outputs (``"desk lamp"``); also matched against
        object labels with case, spaces and underscores ignored.
    synsets : tuple[str, ...]
        WordNet offsets; normalised to 8 digits on construction.
    labels : tuple[str, ...]
        Extra labels to match (``"DeskLamp"``), case-insensitive.
    objects : tuple[str, ...]
        Object ids (folder names of the release) that belong to this category whatever
        their metadata says, and also when they have none.
    """

    name: str
    synsets: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()
    objects: tuple[str, ...] = ()

    def __post_init__(self):
        if not str(self.name).strip():
            raise ArgumentError("a category needs a non-empty name")
        object.__setattr__(self, "synsets", tuple(normalize_synset(s) for s in self.synsets))
        object.__setattr__(self, "labels", tuple(str(label) for label in self.labels))
        object.__setattr__(self, "objects", tuple(str(o) for o in self.objects))

    @property
    def needs_metadata(self) -> bool:
        """False when the category is its object list alone (no synsets, no labels)."""
        return not (self.objects and not self.synsets and not self.labels)

    def matches(self, labels: ObjectLabels) -> bool:
        """Whether an object belongs to this category (by synset or by label)."""
        if set(self.synsets) & set(labels.synsets):
            return True
        wanted = {_label_key(x) for x in (self.name, *self.labels)}
        return any(_label_key(x) in wanted for x in labels.labels)


#: The paper's five categories, in the paper's order.
PAPER_CATEGORIES = (
    CategorySpec("airplane", synsets=("02691156",)),
    CategorySpec("desk lamp", synsets=("03636649", "04380533"), labels=("DeskLamp",)),
    CategorySpec("bowl", synsets=("02880940",)),
    CategorySpec("soda can", synsets=("04255586", "02946921"), labels=("SodaCan",)),
    CategorySpec("pencil", synsets=("03908204",)),
)


@dataclass(frozen=True)
class CategoryAssignment:
    """Objects assigned to recipe categories.

    Attributes
    ----------
    label : dict[str, int]
        object id -> index of its category in the recipe's order.
    ambiguous : dict[str, tuple[str, ...]]
        Objects matching two or more categories (left out), with their names.
    unlabelled : tuple[str, ...]
        Objects with no metadata at all, sorted.
    """

    label: dict
    ambiguous: dict
    unlabelled: tuple


def _id_index(object_labels: dict) -> dict:
    """``{id without leading zeros: labels}``; the first id in sorted order wins."""
    index = {}
    for key in sorted(object_labels):
        index.setdefault(object_key(key), object_labels[key])
    return index


def _lookup(object_labels: dict, index: dict, object_id: str):
    """The metadata of ``object_id``, tolerating a dropped leading zero; or None."""
    found = object_labels.get(object_id)
    return found if found is not None else index.get(object_key(object_id))


def resolve_categories(specs, object_labels: dict, object_ids) -> CategoryAssignment:
    """Assign objects to categories.

    Parameters
    ----------
    specs : sequence of CategorySpec
        The recipe's categories, in label order.
    object_labels : dict[str, ObjectLabels]
        From :func:`read_object_labels`.
    object_ids : iterable of str
        The objects to assign (the scanned Jacquard object ids).

    Returns
    -------
    CategoryAssignment
        An object named in a spec's ``objects`` gets that spec's index. Any
        other object matching exactly one spec by metadata gets its index; one
        matching several is ambiguous; one without metadata is unlabelled; the
        rest (metadata, no match) appear nowhere.
    """
    specs = tuple(specs)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ArgumentError(f"category names repeat: {names}")
    index = _id_index(object_labels)
    listed = {}
    for i, spec in enumerate(specs):
        for object_id in spec.objects:
            if listed.setdefault(object_key(object_id), i) != i:
                raise ArgumentError(f"object {object_id} is listed in two categories")
    label, ambiguous, unlabelled = {}, {}, []
    for object_id in sorted(set(object_ids)):
        if object_key(object_id) in listed:  # named by id: the recipe's word beats metadata
            label[object_id] = listed[object_key(object_id)]
            continue
        labels = _lookup(object_labels, index, object_id)
        if labels is None:
            unlabelled.append(object_id)
            continue
        hits = [i for i, spec in enumerate(specs) if spec.matches(labels)]
        if len(hits) == 1:
            label[object_id] = hits[0]
        elif hits:
            ambiguous[object_id] = tuple(specs[i].name for i in hits)
    return CategoryAssignment(label=label, ambiguous=ambiguous, unlabelled=tuple(unlabelled))


def top_categories(n: int, object_labels: dict, scene_counts: dict) -> list[CategorySpec]:
    """The ``n`` categories holding the most scenes.

    An object's category is its first (most specific) WordNet synset; an
    object without a synset falls back to its first label (plain CSV). A
    synset category is named after its most frequent first lemma (ties by
    name), or the offset itself when no lemma is known.

    Parameters
    ----------
    n : int
        How many categories.
    object_labels : dict[str, ObjectLabels]
        From :func:`read_object_labels`.
    scene_counts : dict[str, int]
        object id -> number of scenes (objects without metadata are ignored).

    Returns
    -------
    list[CategorySpec]
        Most scenes first, ties broken by name. Fewer than ``n`` when fewer exist.
    """
    scenes: Counter = Counter()
    lemma_votes: dict[str, Counter] = defaultdict(Counter)
    spellings: dict[str, set] = defaultdict(set)
    index = _id_index(object_labels)
    for object_id, count in scene_counts.items():
        labels = _lookup(object_labels, index, object_id)
        if labels is None or count <= 0:
            continue
        if labels.synsets:
            key = ("synset", labels.synsets[0])
            first = (labels.lemmas or labels.labels or ("",))[0]
            if first:
                lemma_votes[key[1]][first.strip()] += count
        elif labels.labels:
            key = ("label", _label_key(labels.labels[0]))
            spellings[key[1]].add(labels.labels[0])
        else:
            continue
        scenes[key] += count

    specs = []
    for (kind, value), count in scenes.items():
        if kind == "synset":
            votes = lemma_votes.get(value)
            name = min(votes, key=lambda lemma: (-votes[lemma], lemma)) if votes else value
            specs.append((count, CategorySpec(name, synsets=(value,))))
        else:
            spelling = min(spellings[value])
            specs.append((count, CategorySpec(spelling, labels=(spelling,))))
    # Two synsets sharing a lemma (or a lemma equal to a label) would give two
    # categories one name: tell them apart by synset, or as the label.
    name_count = Counter(spec.name for _, spec in specs)
    specs = [
        (
            c,
            s
            if name_count[s.name] == 1
            else CategorySpec(
                f"{s.name} ({s.synsets[0] if s.synsets else 'label'})", s.synsets, s.labels
            ),
        )
        for c, s in specs
    ]
    specs.sort(key=lambda item: (-item[0], item[1].name))
    return [spec for _, spec in specs[:n]]
