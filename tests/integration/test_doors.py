"""Every door gives the same number (issue 30): the same model outputs through the trainer's
evaluation, the Recorder, predictions files -> ``score`` -> ``record`` and ``predict`` over
weights give identical matrices (all four) and validation curves, at network sizes that are and
are not the build's (48: not a power of two; 224: larger than the build), with both decoder
presets, as maps and as grasp rows. A perfect oracle gives one 10-GA at every size."""

import hashlib

import numpy as np
import pytest

from jacquard_cl_gen import data
from jacquard_cl_gen.grasp import rectangles
from jacquard_cl_gen.grasp.decode import decode_batch, decode_preset
from jacquard_cl_gen.score import score_predictions, write_predictions
from jacquard_cl_gen.score.evaluation import METRIC_NAMES
from jacquard_cl_gen.score.record import record_predictions
from jacquard_cl_gen.score.recorder import Recorder

torch = pytest.importorskip("torch")

SIZES = (16, 32, 48, 64, 224)
PRESETS = ("canonical", "grconvnet")
TASKS = 2


def _key(image: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(image, dtype=np.float32).tobytes()).hexdigest()


class Oracle:
    """A model that knows every test and validation image of the first tasks: for an input it
    returns that sample's training maps at ``S`` and a one-hot class (a perfect model), or,
    for a task it has not been trained on yet, flat maps and a wrong class."""

    def __init__(self, build, size):
        from jacquard_cl_gen.torch_data import GraspDataset

        self.size, self.table = size, {}
        self.order = data.resolve_order(build, 0, TASKS)[1]
        self.classes = len(data.classes(build))
        for task in self.order:
            for split in ("test", "val"):
                dataset = GraspDataset(build, task, split, size=size)
                self.width_scale = dataset.width_scale
                for n in range(len(dataset)):
                    item = dataset[n]
                    self.table[_key(item["input"].numpy())] = (
                        task,
                        item["maps"].numpy(),
                        int(item["label"]),
                    )
                dataset.close()

    def __call__(self, inputs: np.ndarray, trained: int):
        """(maps (B, 4, S, S), logits (B, C)) after training the first ``trained`` tasks."""
        maps = np.zeros((len(inputs), 4, self.size, self.size), dtype=np.float32)
        logits = np.zeros((len(inputs), self.classes), dtype=np.float32)
        for b, image in enumerate(inputs):
            task, truth, label = self.table[_key(image)]
            if self.order.index(task) < trained:
                maps[b], logits[b, label] = truth, 1.0
            else:
                logits[b, (label + 1) % self.classes] = 1.0
        return maps, logits


class TorchOracle(torch.nn.Module):
    """The oracle as the trainer's evaluation calls a network."""

    def __init__(self, oracle, trained):
        super().__init__()
        self.oracle, self.trained = oracle, trained

    def forward(self, x):
        maps, logits = self.oracle(x.numpy(), self.trained)
        return {"maps": torch.from_numpy(maps), "logits": torch.from_numpy(logits)}


@pytest.fixture(scope="module")
def oracles(build_dir):
    return {size: Oracle(build_dir, size) for size in SIZES}


def _result_numbers(result) -> tuple:
    result = result if isinstance(result, dict) else result.to_dict()
    return (
        {m: result["matrices"][m] for m in METRIC_NAMES},
        {m: list(result["validation"][m]) for m in METRIC_NAMES},
    )


def _through_trainer(build, oracle):
    from jacquard_cl_gen.torch_data import GraspDataset, collate
    from jacquard_cl_gen.train.evaluate import evaluate

    matrices = {m: [] for m in METRIC_NAMES}
    validation = {m: [] for m in METRIC_NAMES}
    for position in range(TASKS):
        model = TorchOracle(oracle, position + 1)
        row = {}
        for task in oracle.order:
            dataset = GraspDataset(build, task, "test", size=oracle.size)
            row[task] = evaluate(model, dataset, collate, "cpu", batch_size=3)
        val = evaluate(
            model,
            GraspDataset(build, oracle.order[position], "val", size=oracle.size),
            collate,
            "cpu",
        )
        for m in METRIC_NAMES:
            matrices[m].append([row[t][m] for t in oracle.order])
            validation[m].append(val[m])
    return matrices, validation


