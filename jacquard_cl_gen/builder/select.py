"""Choosing scenes per category and splitting them, by sha256 ordering (no library RNG).

Ordering candidates by ``sha256(f"{seed}:{key}")`` makes the choice the same on
every machine and numpy version, and independent of the order the scenes were
found in.
"""

from __future__ import annotations

import math
from collections import defaultdict
from fractions import Fraction

from jacquard_cl_gen.errors import BuildError
from jacquard_cl_gen.seeds import hash_order

SPLIT_NAMES = ("train", "val", "test")


def select_scenes(candidates, per_category, seed: int, class_names, exactly: bool = True) -> list:
    """Pick ``per_category`` scenes of every class.

    Parameters
    ----------
    candidates : iterable of (str, str, int)
        ``(sample_id, object_id, label)`` of every usable scene; label indexes ``class_names``.
    per_category : int or None
        Scenes to keep per class (``select.per_category``); ``None``: every scene.
    seed : int
        ``select.seed``: per class the first ``per_category`` scenes in :func:`hash_order` of the
        sample ids are kept.
    class_names : sequence of str
        Class names in label order (for messages, and the number of classes).
    exactly : bool
        A class with fewer than ``per_category`` scenes is an error; when false it gives all it
        has (``per_category: {at_most: N}`` and ``all``). A class with none is always an error.

    Returns
    -------
    list of (str, str, int)
        The selected ``(sample_id, object_id, label)``, sorted by sample id.

    Raises
    ------
    BuildError
        A class has fewer scenes than asked (or none), a label is out of range, a sample id
        repeats.
    """
    by_label = defaultdict(dict)
    seen = set()
    for sample_id, object_id, label in candidates:
        label = int(label)
        if not 0 <= label < len(class_names):
            raise BuildError(
                f"scene '{sample_id}': label {label} is not one of the "
                f"{len(class_names)} categories"
            )
        if sample_id in seen:
            raise BuildError(f"scene '{sample_id}' is listed twice")
        seen.add(sample_id)
        by_label[label][sample_id] = (sample_id, object_id, label)
    selected = []
    for label, name in enumerate(class_names):
        scenes = by_label.get(label, {})
        if exactly and len(scenes) < per_category:
            raise BuildError(
                f"category '{name}': found {len(scenes)} scenes, "
                f"select.per_category asks for {per_category} (per_category: "
                f"{{at_most: {per_category}}} or all takes what there is)"
            )
        if not scenes:
            raise BuildError(f"category '{name}': found no scenes")
        selected.extend(scenes[s] for s in hash_order(seed, scenes)[:per_category])
    return sorted(selected)


