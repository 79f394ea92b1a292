"""The build file read in one place: every reader refuses a damaged or tricked build in one line.

Each damage is made with h5py on a copy of the tiny build (external raw storage, a virtual
dataset and links through h5py's own API); the readers (``load``, ``tasks``, ``GraspDataset``,
``score_predictions``, the trainer's ``BuildSource``) must raise :class:`LoadError`, one line
naming the dataset, never IndexError / KeyError / UnicodeDecodeError or wrong data.
"""

import json
import os
import re

import h5py
import numpy as np
import pytest

from tests.support.damage import copy_build, replace_everywhere, write_in_place
from jacquard_cl_gen import buildfile, data
from jacquard_cl_gen.builder import store
from jacquard_cl_gen.data import LoadError


def _offsets_decreasing(h5, folder):
    def swap(o):
        o[1], o[2] = o[2], o[1]
        return o

    write_in_place(h5, "tasks/T0/test/grasp_offsets", swap)


def _offsets_out_of_range(h5, folder):
    write_in_place(h5, "tasks/T0/test/grasp_offsets", lambda o: o + np.arange(len(o)) * 3)


def _image_size_disagrees(h5, folder):
    h5.attrs["image_size"] = np.int64(32)


def _image_size_string(h5, folder):
    h5.attrs["image_size"] = "64"


def _rgb_float64(h5, folder):
    rgb = h5["tasks/T4/test/rgb"][()]
    del h5["tasks/T4/test/rgb"]
    h5["tasks/T4/test"].create_dataset("rgb", data=rgb.astype(np.float64) * 1.76)


def _label(value):
    def change(h5, folder):
        write_in_place(h5, "tasks/T0/test/label", lambda v: np.concatenate([[value], v[1:]]))

    return change


def _order_minus_one(h5, folder):
    orders = json.loads(h5.attrs["orders"])
    orders[0][0] = -1
    h5.attrs["orders"] = json.dumps(orders)


def _unallocated(h5, folder):
    shape = h5["tasks/T3/test/rgb"].shape
    del h5["tasks/T3/test/rgb"]
    h5["tasks/T3/test"].create_dataset("rgb", shape=shape, dtype=np.uint8, chunks=(1,) + shape[1:])


def _ascii_sample_ids(h5, folder):
    """A non-ASCII object id, stored with the ASCII character set (h5py then fails to decode it)."""
    ids = [bytes(v).decode() for v in h5["tasks/T0/test/sample_id"][()]]
    ids[0] = "objé" + ids[0][4:]
    encoded = store.encode_strings(ids)

    def make(group, name):
        kind = h5py.h5t.C_S1.copy()
        kind.set_size(encoded.dtype.itemsize)
        kind.set_strpad(h5py.h5t.STR_NULLPAD)
        kind.set_cset(h5py.h5t.CSET_ASCII)
        made = h5py.h5d.create(group.id, name.encode(), kind, h5py.h5s.create_simple(encoded.shape))
        made.write(h5py.h5s.ALL, h5py.h5s.ALL, encoded, mtype=kind)
        return h5py.Dataset(made)

    replace_everywhere(h5, "test", "sample_id", make)


def _external_labels(h5, folder):
    """Labels in ``labels.raw`` beside the file: HDF5 resolves the name from the current folder."""
    labels = h5["tasks/T0/test/label"][()]
    (folder / "labels.raw").write_bytes(labels.astype("<i8").tobytes())
    replace_everywhere(
        h5,
        "test",
        "label",
        lambda group, name: group.create_dataset(
            name, shape=labels.shape, dtype="<i8", external=[("labels.raw", 0, labels.nbytes)]
        ),
    )


def _virtual_rgb(h5, folder):
    rgb = h5["tasks/T5/test/rgb"][()]
    with h5py.File(folder / "pixels.hdf", "w") as other:
        other["rgb"] = rgb
    layout = h5py.VirtualLayout(shape=rgb.shape, dtype=rgb.dtype)
    layout[...] = h5py.VirtualSource("pixels.hdf", "rgb", shape=rgb.shape)
    del h5["tasks/T5/test/rgb"]
    h5["tasks/T5/test"].create_virtual_dataset("rgb", layout)