def _rows_by_input(build, recorder, order, build_frame=False):
    """Input image -> its ground-truth rows: as ``Recorder.batches`` hands them out (pixels at
    ``S``), or as the build stores them (``build_frame``)."""
    table = {}
    for task in order:
        for split in ("test", "val"):
            with data.load(build, task, split) as stored:
                stored_rows = stored.all_grasps()
            n = 0
            for batch in recorder.batches(task, split):
                for image, rows in zip(batch["input"], batch["grasps"]):
                    table[_key(image)] = stored_rows[n] if build_frame else rows
                    n += 1
    return table


def _through_recorder(build, oracle, decode, kind):
    recorder = Recorder(
        build, method="oracle", order=0, tasks=TASKS, size=oracle.size, decode=decode
    )
    rows = _rows_by_input(build, recorder, oracle.order) if kind == "rows" else None
    for position in range(TASKS):

        def predict(inputs, _trained=position + 1):
            maps, logits = oracle(inputs, _trained)
            if rows is None:
                return maps, logits
            # the oracle: the rows each batch hands out; none on an untrained task
            given = [
                rows[_key(image)]
                if oracle.order.index(oracle.table[_key(image)][0]) < _trained
                else np.zeros((0, 5), np.float32)
                for image in inputs
            ]
            return {"grasps": given, "class_logits": logits}

        recorder.after_task(predict)
    recorder.close()
    return _result_numbers(recorder.result())


def _prediction_sets(build, oracle, trained, split, decode, kind):
    """One predictions file's tasks, in the build's pixels, written without the core."""
    from jacquard_cl_gen.torch_data import GraspDataset

    sets = {}
    image_size = data.info(build).image_size
    for task in oracle.order:
        dataset = GraspDataset(build, task, split, size=oracle.size)
        inputs = np.stack([dataset[n]["input"].numpy() for n in range(len(dataset))])
        maps, logits = oracle(inputs, trained)
        if kind == "rows":
            with data.load(build, task, split) as stored:
                rows = stored.all_grasps()
            if oracle.order.index(task) >= trained:
                rows = [np.zeros((0, 5), np.float32) for _ in rows]
            sets[task] = {"grasps": rows, "class_logits": logits}
        elif oracle.size == image_size:
            sets[task] = dict(zip(("quality", "cos", "sin", "width"), maps.transpose(1, 0, 2, 3)))
            sets[task]["class_logits"] = logits
        else:  # as jcl-gen predict writes them: decoded at S, rows in the build's pixels
            config = decode_preset(decode).with_width_scale(oracle.width_scale)
            rows = decode_batch(*maps.transpose(1, 0, 2, 3), k=10, config=config)
            factor = image_size / oracle.size
            sets[task] = {
                "grasps": [rectangles.scale(np.asarray(r).reshape(-1, 5), factor) for r in rows],
                "class_logits": logits,
            }
        dataset.close()
    return sets


def _through_score_and_record(build, oracle, tmp_path, decode, kind):
    width = oracle.width_scale  # pixels at S = the build's W when S is the build's size
    tests, vals = [], []
    for position in range(TASKS):
        for split, files in (("test", tests), ("val", vals)):
            path = tmp_path / f"{split}{position}.h5"
            write_predictions(
                path,
                _prediction_sets(build, oracle, position + 1, split, decode, kind),
                width_scale=width,
            )
            files.append(path)
    result = record_predictions(
        build, tests, tmp_path / "recorded.json", method="oracle", validation=vals, decode=decode
    )
    return _result_numbers(result)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("decode", PRESETS)
