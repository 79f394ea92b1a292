"""The recorder's evaluation time against ``jcl-gen score`` (``score_predictions``) on the same data.

One process, one build, the same maps: for each row i of a T-task run, the maps a fixed
numpy "model" predicts for every test sample of every task. ``score_predictions`` scores
them from a predictions file with ``after/<i>`` rows (the file written beforehand, not
timed); the recorder scores them through its predict callable (reading the build's images,
making the network inputs, calling the model, decoding, scoring). Both decode with the
canonical decoder and score with the same metric, so the matrices must agree exactly (checked).
The issue allows the recorder at most 10 % more time than ``score``.

The validation split of the current task, which the recorder also evaluates for Figure 6
(and ``score`` of a test file does not), is timed apart and not in the ratio.

    python benchmarks/recorder.py                   # a tiny build made in a temporary folder
    python benchmarks/recorder.py --build out/ --tasks 3 --repeat 3
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from jacquard_cl_gen import data
from jacquard_cl_gen.progress import set_quiet
from jacquard_cl_gen.score import score_predictions, write_predictions
from jacquard_cl_gen.score.recorder import METRICS, Recorder


def model(inputs: np.ndarray, row: int) -> np.ndarray:
    """A fixed, cheap "network" of the inputs: smooth-ish maps with peaks where the depth is
    high, a different angle per row (so rows differ). (B, 4, S, S) float32."""
    depth = inputs[:, 0]
    quality = np.clip(0.5 + 2.0 * depth, 0.0, 1.0)
    angle = 0.3 * (row + 1) + inputs[:, 1]
    width = np.full_like(depth, 0.3)
    return np.stack([quality, np.cos(2 * angle), np.sin(2 * angle), width], axis=1).astype(
        np.float32
    )


def make_tiny_build(folder: Path) -> Path:
    from jacquard_cl_gen.builder import build
    from jacquard_cl_gen.sample import generate_sample

    source = generate_sample(folder / "jacquard", scale="tiny", seed=0)
    root = Path(__file__).resolve().parent.parent
    result = build(
        root / "recipes" / "tiny.yaml",
        folder / "out",
        jacquard_root=source,
        metadata=source / "metadata.csv",
        workers=1,
    )
    return result.h5_path.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", type=Path, help="build folder [a tiny build made here]")
    parser.add_argument("--tasks", type=int, default=3, help="tasks of order 0 (rows = columns)")
    parser.add_argument("--repeat", type=int, default=3, help="timed repetitions (best taken)")
    args = parser.parse_args()
    set_quiet(True)  # score_predictions draws a progress bar; the recorder does not
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        build = args.build or make_tiny_build(tmp)
        recorder = Recorder(build, method="bench", order=0, tasks=args.tasks)
        order, rows = recorder.task_ids, len(recorder.task_ids)
        after = []
        for row in range(rows):  # the predictions file: the same maps the callable returns
            sets = {}
            for task_id in order:
                maps = np.concatenate([model(b["input"], row) for b in recorder.batches(task_id)])
                sets[task_id] = {
                    name: maps[:, c] for c, name in enumerate(("quality", "cos", "sin", "width"))
                }
            after.append(sets)
        predictions = write_predictions(tmp / "run.h5", after=after, order=order)
        n = 0
        for task_id in order:
            with data.load(build, task_id, "test") as test:
                n += len(test)
        print(
            f"build {build}, {rows} rows x {rows} tasks, {n} test images per row, "
            f"image size {recorder.image_size}"
        )

        def run_score():
            return score_predictions(build, predictions)["run"]["matrices"]

        def run_recorder():
            fresh = Recorder(build, method="bench", order=0, tasks=args.tasks)
            for row in range(rows):
                fresh.after_task(lambda x, row=row: model(x, row), validation={})
            return {m: fresh.rows[m] for m in METRICS}

        def best(job):
            times, out = [], None
            for _ in range(args.repeat):
                started = time.perf_counter()
                out = job()
                times.append(time.perf_counter() - started)
            return min(times), out

        score_s, score_matrices = best(run_score)
        recorder_s, recorder_matrices = best(run_recorder)
        for metric in ("one_grasp", "ten_grasp", "ten_grasp_any"):
            assert recorder_matrices[metric] == score_matrices[metric], metric
        started = time.perf_counter()
        for row in range(rows):
            recorder.evaluate(lambda x, row=row: model(x, row), order[row], "val")
        val_s = time.perf_counter() - started
        print(f"score_predictions   {score_s:8.3f} s  (best of {args.repeat})")
        print(
            f"recorder            {recorder_s:8.3f} s  (best of {args.repeat}; matrices identical)"
        )
        print(f"ratio recorder / score = {recorder_s / score_s:.3f}  (allowed: <= 1.10)")
        print(f"+ validation of the current task (Figure 6, not in the ratio): {val_s:.3f} s")


if __name__ == "__main__":
    main()
