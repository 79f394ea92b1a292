"""Selection and splits: sha256 ordering, stratified largest-remainder counts, object grouping."""

import random
from fractions import Fraction

import pytest

from jacquard_cl_gen.errors import BuildError
from jacquard_cl_gen.recipe import SplitSpec
from jacquard_cl_gen.builder.select import (
    hash_order,
    make_splits,
    select_scenes,
    split_quotas,
    split_totals,
)

CLASSES = ("airplane", "desk lamp", "bowl", "soda can", "pencil")


def scenes(per_class=(150,) * 5, scenes_per_object=5):
    """``(sample_id, object_id, label)`` like Jacquard: objects of up to 5 scenes each."""
    rows = []
    for label, count in enumerate(per_class):
        for n in range(count):
            object_id = f"{label}obj{n // scenes_per_object:03d}"
            rows.append((f"{object_id}/{n % scenes_per_object}", object_id, label))
    return rows


def test_hash_order_is_fixed():
    # computed once from sha256("<seed>:<key>"); a change in the rule must show up here
    assert hash_order(0, ["a", "b", "c", "d"]) == ["d", "a", "c", "b"]
    ids = ["0a1b/0", "0a1b/1", "0a1b/2", "ff00/3", "ff00/4"]
    assert hash_order(3, ids) == ["0a1b/0", "0a1b/2", "ff00/4", "ff00/3", "0a1b/1"]
    assert hash_order(3, reversed(ids)) == hash_order(3, ids)
    assert hash_order(4, ids) != hash_order(3, ids)


def test_select_takes_the_first_in_hash_order_per_class():
    candidates = scenes((12, 9, 10, 11, 10))
    chosen = select_scenes(candidates, 8, 0, CLASSES)
    assert chosen == sorted(chosen) and len(chosen) == 40
    for label in range(5):
        ids = [s for s, _, lab in candidates if lab == label]
        assert sorted(s for s, _, lab in chosen if lab == label) == sorted(hash_order(0, ids)[:8])
    shuffled = list(candidates)
    random.Random(1).shuffle(shuffled)
    assert select_scenes(shuffled, 8, 0, CLASSES) == chosen
    assert select_scenes(candidates, 8, 1, CLASSES) != chosen


def test_select_errors():
    with pytest.raises(
        BuildError,
        match=r"^category 'pencil': found 37 scenes, "
        r"select.per_category asks for 150 \(per_category: \{at_most: 150\} or all takes",
    ):
        select_scenes(scenes((150, 150, 150, 150, 37)), 150, 0, CLASSES)
    with pytest.raises(BuildError, match="^category 'bowl': found no scenes$"):
        select_scenes(scenes((3, 3, 0, 3, 3)), None, 0, CLASSES, exactly=False)
    with pytest.raises(BuildError, match="label 7"):
        select_scenes([("a/0", "a", 7)], 1, 0, CLASSES)
    with pytest.raises(BuildError, match="listed twice"):
        select_scenes([("a/0", "a", 0), ("a/0", "a", 0)], 1, 0, CLASSES)


def test_split_quotas_are_largest_remainder_with_exact_margins():
    quotas = split_quotas({c: 150 for c in range(5)}, [416, 104, 130, 100])
    assert quotas == {
        0: [84, 20, 26, 20],
        1: [83, 21, 26, 20],
        2: [83, 21, 26, 20],
        3: [83, 21, 26, 20],
        4: [83, 21, 26, 20],
    }
    uneven = split_quotas({0: 7, 1: 13, 2: 20}, [24, 8, 8])
    assert [sum(q[i] for q in uneven.values()) for i in range(3)] == [24, 8, 8]
    assert {c: sum(q) for c, q in uneven.items()} == {0: 7, 1: 13, 2: 20}
    for c, n in {0: 7, 1: 13, 2: 20}.items():
        assert abs(uneven[c][0] - n * 24 / 40) < 1


def test_image_splits_meet_the_papers_counts():
    selected = scenes()
    splits = make_splits(selected, SplitSpec(416, 104, 130))
    assert {k: len(v) for k, v in splits.items()} == {"train": 416, "val": 104, "test": 130}
    everything = splits["train"] + splits["val"] + splits["test"]
    assert len(set(everything)) == 650
    labels = {s: lab for s, _, lab in selected}
    per_class = {
        k: sorted(sum(labels[s] == c for s in v) for c in range(5)) for k, v in splits.items()
    }
    assert per_class == {
        "train": [83, 83, 83, 83, 84],
        "val": [20, 21, 21, 21, 21],
        "test": [26, 26, 26, 26, 26],
    }
    assert all(v == sorted(v) for v in splits.values())


