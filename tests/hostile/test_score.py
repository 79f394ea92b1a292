"""Scoring and predicting on hostile files (issue 25): 10-GA that repeated rows cannot game, arrays
checked against the build before they are read, no pickle, damaged files and weights in one line,
sample ids as str both ways (issue 22). Through the CLI in subprocesses under memory and time limits."""

import json
import os
import subprocess
import sys
import time
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest

from jacquard_cl_gen import data
from jacquard_cl_gen.errors import JclError, PredictionError
from jacquard_cl_gen.grasp import draw_maps
from jacquard_cl_gen.score import score_predictions, write_predictions

from tests.support.limited_cli import (
    assert_one_line,
    deflate_bomb,
    flipped_copies,
    npy_header,  # noqa: E402
    run_jcl,
    write_raw_zip,
)

MEMORY = 3 << 30  # address space of each scoring subprocess: a runaway allocation fails fast
TORCH_MEMORY = 6 << 30  # predict imports torch (~2 GB virtual)
TIMEOUT = 120
ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
MAPS = ("quality", "cos", "sin", "width")


def jcl(*args, memory=MEMORY):
    return run_jcl(args, memory=memory, timeout=TIMEOUT, cwd=ROOT, env=ENV)


@pytest.fixture(scope="module")
def build(tiny_build):
    return Path(tiny_build.h5_path)


@pytest.fixture(scope="module")
def truth(build):
    result = {}
    for task in data.tasks(build):
        with data.load(build, task, "test") as split:
            result[task] = {
                "rows": split.all_grasps(),
                "ids": list(split.sample_ids),
                "n": len(split),
                "size": split.image_size,
                "width_scale": split.width_scale,
            }
    return result


def perfect_maps(truth, task):
    t = truth[task]
    maps = [draw_maps(rows, t["size"], t["width_scale"]) for rows in t["rows"]]
    return {name: np.stack([m[i] for m in maps]) for i, name in enumerate(MAPS)}


# --- 10-GA: ten copies of one correct rectangle are one grasp -------------------------------------


def test_repeated_ground_truth_rows_score_one_tenth_through_the_cli(build, truth, tmp_path):
    repeated = {
        t: {"grasps": [np.repeat(rows[:1], 10, axis=0) for rows in truth[t]["rows"]]} for t in truth
    }
    path = write_predictions(tmp_path / "repeat.h5", repeated)
    out = tmp_path / "scores.json"
    proc = jcl("score", build, path, "-o", out)
    assert proc.returncode == 0, proc.stderr
    for task, row in json.loads(out.read_text())["tasks"].items():
        # the first copy is a hit (a ground-truth rectangle), the nine others repeat it
        assert (row["one_grasp"], row["ten_grasp"], row["ten_grasp_any"]) == (1.0, 0.1, 1.0), task
    # perfect maps, decoded, still score what docs/metrics.md says (25.0 % on the tiny build)
    maps = write_predictions(tmp_path / "maps.h5", {t: perfect_maps(truth, t) for t in truth})
    scores = score_predictions(build, maps)["tasks"]
    assert (
        sum(r["ten_grasp"] * r["n"] for r in scores.values()) / sum(r["n"] for r in scores.values())
        > 0.1
    )


def test_ground_truth_rows_count_once_per_position(build, truth, tmp_path):
    """Ground-truth rows as predictions: several jaw sizes of one position are one grasp."""
    from jacquard_cl_gen.grasp.metric import different_grasps, grasp_separation, image_successes

    task = data.tasks(build)[0]
    rows = [r[:10] for r in truth[task]["rows"]]
    path = write_predictions(tmp_path / "gt.npz", {task: {"grasps": rows}})
    got = score_predictions(build, path)["tasks"][task]["ten_grasp"]
    size = truth[task]["size"]
    different = different_grasps(rows, size, k=10)
    assert got == sum(int(d.sum()) for d in different) / (
        10 * len(rows)
    )  # every ground truth row is a hit
    assert all(s.all() for s in image_successes(rows, truth[task]["rows"], k=10))
    assert grasp_separation(size) == 3.0


