"""Result files of scenario builds made by a real producer: the Recorder over a tiny
class-incremental build, with a stub model that knows the ground truth of the tasks it was
"trained" on (and, forgetting, only of the last one). Used by tests/test_recorder.py and
tests/test_report.py (issue 31)."""

import hashlib
from pathlib import Path

import numpy as np

from jacquard_cl_gen.score.recorder import Recorder

RECIPES = Path(__file__).resolve().parents[2] / "recipes"


def build_scenario(recipe: str, sample: Path, out: Path) -> Path:
    """``recipes/<recipe>.yaml`` built from the tiny sample into ``out``; the build folder."""
    from jacquard_cl_gen.builder import build

    result = build(
        RECIPES / f"{recipe}.yaml",
        out,
        jacquard_root=sample,
        metadata=sample / "metadata.csv",
        workers=1,
    )
    return result.h5_path.parent


class StubModel:
    """A predict callable that answers with the true first rectangle and class of each test or
    val image of the tasks it knows, and no grasp (class 0 logits flat) for the others."""

    def __init__(self, recorder: Recorder):
        self.known: set = set()
        self.truth: dict = {}
        self.classes = len(recorder.info["classes"])
        for task in recorder.task_ids:
            for split in ("test", "val"):
                for batch in recorder.batches(task, split):
                    for n, image in enumerate(batch["input"]):
                        key = hashlib.sha256(image.tobytes()).hexdigest()
                        self.truth[key] = (task, batch["grasps"][n][:1], int(batch["label"][n]))

    def __call__(self, inputs):
        grasps, logits = [], np.zeros((len(inputs), self.classes), dtype=np.float32)
        for b, image in enumerate(inputs):
            task, rows, label = self.truth[hashlib.sha256(image.tobytes()).hexdigest()]
            known = task in self.known
            grasps.append(rows if known else np.zeros((0, 5), np.float32))
            logits[b, label] = 1.0 if known else 0.0
        return {"grasps": grasps, "class_logits": logits}


def record_run(
    build: Path, path: Path, *, method: str, forget: bool, online: bool = False, **kwargs
) -> Path:
    """One recorded run over every task of order 0: the stub learns each task in turn
    (``forget``: and forgets the earlier ones); ``online`` adds anytime points halfway and at
    each task's end (2 samples a step) and a reference row before training."""
    recorder = Recorder(build, method=method, size=32, **kwargs)
    model = StubModel(recorder)
    if online:
        recorder.online(eval_every=2, batch_size=1)
        recorder.before_training(model)
    for position, task in enumerate(recorder.task_ids):
        if online:
            recorder.anytime(model, samples=4 * position + 2)
        if forget:
            model.known.clear()
        model.known.add(task)
        if online:
            recorder.anytime(model, samples=4 * position + 4)
        recorder.after_task(model)
    return recorder.write(path)