@pytest.mark.parametrize("kind", ("maps", "rows"))
def test_every_door_gives_the_same_matrices_and_curves(
    build_dir, oracles, tmp_path, size, decode, kind
):
    oracle = oracles[size]
    recorded = _through_recorder(build_dir, oracle, decode, kind)
    scored = _through_score_and_record(build_dir, oracle, tmp_path, decode, kind)
    assert recorded == scored
    matrices, curves = recorded
    assert matrices["one_grasp"][0][1] == 0.0  # flat maps / no rows on the untrained task
    assert matrices["class_accuracy"] == [[1.0, 0.0], [1.0, 1.0]]
    # the oracle, trained on both tasks: its own rows always hit, its maps decoded mostly
    least = 1.0 if kind == "rows" else 0.75
    assert min(matrices["one_grasp"][1] + curves["one_grasp"]) >= least
    if kind == "maps" and decode == "canonical":  # the trainer decodes with the canonical preset
        assert _through_trainer(build_dir, oracle) == recorded


@pytest.fixture(scope="module")
def oracle_ten_grasp(build_dir, tmp_path_factory):
    """10-GA of the stored rectangles themselves, scored in the build's pixels by ``score``."""
    path = tmp_path_factory.mktemp("stored-rows") / "rows.h5"
    order = data.resolve_order(build_dir, 0, TASKS)[1]
    sets = {}
    for task in order:
        with data.load(build_dir, task, "test") as stored:
            sets[task] = {"grasps": stored.all_grasps()}
    write_predictions(path, sets)
    return {t: s["ten_grasp"] for t, s in score_predictions(build_dir, path)["tasks"].items()}


@pytest.mark.parametrize("size", SIZES)
def test_a_perfect_oracle_has_one_ten_grasp_at_every_size(
    build_dir, oracles, size, oracle_ten_grasp
):
    oracle = oracles[size]
    matrices, _ = _through_recorder(build_dir, oracle, "canonical", "rows")
    assert matrices["ten_grasp"][-1] == [oracle_ten_grasp[t] for t in oracle.order]
    assert matrices["ten_grasp_any"][-1] == [1.0, 1.0]
    assert matrices["one_grasp"][-1] == [1.0, 1.0]
    # the stored rows handed back in the build's pixels, declared so, score the same
    recorder = Recorder(build_dir, method="oracle", order=0, tasks=TASKS, size=size)
    stored = _rows_by_input(build_dir, recorder, oracle.order, build_frame=True)
    scores = recorder.evaluate(
        lambda inputs: {
            "grasps": [stored[_key(image)] for image in inputs],
            "frame": recorder.image_size,
        },
        oracle.order[0],
    )
    recorder.close()
    assert scores["ten_grasp"] == oracle_ten_grasp[oracle.order[0]]


def test_a_trained_model_gives_the_trainers_numbers_through_every_door(
    build_dir, quick_run, tmp_path
):
    """``train --quick`` (32 px on the 64 px build): its result, the Recorder running its
    per-task weights, and ``predict`` -> ``score`` -> ``record`` of the same weights."""
    from jacquard_cl_gen.train.predict import predict_build, predict_run
    from jacquard_cl_gen.train.weights import load_weights

    out, trained = quick_run
    order = list(trained["tasks"])
    weights = [out / f"finetune-order0.after{i}.weights.pt" for i in range(len(order))]
    recorder = Recorder(build_dir, method="finetune", order=0, tasks=len(order), size=32)
    for path in weights:
        model, _ = load_weights(path)

        def predict(inputs, _model=model):
            with torch.no_grad():
                got = _model(torch.from_numpy(inputs))
            return got["maps"].numpy(), got["logits"].numpy()

        recorder.after_task(predict)
    recorder.close()
    predict_run(build_dir, weights, tmp_path / "run.h5")
    vals = []
    for i, path in enumerate(weights):
        vals.append(tmp_path / f"val{i}.h5")
        predict_build(build_dir, path, vals[-1], split="val", tasks=[order[i]])
    recorded = record_predictions(
        build_dir, [tmp_path / "run.h5"], tmp_path / "r.json", method="finetune", validation=vals
    )
    doors = {
        "trainer": _result_numbers(trained),
        "recorder": _result_numbers(recorder.result()),
        "record": _result_numbers(recorded),
    }
    assert doors["recorder"] == doors["trainer"]
    assert doors["record"] == doors["trainer"]