def split_quotas(class_counts: dict, totals) -> dict:
    """Stratified split sizes per class by largest remainder.

    Split by split, each split's total is shared among the classes in proportion to the scenes
    each class still has (integer floors, the leftover going to the largest remainders, ties to
    the lower label); the last split takes what remains. Row sums (per class) and column sums
    (per split) are therefore exact.

    Parameters
    ----------
    class_counts : dict[int, int]
        Scenes per label.
    totals : sequence of int
        Scenes per split; must sum to ``sum(class_counts.values())``.

    Returns
    -------
    dict[int, list[int]]
        Label → scenes per split, in the order of ``totals``.
    """
    labels = sorted(class_counts)
    remaining = {c: int(class_counts[c]) for c in labels}
    quotas = {c: [0] * len(totals) for c in labels}
    for split, total in enumerate(totals[:-1]):
        pool = sum(remaining.values())
        if pool == 0:
            break
        floors = {c: remaining[c] * total // pool for c in labels}
        remainders = {c: remaining[c] * total % pool for c in labels}
        leftover = total - sum(floors.values())
        for c in sorted(labels, key=lambda c: (-remainders[c], c))[:leftover]:
            floors[c] += 1
        for c in labels:
            quotas[c][split] = floors[c]
            remaining[c] -= floors[c]
    for c in labels:
        quotas[c][len(totals) - 1] = remaining[c]
    return quotas


def split_totals(spec, n_selected: int) -> tuple:
    """``(train, val, test)`` scene counts of ``spec`` for ``n_selected`` scenes.

    Counts are returned as given. Shares (``train: 0.6``) are apportioned by largest remainder:
    ``share x n_selected`` for train, val, test and what is left out, integer floors, one more
    for the largest remainders (ties to the earlier split), so the counts add up to
    ``n_selected`` with the left-out part. Exact rational arithmetic: the same counts anywhere.

    Raises
    ------
    BuildError
        Shares that leave train or test without a scene.
    """
    sizes = (spec.train, spec.val, spec.test)
    if not spec.proportional:
        return tuple(int(v) for v in sizes)
    shares = [Fraction(v) for v in sizes]
    shares.append(1 - sum(shares))
    exact = [share * n_selected for share in shares]
    counts = [math.floor(x) for x in exact]
    leftover = n_selected - sum(counts)
    for i in sorted(range(len(exact)), key=lambda i: (-(exact[i] - counts[i]), i))[:leftover]:
        counts[i] += 1
    for name, share, count in zip(SPLIT_NAMES, shares, counts):
        if count == 0 and name != "val":
            raise BuildError(
                f"splits: {name} {float(share)!r} of the {n_selected} scenes selected is no "
                "scene; a build needs a train and a test scene"
            )
    return tuple(counts[:3])


def make_splits(selected, spec) -> dict:
    """Split the selected scenes into train / val / test, stratified by class.

    Parameters
    ----------
    selected : iterable of (str, str, int)
        ``(sample_id, object_id, label)``, e.g. from :func:`select_scenes`.
    spec : SplitSpec
        ``train``, ``val``, ``test`` scene counts or shares (:func:`split_totals`);
        ``group_by`` ``"image"`` or ``"object"``; ``seed``. Scenes beyond ``train + val + test`` are left out of every split (the paper
        selects 750 scenes and splits 416 / 104 / 130).

    Returns
    -------
    dict[str, list[str]]
        ``{"train": [...], "val": [...], "test": [...]}``, sample ids sorted.

    Notes
    -----
    ``group_by: image`` meets every count exactly. ``group_by: object`` keeps every scene of an
    object in one split: objects of a class, largest first and then in :func:`hash_order`, go to
    the split furthest below its quota; what one class's whole objects miss is carried into the
    next class's quotas (label order), so the split totals come within about one object of the
    counts and each class stays within about two objects of its share.
    """
    selected = sorted(tuple(s) for s in selected)
    requested = list(split_totals(spec, len(selected)))
    if sum(requested) > len(selected):
        raise BuildError(
            f"splits: train + val + test = {sum(requested)} exceeds the "
            f"{len(selected)} scenes selected (or give shares: train: 0.6, val: 0.2, test: 0.2)"
        )
    if spec.group_by == "object":
        _check_objects(selected)
    totals = requested + [len(selected) - sum(requested)]  # the last column: left out
    by_label = defaultdict(list)
    for sample_id, object_id, label in selected:
        by_label[int(label)].append((sample_id, object_id))
    quotas = split_quotas({c: len(v) for c, v in by_label.items()}, totals)
    splits = {name: [] for name in SPLIT_NAMES}
    carry = [0] * len(totals)  # object mode: what earlier classes got too few (+) or many
    for label in sorted(by_label):
        scenes = by_label[label]
        if spec.group_by == "object":
            targets = [q + c for q, c in zip(quotas[label], carry)]
            parts = _by_object(scenes, targets, spec.seed)
            carry = [t - len(part) for t, part in zip(targets, parts)]
        else:
            parts = _by_image(scenes, quotas[label], spec.seed)
        for name, sample_ids in zip(SPLIT_NAMES, parts):
            splits[name].extend(sample_ids)
    return {name: sorted(ids) for name, ids in splits.items()}


def _by_image(scenes, quota, seed) -> list:
    order = hash_order(seed, [sample_id for sample_id, _ in scenes])
    bounds = [0]
    for count in quota:
        bounds.append(bounds[-1] + count)
    return [order[bounds[i] : bounds[i + 1]] for i in range(len(quota))]


def _by_object(scenes, quota, seed) -> list:
    members = defaultdict(list)
    for sample_id, object_id in scenes:
        members[object_id].append(sample_id)
    rank = {obj: i for i, obj in enumerate(hash_order(seed, members))}
    objects = sorted(members, key=lambda obj: (-len(members[obj]), rank[obj]))
    parts = [[] for _ in quota]
    real = len(quota) - 1  # the last part is "left out": filled last
    for obj in objects:
        size = len(members[obj])
        deficits = [quota[i] - len(parts[i]) for i in range(len(quota))]
        target = max(range(real), key=lambda i: (deficits[i], -i))
        if 2 * deficits[target] < size and deficits[real] > deficits[target]:
            target = real  # no split gets closer to its count with it
        parts[target].extend(members[obj])
    return parts


def _check_objects(selected) -> None:
    labels = defaultdict(set)
    for _, object_id, label in selected:
        labels[object_id].add(int(label))
    for object_id, found in sorted(labels.items()):
        if len(found) > 1:
            raise BuildError(
                f"object '{object_id}' has scenes of {len(found)} categories; "
                f"splits.group_by: object needs one category per object"
            )