def _soft_link(h5, folder):
    del h5["tasks/T2/test/rgb"]
    h5["tasks/T2/test/rgb"] = h5py.SoftLink("/tasks/T1/test/rgb")


def _external_link(h5, folder):
    with h5py.File(folder / "pixels.hdf", "w") as other:
        other["rgb"] = h5["tasks/T2/test/rgb"][()]
    del h5["tasks/T2/test/rgb"]
    h5["tasks/T2/test/rgb"] = h5py.ExternalLink("pixels.hdf", "rgb")


#: name -> (damage, task whose test split it reaches, needle of the one-line error)
DAMAGES = {
    "offsets-decreasing": (
        _offsets_decreasing,
        "T0",
        "/tasks/T0/test/grasp_offsets must rise from 0",
    ),
    "offsets-out-of-range": (
        _offsets_out_of_range,
        "T0",
        "/tasks/T0/test/grasp_offsets must rise from 0",
    ),
    "image-size-disagrees": (
        _image_size_disagrees,
        "T0",
        "64, 64, 3), expected (n, 32, 32, 3)",  # the split read, or the first at info
    ),
    "image-size-string": (
        _image_size_string,
        "T0",
        "root attribute 'image_size' is '64', not an integer",
    ),
    "rgb-float64": (_rgb_float64, "T4", "/tasks/T4/test/rgb is float64, expected uint8"),
    "label-99": (_label(99), "T0", "/tasks/T0/test/label[0] is 99, not a class index"),
    "label-minus-1": (_label(-1), "T0", "/tasks/T0/test/label[0] is -1, not a class index"),
    "order-minus-1": (_order_minus_one, "T0", "order 0 must be distinct non-empty strings"),
    "unallocated": (_unallocated, "T3", "/tasks/T3/test/rgb has 0 of its 8 chunks stored"),
    "ascii-sample-id": (
        _ascii_sample_ids,
        "T0",
        "/tasks/T0/test/sample_id is not a fixed-length UTF-8",
    ),
    "external-storage": (
        _external_labels,
        "T0",
        "/tasks/T0/test/label has external raw storage (labels.raw)",
    ),
    "virtual-dataset": (_virtual_rgb, "T5", "/tasks/T5/test/rgb is a virtual dataset"),
    "soft-link": (_soft_link, "T2", "/tasks/T2/test/rgb is a soft link to /tasks/T1/test/rgb"),
    "external-link": (
        _external_link,
        "T2",
        "/tasks/T2/test/rgb is an external link to pixels.hdf:rgb",
    ),
}


def damaged_copy(tiny_build, tmp_path, name):
    h5 = copy_build(tiny_build, tmp_path, name)
    with h5py.File(h5, "a") as handle:
        DAMAGES[name][0](handle, h5.parent)
    return h5


def test_valid_build_opens_with_typed_info(tiny_build):
    info = data.info(tiny_build.h5_path.parent)
    assert isinstance(info, buildfile.BuildInfo)
    assert info.format == buildfile.FORMAT and info.format_version == 1
    assert info.image_size == 64 and info.width_scale == 32.0 and info.source_size == 1024
    assert info.task_ids == [f"T{i}" for i in range(10)] == data.tasks(tiny_build.h5_path)
    assert [list(o) for o in info.orders] == data.orders(tiny_build.h5_path)
    assert list(info.classes) == data.classes(tiny_build.h5_path) and len(info.classes) == 5
    with pytest.raises(AttributeError):
        info.image_size = 32  # frozen: one object, read once


@pytest.mark.parametrize("name", sorted(DAMAGES))
def test_load_refuses_damage_in_one_line(tiny_build, tmp_path, name, monkeypatch):
    h5 = damaged_copy(tiny_build, tmp_path, name)
    _, task, needle = DAMAGES[name]
    monkeypatch.chdir(tmp_path)  # another folder than the build's: external names resolve from here
    with pytest.raises(LoadError) as caught:
        with data.load(h5.parent, task, "test") as split:
            [split[n] for n in range(len(split))]
    message = str(caught.value)
    assert needle in message and str(h5) in message and "\n" not in message, message


