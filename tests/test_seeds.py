"""Every seed derivation pinned: these values were computed from the code before the derivations
moved into :mod:`jacquard_cl_gen.seeds`, and a published manifest depends on them not changing."""

from jacquard_cl_gen.builder.select import hash_order
from jacquard_cl_gen.items import augmentation
from jacquard_cl_gen.recipe import default_task_seed
from jacquard_cl_gen.render import task_rng
from jacquard_cl_gen.sample.catalog import derived_seed
from jacquard_cl_gen.train.config import derive_seed


def test_hash_order_is_pinned():
    assert hash_order(0, ["a", "b", "c", "d"]) == ["d", "a", "c", "b"]
    assert hash_order("s", [3, 1, 2]) == [1, 2, 3]
    assert hash_order(5, ["T0", "T1", "T2", "T3", "T4"]) == ["T2", "T1", "T3", "T0", "T4"]


def test_task_seed_is_pinned():
    assert default_task_seed("T0") == 299237777
    assert default_task_seed("T9") == 3226865177
    assert default_task_seed("é") == 3722942418  # UTF-8 bytes of the id


def test_task_rng_is_pinned():
    assert int(task_rng(7, "abc/0").integers(1000)) == 342
    assert int(task_rng(7, "abc/1").integers(1 << 30)) == 569943581
    assert task_rng(123456789, "0a1b/2").integers(1 << 62, size=3).tolist() == [
        1775337757784150049,
        2171053894128450114,
        3861358435879561117,
    ]


def test_augmentation_is_pinned():
    assert augmentation(0, 1, "x/0") == (0, 0.7303176219749392)
    assert augmentation(5, 3, "abc/7", rotations=(0, 2), zoom_range=(0.5, 1.0)) == (
        2,
        0.6935307256986584,
    )


def test_sample_seed_is_pinned():
    assert derived_seed(0, "scene", 3) == 11977966936502614560
    assert derived_seed("x") == 4949498559009812781


def test_train_seed_is_pinned():
    assert derive_seed("finetune", 0, 1) == 637474453413655504
    assert derive_seed(0, "init") == 6330864514314334385