# --- arrays are checked against the build before they are read ------------------------------------


def test_a_huge_declared_hdf5_map_is_refused_before_any_allocation(build, truth, tmp_path):
    task = data.tasks(build)[0]
    n, size = truth[task]["n"], truth[task]["size"]
    path = tmp_path / "huge.h5"
    with h5py.File(path, "w") as handle:  # 4e6 x 64 x 64 float32 = 61 GiB declared, nothing stored
        handle.create_dataset(
            f"tasks/{task}/quality",
            shape=(4_000_000, size, size),
            dtype="f4",
            chunks=(1, size, size),
            compression="gzip",
        )
        for name in MAPS[1:]:
            handle.create_dataset(f"tasks/{task}/{name}", data=np.zeros((n, size, size), "f4"))
    assert path.stat().st_size < 1 << 20
    start = time.monotonic()
    line = assert_one_line(
        jcl("score", build, path),
        f"tasks/{task}/quality",
        "(4000000, 64, 64)",
        f"expected ({n}, {size}, {size})",
    )
    assert time.monotonic() - start < TIMEOUT and "\n" not in line


def test_an_npz_zip_bomb_is_refused_before_it_is_inflated(build, truth, tmp_path):
    task = data.tasks(build)[0]
    # 3.5 GiB of zeros in a 3.5 MB file, more than the subprocess may allocate
    raw, inflated = deflate_bomb(npy_header((14336, 256, 256), "<f4"), 3584)
    assert len(raw) < 4 << 20 and inflated > MEMORY
    path = tmp_path / "bomb.npz"
    # a wrong CRC too: anything that inflated the member would notice only at its end
    write_raw_zip(path, [(f"tasks/{task}/quality.npy", raw, inflated, 0)])
    assert_one_line(jcl("score", build, path), f"tasks/{task}/quality", "(14336, 256, 256)")
    # the same bomb as a root attribute: refused by its header as well
    write_raw_zip(
        path,
        [
            ("order.npy", raw, inflated, 0),
            (f"tasks/{task}/grasps.npy", *_npy_member(np.zeros((0, 5)))),
        ],
    )
    assert_one_line(jcl("score", build, path), "order", "too large")


def _npy_member(array):
    import io

    stream = io.BytesIO()
    np.lib.format.write_array(stream, array, allow_pickle=False)
    payload = stream.getvalue()
    compressor = zlib.compressobj(6, zlib.DEFLATED, -15)
    return compressor.compress(payload) + compressor.flush(), len(payload), zlib.crc32(payload)


def test_declared_rows_ids_and_dtypes_are_bounded(build, truth, tmp_path):
    task = data.tasks(build)[0]
    n, size = truth[task]["n"], truth[task]["size"]
    cases = [
        (
            dict(
                grasps=np.zeros((n * size * size + 1, 5)), grasp_offsets=np.zeros(n + 1, np.int64)
            ),
            f"tasks/{task}/grasps: {n * size * size + 1} rows",
        ),
        (
            dict(
                grasps=np.zeros((n, 5)),
                grasp_offsets=np.arange(n + 1),
                sample_id=np.array(["x" * 2000] * n),
            ),
            "2000-character ids",
        ),
        (
            dict(grasps=np.zeros((n, 5), np.complex64), grasp_offsets=np.arange(n + 1)),
            "not a real number type",
        ),
        (
            dict(grasps=np.zeros((n, 5)), grasp_offsets=np.arange(n + 1), sample_id=np.zeros(n)),
            "expected strings",
        ),
    ]
    for i, (arrays, needle) in enumerate(cases):
        path = tmp_path / f"c{i}.npz"
        np.savez(path, **{f"tasks/{task}/{k}": v for k, v in arrays.items()})
        with pytest.raises(
            PredictionError, match="^[^\n]*" + needle.replace("(", r"\(").replace(")", r"\)")
        ):
            score_predictions(build, path)


