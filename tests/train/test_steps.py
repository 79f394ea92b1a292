"""The trainer in steps (issue 33): the safety steps a Python caller of ``train_run`` gets, and the
checkpoint's content as one type whose layout is the checkpoint format."""

import os
import signal

import pytest

torch = pytest.importorskip("torch")

from jacquard_cl_gen.signals import Interrupted, StopSignals  # noqa: E402
from jacquard_cl_gen.train import checkpoint  # noqa: E402
from jacquard_cl_gen.train.config import TrainConfig, TrainError, quick_config  # noqa: E402
from jacquard_cl_gen.train.loop import stop_signals, train_run  # noqa: E402
from jacquard_cl_gen.train.state import Checkpoint, Progress, TaskState  # noqa: E402


def test_train_run_refuses_a_fifo_at_its_result_name_before_any_work(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    os.mkfifo(out / "finetune-order0.json")
    with pytest.raises(
        TrainError, match=r"finetune-order0.json: is .*not a regular file.*nothing was written"
    ):
        train_run(tmp_path / "no-such-build", TrainConfig(), out, device="cpu")
    assert sorted(p.name for p in out.iterdir()) == ["finetune-order0.json"]


def test_a_results_folder_made_for_a_failed_run_is_removed_again(tmp_path):
    out = tmp_path / "new" / "results"
    with pytest.raises(Exception):
        train_run(tmp_path / "no-such-build", quick_config(TrainConfig()), out, device="cpu")
    assert not (tmp_path / "new").exists()


def test_train_run_sets_the_thread_count_it_is_given(tmp_path):
    before = torch.get_num_threads()
    try:
        with pytest.raises(TrainError, match="--threads must be >= 1, got 0"):
            train_run(tmp_path / "b", TrainConfig(), tmp_path / "r", threads=0)
        with pytest.raises(Exception):  # the threads are set before the build is read
            train_run(tmp_path / "b", TrainConfig(), tmp_path / "r", threads=1, device="cpu")
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_the_stop_signals_are_taken_unless_a_caller_handles_them():
    own = stop_signals()
    assert isinstance(own, StopSignals)
    with own:
        assert getattr(signal.getsignal(signal.SIGTERM), "__self__", None) is own
        inner = stop_signals()  # inside a command or a sweep job: theirs stay
        assert not isinstance(inner, StopSignals)
    assert not isinstance(getattr(signal.getsignal(signal.SIGINT), "__self__", None), StopSignals)


def test_a_stop_signal_dropped_at_the_end_of_an_epoch_stops_the_run(tiny_build, tmp_path):
    """The first raise of a stop signal that lands in a finaliser (a data loader shutting its
    workers down after an epoch) is dropped by Python; the run still stops before its next
    epoch ends, instead of training to its end (a ``jcl-gen train --workers 2`` given SIGTERM
    ran on, once in a few tries on a loaded machine)."""
    from tests.test_signals import SignalsItselfWhenCollected

    epochs = []

    def signal_in_a_finaliser(position, epoch):
        epochs.append(epoch)
        if len(epochs) == 1:
            SignalsItselfWhenCollected()

    config = TrainConfig(method="finetune", epochs=4, size=32, tasks=1, max_train=8, max_eval=8)
    with pytest.raises(Interrupted):
        train_run(
            tiny_build.h5_path.parent, config, tmp_path / "r", device="cpu",
            on_epoch_end=signal_in_a_finaliser,
        )  # fmt: skip
    assert epochs == [0]


def test_the_checkpoint_type_writes_the_checkpoint_layout(tmp_path):
    weights = {"w": torch.arange(3.0)}
    task = TaskState(
        epoch=1, optimiser={"state": {}}, best={"one_grasp": 0.5}, best_model=weights,
        log=[{"epoch": 0}], times=[{"epoch": 0}], rng={"step": 2}, method={},
        start_model=weights, seconds=1.5,
    )  # fmt: skip
    state = Checkpoint(
        identity={"config": TrainConfig().to_dict()}, done=0, model=weights, method={},
        progress=Progress.fresh(("one_grasp",)), task=task, timing={"epochs": []},
    )  # fmt: skip
    content = state.to_dict()
    assert set(content) == set(checkpoint.CHECKPOINT_KEYS)
    assert set(content["task"]) == set(checkpoint.TASK_KEYS)  # no anytime outside --online
    assert set(content["partial"]) == set(checkpoint.PARTIAL_KEYS)
    path = tmp_path / ".finetune-order0.ckpt"
    state.save(path)
    back = Checkpoint.load(path, state.identity)
    assert back.done == 0 and back.task.epoch == 1 and back.task.seconds == 1.5
    assert torch.equal(back.task.best_model["w"], weights["w"]) and back.task.anytime is None
    assert back.progress == state.progress
    with pytest.raises(TrainError, match="checkpoint of a different run, config differs"):
        Checkpoint.load(path, {"config": TrainConfig(method="si").to_dict()})