def test_splits_do_not_depend_on_input_order_but_on_the_seed():
    selected = scenes((10,) * 5)
    spec = SplitSpec(24, 8, 8)
    shuffled = list(selected)
    random.Random(2).shuffle(shuffled)
    assert make_splits(shuffled, spec) == make_splits(selected, spec)
    assert make_splits(selected, SplitSpec(24, 8, 8, seed=1)) != make_splits(selected, spec)
    # same split whatever group_by when every object has one scene
    single = scenes((10,) * 5, scenes_per_object=1)
    assert sum(map(len, make_splits(single, SplitSpec(24, 8, 8, group_by="object")).values())) == 40


def test_object_splits_never_split_an_object():
    selected = scenes((150, 148, 150, 147, 150))
    splits = make_splits(selected, SplitSpec(416, 104, 130, group_by="object"))
    owner = {}
    for name, ids in splits.items():
        for sample_id in ids:
            owner.setdefault(sample_id.split("/")[0], set()).add(name)
    assert all(len(names) == 1 for names in owner.values())
    sizes = {k: len(v) for k, v in splits.items()}
    # whole objects of up to 5 scenes; the misses of one class carry into the next class
    for name, target in (("train", 416), ("val", 104), ("test", 130)):
        assert abs(sizes[name] - target) <= 5
    assert sum(sizes.values()) <= 745
    labels = {s: lab for s, _, lab in selected}
    for name, target in (("train", 416), ("val", 104), ("test", 130)):
        for c in range(5):
            assert abs(sum(labels[s] == c for s in splits[name]) - target / 5) <= 2 * 5


def test_split_errors():
    with pytest.raises(
        BuildError, match=r"^splits: train \+ val \+ test = 50 exceeds the 40 scenes"
    ):
        make_splits(scenes((8,) * 5), SplitSpec(30, 10, 10))
    mixed = [("a/0", "a", 0), ("a/1", "a", 1), ("b/0", "b", 0), ("b/1", "b", 1)]
    with pytest.raises(BuildError, match="object 'a' has scenes of 2 categories"):
        make_splits(mixed, SplitSpec(2, 1, 1, group_by="object"))


def test_select_at_most_and_all_take_what_there_is():
    candidates = scenes((12, 9, 10, 11, 10))
    at_most = select_scenes(candidates, 10, 0, CLASSES, exactly=False)
    assert [sum(lab == c for _, _, lab in at_most) for c in range(5)] == [10, 9, 10, 10, 10]
    # the first 10 in hash order where there are more: the exact rule's choice
    exact = select_scenes(scenes((12, 10, 10, 11, 10)), 10, 0, CLASSES)
    assert [s for s in at_most if s[2] == 0] == [s for s in exact if s[2] == 0]
    assert select_scenes(candidates, None, 0, CLASSES, exactly=False) == sorted(candidates)


SHARES = SplitSpec(Fraction(3, 5), Fraction(1, 5), Fraction(1, 5))


@pytest.mark.parametrize(
    "spec, selected, totals",
    [
        (SHARES, 50, (30, 10, 10)),
        (SHARES, 48, (29, 10, 9)),  # 28.8, 9.6, 9.6: the two leftovers to train, then val
        (SHARES, 10, (6, 2, 2)),
        (SplitSpec(Fraction(1, 2), Fraction(1, 10), Fraction(1, 5)), 48, (24, 5, 10)),
        (SplitSpec(416, 104, 130), 750, (416, 104, 130)),  # counts stay counts
    ],
)
def test_split_totals_apportion_shares_by_largest_remainder(spec, selected, totals):
    assert spec.proportional == (totals != (416, 104, 130))
    assert split_totals(spec, selected) == totals


def test_shares_that_leave_train_or_test_empty_are_one_line():
    spec = SplitSpec(Fraction(1, 10), Fraction(1, 10), Fraction(4, 5))
    with pytest.raises(BuildError, match=r"^splits: train 0.1 of the 3 scenes selected is no"):
        split_totals(spec, 3)


def test_shares_split_a_short_class_stratified():
    rows = scenes((5,) * 4 + (3,), scenes_per_object=5)
    splits = make_splits(rows, SHARES)
    assert [len(splits[name]) for name in ("train", "val", "test")] == [14, 5, 4]
    short = {s for s, _, lab in rows if lab == 4}
    assert [len(short & set(splits[name])) for name in ("train", "val", "test")] == [2, 1, 0]


def test_the_selection_line_names_short_categories():
    from jacquard_cl_gen.builder.inputs import _selection_line
    from jacquard_cl_gen.recipe import SelectSpec

    chosen = select_scenes(scenes((5, 3, 5, 5, 1)), 5, 0, CLASSES, exactly=False)
    line = _selection_line(SelectSpec(5, 0, exactly=False), chosen, CLASSES)
    assert line == (
        "select: at most 5 scenes per category; fewer in 2 of 5 categories, all taken "
        "('desk lamp' 3, 'pencil' 1): 19 scenes in all"
    )
    line = _selection_line(SelectSpec(None, 0, exactly=False), chosen, CLASSES)
    assert (
        line == "select: every scene of each category: 19 (1 to 5 per category, fewest in 'pencil')"
    )