def test_object_arrays_are_refused_without_unpickling(build, truth, tmp_path):
    task = data.tasks(build)[0]
    marker = tmp_path / "PWNED"
    evil = np.array([_Evil(str(marker))], dtype=object)
    for key in ("format", "order", f"tasks/{task}/quality", f"tasks/{task}/sample_id"):
        path = tmp_path / f"obj-{key.replace('/', '_')}.npz"
        arrays = {
            f"tasks/{task}/grasps": np.zeros((0, 5)),
            f"tasks/{task}/grasp_offsets": np.zeros(truth[task]["n"] + 1, np.int64),
            key: evil,
        }
        np.savez(path, **arrays)  # np.savez pickles object arrays
        assert_one_line(jcl("score", build, path), key, "object array", "pickle")
    assert not marker.exists()


class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_virtual_and_external_hdf5_datasets_are_refused(build, truth, tmp_path):
    task = data.tasks(build)[0]
    n, size = truth[task]["n"], truth[task]["size"]
    raw = tmp_path / "maps.raw"
    raw.write_bytes(bytes(4 * n * size * size))
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as handle:
        handle["q"] = np.zeros((n, size, size), "f4")
    for kind in ("external", "virtual"):
        path = tmp_path / f"{kind}.h5"
        with h5py.File(path, "w") as handle:
            key = f"tasks/{task}/quality"
            if kind == "external":
                handle.create_dataset(
                    key,
                    shape=(n, size, size),
                    dtype="f4",
                    external=[(str(raw), 0, h5py.h5f.UNLIMITED)],
                )
            else:
                layout = h5py.VirtualLayout(shape=(n, size, size), dtype="f4")
                layout[:] = h5py.VirtualSource(str(other), "q", shape=(n, size, size))
                handle.create_virtual_dataset(key, layout)
            for name in MAPS[1:]:
                handle.create_dataset(f"tasks/{task}/{name}", data=np.zeros((n, size, size), "f4"))
        with pytest.raises(PredictionError, match=f"{task}/quality: stored outside the file"):
            score_predictions(build, path)
    for kind in ("soft", "external link"):
        path = tmp_path / f"{kind}.h5"
        with h5py.File(path, "w") as handle:
            handle.create_dataset(f"tasks/{task}/grasps", data=np.zeros((n, 5)))
            link = (
                h5py.SoftLink(f"/tasks/{task}/grasps")
                if kind == "soft"
                else h5py.ExternalLink(str(other), "q")
            )
            handle[f"tasks/{task}/grasp_offsets"] = link
        with pytest.raises(PredictionError, match=f"{task}/grasp_offsets: a soft or external link"):
            score_predictions(build, path)


def test_predictions_follow_the_build_files_storage_rules_but_unwritten_chunks(
    build, truth, tmp_path
):
    # one rule set (buildfile.storage_problem), walked over the whole file when it is opened: a
    # virtual dataset is refused before anything else is looked at, even outside the prediction
    # sets; an unwritten chunk (refused in a build) is a prediction of zeros
    from jacquard_cl_gen.buildfile import storage_problem

    task = data.tasks(build)[0]
    n, size = truth[task]["n"], truth[task]["size"]
    path = write_predictions(tmp_path / "p.h5", {task: perfect_maps(truth, task)})
    with h5py.File(path, "a") as handle:
        del handle[f"tasks/{task}/quality"]
        handle.create_dataset(
            f"tasks/{task}/quality", (n, size, size), "f4", chunks=(1, size, size)
        )
        assert storage_problem(handle).kind == "unallocated"
        assert storage_problem(handle, allocation=False) is None
    assert score_predictions(build, path)["tasks"][task]["one_grasp"] == 0.0  # no quality peak
    with h5py.File(path, "a") as handle:
        layout = h5py.VirtualLayout(shape=(n, size, size), dtype="f4")
        layout[:] = h5py.VirtualSource(str(tmp_path / "other.h5"), "q", shape=(n, size, size))
        handle.create_virtual_dataset("extra/virtual", layout)
    with pytest.raises(PredictionError, match="extra/virtual: stored outside the file"):
        score_predictions(build, path)