@pytest.mark.parametrize(
    "name",
    [
        "image-size-disagrees",
        "label-99",
        "ascii-sample-id",
        "external-storage",
        "offsets-decreasing",
    ],
)
def test_every_reader_raises_load_error(tiny_build, tmp_path, name):
    pytest.importorskip("torch", reason="GraspDataset and the trainer need the [train] extra")
    from jacquard_cl_gen.score import score_predictions, write_predictions
    from jacquard_cl_gen.torch_data import GraspDataset
    from jacquard_cl_gen.train.config import TrainConfig
    from jacquard_cl_gen.train.source import BuildSource

    with data.load(tiny_build.h5_path, "T0", "test") as split:
        n, size = len(split), split.image_size
    maps = {m: np.zeros((n, size, size), np.float32) for m in ("quality", "cos", "sin", "width")}
    predictions = write_predictions(tmp_path / "p.h5", {"T0": maps})
    h5 = damaged_copy(tiny_build, tmp_path, name)
    needle = DAMAGES[name][2]
    with pytest.raises(
        LoadError, match="damaged or incomplete build|external raw storage"
    ) as caught:
        score_predictions(h5.parent, predictions)
    assert needle in str(caught.value)
    with pytest.raises(LoadError, match="damaged or incomplete build|external raw storage"):
        GraspDataset(h5, "T0", "test")[0]
    with pytest.raises(
        LoadError, match=re.escape(needle.split(" (")[0])
    ):  # the trainer: build, then a task
        BuildSource(h5, TrainConfig(method="finetune")).dataset("T0", "test")


def test_nan_depth_is_refused_when_read(tiny_build, tmp_path):
    pytest.importorskip("torch", reason="GraspDataset and the trainer need the [train] extra")
    h5 = copy_build(tiny_build, tmp_path)

    def nan_at_sample_1(depth):
        depth[1, 3, 4] = np.nan
        return depth

    with h5py.File(h5, "a") as handle:
        write_in_place(handle, "tasks/T0/test/depth", nan_at_sample_1)
    with data.load(h5, "T0", "test") as split:
        assert np.isfinite(split[0].depth).all()
        with pytest.raises(
            LoadError, match=r"/tasks/T0/test/depth\[1\] holds NaN or infinite values"
        ):
            split[1]
    from jacquard_cl_gen.torch_data import GraspDataset

    with pytest.raises(LoadError, match="holds NaN"):
        GraspDataset(h5, "T0", "test")[1]


def test_non_utf8_sample_ids_and_bad_json_are_load_errors(tiny_build, tmp_path):
    h5 = copy_build(tiny_build, tmp_path)
    with h5py.File(h5, "a") as handle:
        write_in_place(
            handle,
            "tasks/T0/test/sample_id",
            lambda v: np.array([b"\xff\xfe/1"] + list(v[1:]), dtype=v.dtype),
        )
    with pytest.raises(LoadError, match=r"/tasks/T0/test/sample_id is not UTF-8"):
        data.load(h5, "T0", "test")
    for attr, value, needle in (
        ("classes", "[" * 100000, "'classes' is not a JSON list"),
        ("orders", json.dumps({"a": 1}), "'orders' is not a JSON list"),
        ("classes", json.dumps(["a", "a"]), "must be distinct"),
    ):
        other = copy_build(tiny_build, tmp_path, f"b-{attr}-{len(value)}")
        with h5py.File(other, "a") as handle:
            handle.attrs[attr] = value
        with pytest.raises(LoadError, match=needle):
            data.tasks(other)


def test_writer_names_come_from_buildfile():
    assert store.FORMAT is buildfile.FORMAT and store.ARRAYS is buildfile.ARRAYS
    assert (
        store.ROOT_ATTRS is buildfile.ROOT_ATTRS and store.TASK_IDS_ATTR is buildfile.TASK_IDS_ATTR
    )
    assert os.path.basename(buildfile.__file__) == "buildfile.py"
