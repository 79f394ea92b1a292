"""PyTorch datasets on a real build: items, augmentation checked against the pixels, workers, stream."""

import pickle
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from torch.utils.data import ConcatDataset, DataLoader, Subset  # noqa: E402

from jacquard_cl_gen import data  # noqa: E402
from jacquard_cl_gen.grasp import draw_maps, rectangles, transforms  # noqa: E402
from jacquard_cl_gen.torch_data import (
    GraspDataset,
    JointDataset,
    WorkerBatch,
    collate,
    continual_stream,  # noqa: E402
    joint_dataset,
)

DOCS = Path(__file__).resolve().parent.parent / "docs" / "loading.md"


@pytest.fixture(scope="module")
def h5(tiny_build) -> Path:
    return Path(tiny_build.h5_path)


def _inside_fraction(quality: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """Quality-map pixels on the object, and all quality-map pixels."""
    on = quality > 0.5
    return float((on & (mask > 127)).sum()), float(on.sum())


def test_item_fields_and_normalisation(h5):
    ds = GraspDataset(h5, "T4", "val")
    item = ds[1]
    size = ds.size
    assert set(item) == {"input", "maps", "label", "grasps", "sample_id", "index"}
    assert item["input"].shape == (4, size, size) and item["input"].dtype == torch.float32
    assert item["maps"].shape == (4, size, size) and item["maps"].dtype == torch.float32
    assert item["label"].dtype == torch.int64 and item["label"].ndim == 0
    assert item["grasps"].dtype == torch.float32 and item["grasps"].shape[1] == 5
    assert item["index"] == 1 and item["sample_id"] == ds.sample_ids[1]
    with data.load(h5, "T4", "val") as s:
        raw = s[1]
    np.testing.assert_allclose(
        item["input"][0].numpy(), np.clip(raw.depth - raw.depth.mean(), -1, 1), atol=1e-6
    )
    rgb = raw.image / 255.0
    np.testing.assert_allclose(
        item["input"][1:].permute(1, 2, 0).numpy(), rgb - rgb.mean(), atol=1e-6
    )
    expected = draw_maps(raw.grasps, size, ds.width_scale)
    for channel, field in enumerate(expected):
        np.testing.assert_array_equal(item["maps"][channel].numpy(), field)
    np.testing.assert_array_equal(item["grasps"].numpy(), raw.grasps)
    assert item["label"].item() == raw.label and ds.targets == s.labels.tolist()
    assert GraspDataset(h5, "T4", "val", depth_only=True)[0]["input"].shape == (1, size, size)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_rotation_equals_np_rot90_of_the_originals(h5, k):
    ds = GraspDataset(h5, "T2", "train", augment=True, rotations=(k,), zoom_range=(1.0, 1.0))
    plain = GraspDataset(h5, "T2", "train")
    for index in (0, 5):
        turned, original = ds.sample(index), plain.sample(index)
        np.testing.assert_array_equal(turned.image, np.rot90(original.image, k))
        np.testing.assert_array_equal(turned.mask, np.rot90(original.mask, k))
        item, base = ds[index], plain[index]
        np.testing.assert_array_equal(
            item["input"].numpy(), np.rot90(base["input"].numpy(), k, axes=(1, 2))
        )
        # the quality map drawn from the moved rectangles = the original quality map turned
        q_moved, q_turned = item["maps"][0].numpy(), np.rot90(base["maps"][0].numpy(), k)
        assert (q_moved != q_turned).sum() <= 0.02 * max(q_turned.sum(), 1)


def test_augmented_rectangles_stay_on_the_augmented_pixels(h5):
    """Rotation + zoom: the quality map drawn from the moved rectangles covers the moved mask as
    the original map covered the original mask; a wrong rectangle transform does not."""
    plain = GraspDataset(h5, "T0", "train")
    fractions = {"before": [0.0, 0.0], "after": [0.0, 0.0], "wrong": [0.0, 0.0]}
    for epoch in range(2):
        aug = GraspDataset(
            h5, "T0", "train", augment=True, rotations=(1, 2, 3), zoom_range=(0.6, 0.8)
        )
        aug.set_epoch(epoch)
        for index in range(len(plain)):
            k, zoom = aug.augmentation(index)
            original, moved = plain.sample(index), aug.sample(index)
            for key, (q, m) in {
                "before": (draw_maps(original.grasps, plain.size).quality, original.mask),
                "after": (draw_maps(moved.grasps, aug.size).quality, moved.mask),
                # rectangles turned one quarter more than the pixels
                "wrong": (
                    draw_maps(
                        data.transform_sample(original, rotation=k + 1, zoom=zoom).grasps, aug.size
                    ).quality,
                    moved.mask,
                ),
            }.items():
                on, total = _inside_fraction(q, m)
                fractions[key][0] += on
                fractions[key][1] += total
    before, after, wrong = (
        fractions[key][0] / fractions[key][1] for key in ("before", "after", "wrong")
    )
    assert before > 0.5, "grasps of the build should lie on their objects"
    assert abs(after - before) < 0.05
    assert wrong < before - 0.1


def test_moved_rectangles_draw_the_moved_quality_map(h5):
    """The map drawn from the moved rectangles = the original map moved by the pixel operations
    (up to rasterisation at the boundary; checked at 256 px where regions are a few pixels wide)."""
    plain = GraspDataset(h5, "T3", "train", size=256)
    aug = GraspDataset(
        h5, "T3", "train", size=256, augment=True, rotations=(0, 1, 2, 3), zoom_range=(0.6, 0.8)
    )
    intersection = union = 0.0
    shifts = []
    for index in range(len(plain)):
        k, zoom = aug.augmentation(index)
        drawn = draw_maps(aug.sample(index).grasps, aug.size).quality > 0.5
        original = draw_maps(plain.sample(index).grasps, plain.size).quality
        moved = transforms.zoom_image(transforms.rot90_image(original, k), zoom) > 0.5
        intersection += float((drawn & moved).sum())
        union += float((drawn | moved).sum())
        rows_d, cols_d = np.nonzero(drawn)
        rows_m, cols_m = np.nonzero(moved)
        shifts.append([cols_d.mean() - cols_m.mean(), rows_d.mean() - rows_m.mean()])
    assert intersection / union > 0.85
    assert np.all(np.abs(np.mean(shifts, axis=0)) < 0.2)  # no systematic offset (e.g. half a pixel)


def test_four_quarter_turns_give_back_the_sample(h5):
    plain = GraspDataset(h5, "T6", "test")
    original = plain.sample(3)
    back = original._replace(grasps=original.grasps.astype(np.float64))  # exact chaining
    for _ in range(4):
        back = data.transform_sample(back, rotation=1)
    back = back._replace(grasps=back.grasps.astype(np.float32))
    for name in ("image", "depth", "mask"):
        np.testing.assert_array_equal(getattr(back, name), getattr(original, name))
    np.testing.assert_array_equal(back.grasps[:, [0, 1, 3, 4]], original.grasps[:, [0, 1, 3, 4]])
    for channel, (a, b) in enumerate(
        zip(draw_maps(back.grasps, plain.size), draw_maps(original.grasps, plain.size))
    ):
        np.testing.assert_allclose(a, b, atol=1e-5, err_msg=f"map {channel}")


def test_determinism_by_seed_epoch_index(h5):
    first = GraspDataset(h5, "T3", "train", augment=True, seed=7)
    second = GraspDataset(h5, "T3", "train", augment=True, seed=7)
    for index in (0, 9, 19):
        a, b = first[index], second[index]
        assert torch.equal(a["input"], b["input"]) and torch.equal(a["maps"], b["maps"])
        assert torch.equal(a["grasps"], b["grasps"])
    params0 = [first.augmentation(i) for i in range(len(first))]
    first.set_epoch(1)
    params1 = [first.augmentation(i) for i in range(len(first))]
    assert params0 != params1
    changed = [i for i in range(len(first)) if params0[i] != params1[i]][0]
    second.set_epoch(0)
    assert not torch.equal(first[changed]["input"], second[changed]["input"])
    other_seed = GraspDataset(h5, "T3", "train", augment=True, seed=8)
    assert [other_seed.augmentation(i) for i in range(len(first))] != params0


def test_dataloader_workers_yield_the_same_samples(h5):
    ds = GraspDataset(h5, "T8", "train", augment=True, size=32, seed=3)
    ds.set_epoch(2)
    ds[0]  # the parent holds an open handle: workers must open their own
    ds_bytes = pickle.loads(pickle.dumps(ds))
    assert ds_bytes._split is None
    batches = {}
    for workers in (0, 2):
        loader = DataLoader(
            ds, batch_size=4, shuffle=False, num_workers=workers, collate_fn=collate
        )
        batches[workers] = list(loader)
    assert len(batches[0]) == len(batches[2]) == -(-len(ds) // 4)
    for b0, b2 in zip(batches[0], batches[2]):
        assert b0["sample_id"] == b2["sample_id"]
        assert torch.equal(b0["input"], b2["input"]) and torch.equal(b0["maps"], b2["maps"])
        assert torch.equal(b0["label"], b2["label"]) and torch.equal(b0["index"], b2["index"])
        assert all(torch.equal(g0, g2) for g0, g2 in zip(b0["grasps"], b2["grasps"]))
    assert batches[0][0]["input"].shape == (4, 4, 32, 32)
    assert batches[0][0]["maps"].shape == (4, 4, 32, 32)
    assert isinstance(batches[0][0]["grasps"], list) and ds.width_scale == pytest.approx(16.0)


def test_worker_batches_arrive_as_the_main_process_makes_them(h5):
    # a worker's batch crosses the queue with its small tensors by value (WorkerBatch): the main
    # process gets a plain dict and lists, tensors of the same dtype, shape and bytes, writable
    ds = GraspDataset(h5, "T6", "train", augment=True, size=40, cache=True).preload()
    ds.set_epoch(1)
    local = list(DataLoader(ds, batch_size=3, collate_fn=collate, num_workers=0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. torch's warning on a non-writable array
        remote = list(DataLoader(ds, batch_size=3, collate_fn=collate, num_workers=1))
    assert len(local) == len(remote) == -(-len(ds) // 3)
    for a, b in zip(local, remote):
        assert type(a) is dict and type(b) is dict and list(a) == list(b)
        assert type(b["grasps"]) is list and b["sample_id"] == a["sample_id"]
        for key in ("input", "maps", "label", "index"):
            assert b[key].dtype == a[key].dtype and b[key].shape == a[key].shape
            assert b[key].numpy().tobytes() == a[key].numpy().tobytes(), key
        for ga, gb in zip(a["grasps"], b["grasps"]):
            assert type(gb) is torch.Tensor and gb.dtype == ga.dtype and gb.stride() == ga.stride()
            assert gb.numpy().tobytes() == ga.numpy().tobytes() and gb.numpy().flags.writeable


@pytest.mark.parametrize("protocol", [4, 5])
def test_worker_batch_sends_small_tensors_by_value(protocol):
    batch = WorkerBatch(
        input=torch.zeros(2, 4, 64, 64),
        label=torch.tensor([3, 1]),
        grasps=[torch.ones(5, 5), torch.arange(10.0).reshape(2, 5)],
        half=torch.ones(3, dtype=torch.bfloat16),
        view=torch.arange(10.0).reshape(2, 5)[:, ::2],
        sparse=torch.eye(2).to_sparse(),
        sample_id=["a/1", "b/2"],
    )
    kinds = {key: kind for key, kind, _ in batch.__reduce__()[1][0]}
    assert kinds == {
        "input": None,
        "label": "tensor",
        "grasps": "tensors",
        "half": None,
        "view": None,
        "sparse": None,
        "sample_id": None,
    }
    back = pickle.loads(pickle.dumps(batch, protocol=protocol))
    assert type(back) is dict and list(back) == list(batch) and type(back["grasps"]) is list
    for key in ("input", "label", "half", "view"):
        assert back[key].dtype == batch[key].dtype and torch.equal(back[key], batch[key])
        assert back[key].stride() == batch[key].stride()
    assert all(
        torch.equal(x, y) and x.stride() == y.stride()
        for x, y in zip(back["grasps"], batch["grasps"])
    )
    assert back["sample_id"] == ["a/1", "b/2"] and torch.equal(
        back["sparse"].to_dense(), torch.eye(2)
    )
    assert type(collate([{"label": 1, "grasps": torch.ones(1, 5)}])) is dict  # outside a worker


def test_resized_dataset_scales_grasps(h5):
    small = GraspDataset(h5, "T9", "val", size=32)
    with data.load(h5, "T9", "val") as s:
        factor = 32 / s.image_size
        np.testing.assert_allclose(
            small[4]["grasps"].numpy(), rectangles.scale(s.grasps(4), factor), rtol=1e-6
        )
        assert small[4]["maps"].shape == (4, 32, 32) and small.width_scale == pytest.approx(
            s.width_scale * factor
        )


def test_continual_stream_orders_and_task_labels(h5):
    order = data.orders(h5)[1]
    stream = continual_stream(h5, 1, size=32)
    assert [t.task_id for t in stream] == order
    for position, task in enumerate(stream):
        assert task.position == position
        assert task.train.augment and not task.val.augment and not task.test.augment
        assert task.train.task == task.task_id and task.test.split == "test"
        assert task.train.targets_task_labels == [position] * len(task.train)
        assert len(task.train.targets) == len(task.train)
    explicit = continual_stream(h5, ["T5", "T1"], augment=False)
    assert [t.task_id for t in explicit] == ["T5", "T1"] and not explicit[0].train.augment
    with pytest.raises(data.LoadError, match=r"valid orders: 0\.\."):
        continual_stream(h5, 99)
    with pytest.raises(data.LoadError, match="unknown task 'T10'"):
        continual_stream(h5, ["T0", "T10"])
    with pytest.raises(data.LoadError, match="order must be an order index or a list"):
        continual_stream(h5, "T5")


def test_joint_dataset_and_avalanche_fields_through_wrappers(h5):
    joint = joint_dataset(h5, "val", size=32)
    assert isinstance(joint, JointDataset) and len(joint) == 10 * len(joint.datasets[0])
    assert joint.targets_task_labels[: len(joint.datasets[0])] == [0] * len(joint.datasets[0])
    assert joint.targets_task_labels[-1] == 9
    assert joint[len(joint.datasets[0])]["sample_id"] == joint.datasets[1].sample_ids[0]
    # what Avalanche reads through Subset / ConcatDataset: the leaves' fields
    sub = Subset(joint.datasets[2], [1, 3])
    assert [sub.dataset.targets[i] for i in sub.indices] == [
        joint.datasets[2].targets[i] for i in (1, 3)
    ]
    assert isinstance(ConcatDataset(joint.datasets[:2]).datasets[1].targets_task_labels, list)


def test_docs_torch_snippets_run(h5):
    text = DOCS.read_text()
    snippets = [
        c
        for c in re.findall(r"<!-- tested -->\s*```python\n(.*?)```", text, flags=re.S)
        if "import torch" in c
    ]
    assert snippets, "docs/loading.md has no tested PyTorch block"
    for code in snippets:
        assert 'build = "out/jacquard-cl.h5"' in code
        exec(
            compile(
                code.replace('build = "out/jacquard-cl.h5"', f"build = {str(h5)!r}"),
                str(DOCS),
                "exec",
            ),
            {},
        )


def _assert_items_identical(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if torch.is_tensor(a[key]):
            assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape, key
            assert a[key].stride() == b[key].stride(), key
            assert a[key].numpy().tobytes() == b[key].numpy().tobytes(), key
        else:
            assert a[key] == b[key], key


@pytest.mark.parametrize(
    "split, augment, size", [("train", True, None), ("train", True, 32), ("val", False, None)]
)
def test_cached_items_are_byte_identical(h5, split, augment, size):
    plain = GraspDataset(h5, "T3", split, augment=augment, size=size)
    cached = GraspDataset(h5, "T3", split, augment=augment, size=size, cache=True)
    for epoch in range(2):
        plain.set_epoch(epoch)
        cached.set_epoch(epoch)
        for i in list(range(len(plain))) + [-1]:
            _assert_items_identical(plain[i], cached[i])
    assert len(cached._cache) == len(cached)
    # what a caller does to an item (or a sample) cannot reach the cache
    item = cached[0]
    item["input"].add_(1.0)
    cached.sample(0, mask=False).image[:] = 0
    plain.set_epoch(1)
    _assert_items_identical(plain[0], cached[0])
    for s_plain, s_cached in zip(plain.sample(2), cached.sample(2)):  # mask=True reads the file
        if isinstance(s_plain, np.ndarray):
            assert np.array_equal(s_plain, s_cached)


def test_preloaded_cache_serves_dataloader_workers(h5):
    cached = GraspDataset(h5, "T1", "train", augment=True, cache=True).preload()
    cached.close()  # the file is not needed any more: workers read the forked cache
    plain = GraspDataset(h5, "T1", "train", augment=True)
    for workers in (0, 2):
        a = list(DataLoader(plain, batch_size=4, collate_fn=collate, num_workers=workers))
        b = list(DataLoader(cached, batch_size=4, collate_fn=collate, num_workers=workers))
        for x, y in zip(a, b):
            assert torch.equal(x["input"], y["input"]) and torch.equal(x["maps"], y["maps"])
    assert pickle.loads(pickle.dumps(cached))._cache.keys() == cached._cache.keys()


@pytest.mark.parametrize("cache, depth_only", [(False, False), (True, False), (False, True)])
def test_batch_fetch_equals_items_and_collates_without_copy(h5, cache, depth_only):
    ds = GraspDataset(h5, "T2", "train", augment=True, cache=cache, depth_only=depth_only)
    ds.set_epoch(1)
    indices = [3, 0, -1, 3, 5]
    items = ds.__getitems__(indices)
    for item, index in zip(items, indices):
        _assert_items_identical(item, ds[index])
    batch = collate(items)
    assert batch["input"].data_ptr() == items[0]["input"].data_ptr()  # the items' own memory
    assert batch["maps"].data_ptr() == items[0]["maps"].data_ptr()
    expected = collate([ds[i] for i in indices])  # stacked copies
    assert expected["input"].data_ptr() != ds[indices[0]]["input"].data_ptr()
    for key in ("input", "maps", "label", "index"):
        assert batch[key].shape == expected[key].shape and torch.equal(batch[key], expected[key]), (
            key
        )
    # views that do not tile their base in order are stacked as before
    backwards = collate(items[::-1])
    assert torch.equal(backwards["maps"], expected["maps"].flip(0))
    assert torch.equal(collate(items[1:3])["input"], expected["input"][1:3])


def test_dataloader_batches_equal_item_by_item_batches(h5):
    # the DataLoader fetches through __getitems__ (also through Subset); workers 0 and 2
    ds = GraspDataset(h5, "T4", "train", augment=True, size=48, cache=True).preload()
    ds.set_epoch(3)
    subset = Subset(ds, [5, 1, 2, 7, 0])
    expected = collate([ds[i] for i in subset.indices])
    for workers in (0, 2):
        (batch,) = list(DataLoader(subset, batch_size=5, collate_fn=collate, num_workers=workers))
        for key in ("input", "maps", "label", "index"):
            assert torch.equal(batch[key], expected[key]), (workers, key)
        assert batch["sample_id"] == expected["sample_id"]


def test_joint_dataset_batches_across_tasks(h5):
    joint = joint_dataset(h5, "val", size=32)
    indices = [0, len(joint) - 1, joint.cumulative_sizes[0], 1, -2]
    items = joint.__getitems__(indices)
    for item, index in zip(items, indices):
        _assert_items_identical(item, joint[index])
    batch = collate(items)
    assert batch["input"].data_ptr() == items[0]["input"].data_ptr()
    with pytest.raises(IndexError):
        joint.__getitems__([len(joint)])
    # parts of other sizes: item by item, stacked
    mixed = JointDataset(
        [GraspDataset(h5, "T0", "val", size=32), GraspDataset(h5, "T1", "val", size=16)]
    )
    assert [i["input"].shape[-1] for i in mixed.__getitems__([0, len(mixed) - 1])] == [32, 16]


_FAULTS_CHILD = """
import resource, sys
import numpy as np
from jacquard_cl_gen.torch_data import retain_freed_memory
if sys.argv[1] == "retain":
    assert retain_freed_memory()
def batch():   # what one batch of 8 at 224 px allocates and fills: two 6.4 MB blocks
    a = np.empty((8, 4, 224, 224), np.float32); b = np.empty((8, 4, 224, 224), np.float32)
    a.fill(1.0); b.fill(2.0)
    return a, b
for _ in range(3):
    batch()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    batch()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 20)
"""


def test_retain_freed_memory_lets_batches_reuse_their_pages():
    """With glibc's defaults every batch-sized block faults in fresh pages; after
    retain_freed_memory() the next batches reuse the freed ones (measured in subprocesses)."""
    import os
    import subprocess
    import sys

    try:
        glibc = os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc")
    except (AttributeError, ValueError, OSError):
        glibc = False
    if not glibc:
        from jacquard_cl_gen.torch_data import retain_freed_memory

        assert retain_freed_memory() is False
        pytest.skip("glibc only")
    faults = {
        mode: float(
            subprocess.run(
                [sys.executable, "-c", _FAULTS_CHILD, mode],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
        )
        for mode in ("default", "retain")
    }
    pages = 2 * 8 * 4 * 224 * 224 * 4 / 4096
    assert faults["default"] > pages / 10  # fresh pages for much of every batch
    assert faults["retain"] < pages / 50  # the freed ones reused


def test_trainer_subsets_forward_the_batch_fetch(h5):
    from jacquard_cl_gen.train.source import SubsetDataset

    ds = GraspDataset(h5, "T4", "train", augment=True, size=48)
    subset = SubsetDataset(ds, [4, 0, 2])
    items = subset.__getitems__([2, 0])
    for item, n in zip(items, [2, 0]):
        _assert_items_identical(item, ds[subset.indices[n]])
    assert items[0]["maps"]._base is items[1]["maps"]._base  # one batch tensor, drawn at once
    plain = SubsetDataset(list(range(10)), [3, 5])  # a dataset without a batch fetch
    assert plain.__getitems__([1, 0]) == [5, 3]


@pytest.mark.parametrize(
    "cache, size, augment",
    [(False, None, True), (True, None, True), (True, 48, True), (False, 40, False)],
)
def test_items_are_made_from_the_public_sample(h5, cache, size, augment):
    # items move the pixels into per-thread scratch buffers; the values are those of sample()
    ds = GraspDataset(h5, "T3", "train", augment=augment, size=size, cache=cache)
    for epoch in (0, 1):
        ds.set_epoch(epoch)
        for index in range(4):
            item, sample = ds[index], ds.sample(index, mask=False)
            expected = data.network_input(sample.image, sample.depth)
            assert item["input"].numpy().tobytes() == expected.tobytes()
            assert item["grasps"].numpy().tobytes() == sample.grasps.tobytes()
            assert item["label"].item() == sample.label and item["sample_id"] == sample.sample_id


def test_items_made_in_threads_at_once_equal_items_made_in_turn(h5):
    from concurrent.futures import ThreadPoolExecutor

    ds = GraspDataset(h5, "T6", "train", augment=True, cache=True).preload()
    ds.set_epoch(2)
    indices = list(range(len(ds))) * 3
    expected = [ds[i] for i in indices]
    with ThreadPoolExecutor(2) as pool:
        got = list(pool.map(ds.__getitem__, indices))
        batches = list(
            pool.map(ds.__getitems__, [indices[i : i + 4] for i in range(0, len(indices), 4)])
        )
    for item, want in zip(got + [x for batch in batches for x in batch], expected + expected):
        _assert_items_identical(item, want)


def test_the_old_import_path_still_works_and_warns():
    # a fresh interpreter: the warning is given when the old module is first imported
    code = (
        "import warnings\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    from jacquard_cl_gen.torch import GraspDataset, collate, continual_stream\n"
        "import jacquard_cl_gen.torch_data as new\n"
        "assert (GraspDataset, collate, continual_stream) == "
        "(new.GraspDataset, new.collate, new.continual_stream)\n"
        "for w in caught:\n"
        "    print(w.category.__name__, w.filename.rsplit('/', 1)[-1], w.message)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1, out.stdout
    # FutureWarning (shown by default, unlike DeprecationWarning), blamed on the importing line
    assert lines[0].startswith("FutureWarning <string> the module jacquard_cl_gen.torch is ")
    assert "jacquard_cl_gen.torch_data" in lines[0]
    # and a default interpreter shows it
    shown = subprocess.run(
        [sys.executable, "-c", "import jacquard_cl_gen.torch"], capture_output=True, text=True
    )
    assert shown.returncode == 0 and "FutureWarning" in shown.stderr, shown.stderr


def test_a_size_below_one_is_an_argument_error(h5):
    from jacquard_cl_gen.errors import ArgumentError

    with pytest.raises(ArgumentError, match="size must be positive, got 0"):
        GraspDataset(h5, "T0", "train", size=0)
    with pytest.raises(ValueError):  # what it raised before: callers catching it still do
        GraspDataset(h5, "T0", "train", size=-4)