# --- damaged files: one line, never a traceback ----------------------------------------------------

_FUZZ = """
import json, sys
from jacquard_cl_gen.errors import JclError
from jacquard_cl_gen.score import score_predictions
for path in sys.argv[2:]:
    try:
        score_predictions(sys.argv[1], path)
        outcome = "scored"
    except JclError as exc:
        message = str(exc)
        outcome = "refused" if message and "\\n" not in message else "multi-line: " + message
    except BaseException as exc:
        outcome = f"{type(exc).__name__}: {exc}"
    print(json.dumps([path, outcome]), flush=True)
"""


def test_byte_flipped_predictions_are_scored_or_refused_in_one_line(build, truth, tmp_path):
    sets = {
        t: {
            **perfect_maps(truth, t),
            "sample_id": truth[t]["ids"],
            "class_logits": np.eye(4, dtype=np.float32)[np.zeros(truth[t]["n"], int)],
        }
        for t in list(truth)[:2]
    }
    sets.update(
        {
            t: {"grasps": [r[:4] for r in truth[t]["rows"]], "sample_id": truth[t]["ids"]}
            for t in list(truth)[2:4]
        }
    )
    copies = []
    for name in ("p.h5", "p.npz"):
        original = write_predictions(
            tmp_path / name,
            sets,
            order=list(truth)[:1],
            after=[{list(truth)[0]: sets[list(truth)[0]]}],
        )
        folder = tmp_path / name.replace(".", "_")
        folder.mkdir()
        copies += flipped_copies(original, folder, 40, seed=len(name))
    # one subprocess for all (a C-level crash in a reader would fail here, not kill the test run)
    import resource

    def limits():
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))

    proc = subprocess.run(
        [sys.executable, "-c", _FUZZ, str(build), *map(str, copies)],
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=limits,
        cwd=ROOT,
        env=ENV,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    outcomes = dict(json.loads(line) for line in proc.stdout.splitlines())
    assert len(outcomes) == len(copies)
    bad = {p: o for p, o in outcomes.items() if o not in ("scored", "refused")}
    assert not bad, bad
    assert list(outcomes.values()).count("refused") >= 10
    # and through the CLI: a flipped file of each kind that is refused
    for suffix in (".h5", ".npz"):
        path = next(p for p, o in outcomes.items() if o == "refused" and p.endswith(suffix))
        assert_one_line(jcl("score", build, path), Path(path).name)


# --- sample ids are str both ways (issue 22 item 4) ------------------------------------------------


def test_bytes_sample_ids_are_the_same_ids(build, truth, tmp_path):
    task = data.tasks(build)[1]
    ids = truth[task]["ids"]
    rows = [r[:3] for r in truth[task]["rows"]]
    first = write_predictions(tmp_path / "a.h5", {task: {"grasps": rows, "sample_id": ids}})
    with h5py.File(first, "r") as handle:
        raw = handle[f"tasks/{task}/sample_id"][()]  # h5py gives HDF5 strings as bytes
    assert isinstance(raw[0], bytes)
    for name, given in (("b.h5", raw), ("c.npz", list(raw)), ("d.npz", np.array(raw, dtype="S"))):
        path = write_predictions(tmp_path / name, {task: {"grasps": rows, "sample_id": given}})
        scores = score_predictions(build, path)["tasks"][task]
        assert scores["n"] == len(ids)
        from jacquard_cl_gen.score.predictions import open_predictions

        predictions = open_predictions(path, data.tasks(build))
        try:
            back = predictions.arrays(None, task)["sample_id"]
        finally:
            predictions.close()
        assert (
            back.dtype.kind == "U"
            and back.tolist() == ids
            and not any(i.startswith("b'") for i in back)
        )
    assert (
        write_predictions(
            tmp_path / "b.h5", {task: {"grasps": rows, "sample_id": ids}}
        ).read_bytes()
        == first.read_bytes()
    )
    # an npz written by numpy itself with byte-string ids is read as the same ids
    path = tmp_path / "numpy.npz"
    np.savez(
        path,
        **{
            f"tasks/{task}/grasps": np.concatenate(rows),
            f"tasks/{task}/grasp_offsets": np.arange(0, 3 * len(rows) + 1, 3),
            f"tasks/{task}/sample_id": np.array([i.encode() for i in ids]),
        },
    )
    assert score_predictions(build, path)["tasks"][task]["n"] == len(ids)
    with pytest.raises(ValueError, match="sample_id: sample id .* is not UTF-8"):
        write_predictions(
            tmp_path / "e.h5", {task: {"grasps": rows, "sample_id": [b"\xff\xfe"] * len(ids)}}
        )


# --- predict: the weights say what network to build; it is checked first ---------------------------


@pytest.fixture(scope="module")
def weights_content():
    torch = pytest.importorskip("torch")
    from jacquard_cl_gen.train.config import TrainConfig
    from jacquard_cl_gen.train.model import GraspNet

    model = GraspNet(n_classes=4)
    return {
        "format": "jacquard-cl-weights",
        "format_version": 1,
        "config": TrainConfig(size=32).to_dict(),
        "model": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "n_classes": 4,
        "in_channels": 4,
        "size": 32,
        "width_scale": 16.0,
        "classes": ["a", "b", "c", "d"],
        "build": {},
        "tasks": ["T0"],
        "after": 0,
        "tool_version": "x",
        "torch_version": str(torch.__version__),
    }


def _weights(path, content, **changes):
    from jacquard_cl_gen.train.checkpoint import write_hashed

    content = {**content, **changes}
    for key in [k for k, v in changes.items() if v is _DROP]:
        del content[key]
    return write_hashed(path, content, "weights")


_DROP = object()


def test_weights_that_ask_for_another_network_are_refused_in_one_line(
    build, weights_content, tmp_path
):
    from jacquard_cl_gen.train.weights import load_weights

    cases = [
        (dict(n_classes=_DROP), "lacks n_classes"),
        (dict(n_classes=10**9), "n_classes 1000000000"),
        (dict(size=-32), "size -32"),
        (dict(size=10**9), "size 1000000000"),
        (dict(n_classes=-1), "n_classes -1"),
        (dict(in_channels=3), "in_channels 3"),
        (dict(width_scale=float("nan")), "width_scale"),
        (dict(n_classes=4.0), "n_classes must be an integer"),
        (dict(config=[1]), "'config' and 'model'"),
        (dict(size=True), "size must be an integer"),
    ]
    for i, (changes, needle) in enumerate(cases):
        path = _weights(tmp_path / f"w{i}.weights.pt", weights_content, **changes)
        with pytest.raises(JclError, match="^[^\n]*" + needle):
            load_weights(path)
    # through the CLI under a memory limit: 10^9 classes would have been a 512 GB allocation
    for i in (0, 1, 2):
        proc = run_jcl(
            ["predict", build, tmp_path / f"w{i}.weights.pt", "-o", tmp_path / f"p{i}.h5"],
            memory=TORCH_MEMORY,
            timeout=240,
            cwd=ROOT,
            env=ENV,
        )
        assert_one_line(proc, f"w{i}.weights.pt", cases[i][1])
        assert not (tmp_path / f"p{i}.h5").exists()
    # the untouched content loads
    model, meta = load_weights(_weights(tmp_path / "ok.weights.pt", weights_content))
    assert meta["n_classes"] == 4 and meta["size"] == 32
