"""The ten methods: mechanism checks on random tensors, and real two-task runs on tiny_build."""

import dataclasses
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from jacquard_cl_gen.errors import JclError  # noqa: E402
from jacquard_cl_gen.torch_data import collate  # noqa: E402
from jacquard_cl_gen.train.buffer import ReplayBuffer  # noqa: E402
from jacquard_cl_gen.train.catalogue import method_entry  # noqa: E402
from jacquard_cl_gen.train.config import METHODS, TrainConfig  # noqa: E402
from jacquard_cl_gen.train.loop import train_run  # noqa: E402
from jacquard_cl_gen.train.methods import make_method  # noqa: E402
from jacquard_cl_gen.train.methods.agem import agem_project  # noqa: E402
from jacquard_cl_gen.train.methods.base import TaskContext  # noqa: E402
from jacquard_cl_gen.train.methods.lwf import frozen_copy  # noqa: E402
from jacquard_cl_gen.train.methods.podnet import pod_distillation  # noqa: E402
from jacquard_cl_gen.train.model import GraspNet  # noqa: E402

SIZE = 32
TINY = dict(
    epochs=1,
    size=SIZE,
    tasks=2,
    max_train=8,
    max_eval=4,
    batch_size=4,
)
# the hyperparameters the tiny runs change, for the methods that have them
TINY_VALUES = dict(buffer_per_task=3, ewc_fisher_samples=4)


def tiny_config(method: str) -> TrainConfig:
    """A tiny run of ``method``: TINY and the TINY_VALUES of its own hyperparameters."""
    own = {k: v for k, v in TINY_VALUES.items() if method_entry(method).hyperparameter(k)}
    return TrainConfig(method=method, **TINY, hyperparameters=own)


pytestmark = pytest.mark.usefixtures("torch_one_thread")


def random_items(n, seed=0):
    """Items shaped like GraspDataset's, from random tensors (mechanism tests only)."""
    g = torch.Generator().manual_seed(seed)
    return [
        {
            "input": torch.randn(4, SIZE, SIZE, generator=g),
            "maps": torch.rand(4, SIZE, SIZE, generator=g),
            "label": torch.tensor(i % 5),
            "grasps": torch.zeros(1, 5),
            "sample_id": f"o{i}/0",
            "index": i,
        }
        for i in range(n)
    ]


def context(model, config, position=0, task_id="T0", train=None, datasets=None):
    train = train if train is not None else random_items(8)
    datasets = datasets or {task_id: train}
    return TaskContext(
        model=model,
        config=config,
        device=torch.device("cpu"),
        position=position,
        task_id=task_id,
        train=train,
        rng=np.random.default_rng(0),
        dataset_of=datasets.__getitem__,
        collate=collate,
    )


def sgd_steps(model, method, ctx, n=2):
    from jacquard_cl_gen.train.loss import grasp_loss

    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    for k in range(n):
        batch = collate([ctx.train[i] for i in range(4 * (k % 2), 4 * (k % 2) + 4)])
        out = model(batch["input"])
        loss = method.batch_loss(ctx, batch, out, grasp_loss(out, batch["maps"], batch["label"]))
        optimiser.zero_grad()
        loss.backward()
        method.after_backward(ctx)
        optimiser.step()
        method.after_step(ctx)


def test_ewc_penalty_zero_at_anchor_and_quadratic_away_from_it():
    torch.manual_seed(0)
    model = GraspNet()
    ewc = make_method(TrainConfig(method="ewc", hyperparameters={"ewc_fisher_samples": 4}))
    ewc.after_task(context(model, ewc.config))
    assert all(float(f.min()) >= 0 for f in ewc.fisher.values())
    assert sum(float(f.sum()) for f in ewc.fisher.values()) > 0
    assert float(ewc.penalty(model).detach()) == 0.0
    direction = {n: torch.randn_like(p) for n, p in model.named_parameters()}
    penalties = []
    for step in (1e-3, 2e-3):
        with torch.no_grad():
            for n, p in model.named_parameters():
                p.copy_(ewc.anchor[n] + step * direction[n])
        penalties.append(float(ewc.penalty(model).detach()))
    assert penalties[0] > 0
    assert penalties[1] / penalties[0] == pytest.approx(4.0, rel=1e-3)
    # online: a second task adds γ·F_old + F_new
    old = {n: f.clone() for n, f in ewc.fisher.items()}
    ewc.after_task(context(model, ewc.config, 1, "T1", random_items(8, seed=1)))
    assert all(bool((ewc.fisher[n] >= old[n] - 1e-12).all()) for n in old)


def test_si_importance_nonnegative_and_changes_only_at_task_end():
    torch.manual_seed(0)
    model = GraspNet()
    si = make_method(TrainConfig(method="si"))
    for position in range(2):
        ctx = context(model, si.config, position, f"T{position}", random_items(8, position))
        si.before_task(ctx)
        before = {n: o.clone() for n, o in si.omega.items()}
        sgd_steps(model, si, ctx)
        assert set(si.omega) == set(before)
        assert all(torch.equal(si.omega[n], before[n]) for n in before)
        si.after_task(ctx)
        assert si.omega and all(float(o.min()) >= 0 for o in si.omega.values())
        assert sum(float((si.omega[n] - before.get(n, 0)).abs().sum()) for n in si.omega) > 0
    assert float(si.penalty(model).detach()) == 0.0  # anchored at the end of the task


def test_agem_projection():
    g_ref = torch.tensor([1.0, 0.0, 2.0])
    g = torch.tensor([-3.0, 1.0, 0.5])
    projected = agem_project(g, g_ref)
    assert float(torch.dot(g, g_ref)) < 0
    assert float(torch.dot(projected, g_ref)) == pytest.approx(0.0, abs=1e-6)
    assert float(torch.dot(projected, g_ref)) >= -1e-6
    agree = torch.tensor([1.0, 5.0, -0.2])
    assert torch.equal(agem_project(agree, g_ref), agree)
    rng = torch.Generator().manual_seed(0)
    for _ in range(50):
        a, b = torch.randn(100, generator=rng), torch.randn(100, generator=rng)
        assert float(torch.dot(agem_project(a, b), b)) >= -1e-4


def test_agem_hook_leaves_gradients_not_opposing_the_buffer():
    torch.manual_seed(0)
    model = GraspNet()
    agem = make_method(
        TrainConfig(method="agem", batch_size=4, hyperparameters={"buffer_per_task": 4})
    )
    old_items, new_items = random_items(8, 0), random_items(8, 1)
    agem.buffer.add_task("T0", len(old_items))
    ctx = context(model, agem.config, 1, "T1", new_items, {"T0": old_items, "T1": new_items})
    from jacquard_cl_gen.train.loss import grasp_loss

    batch = collate(new_items[:4])
    out = model(batch["input"])
    grasp_loss(out, batch["maps"], batch["label"]).backward()
    agem.after_backward(ctx)
    g = torch.cat([p.grad.flatten() for p in model.parameters()])
    ctx.rng = np.random.default_rng(0)  # the same buffer batch again
    memory = agem.memory_batch(ctx)
    model.zero_grad()
    out = model(memory["input"])
    grasp_loss(out, memory["maps"], memory["label"]).backward()
    g_ref = torch.cat([p.grad.flatten() for p in model.parameters()])
    assert float(torch.dot(g, g_ref)) >= -1e-3 * float(g.norm() * g_ref.norm())


def test_replay_buffer_quota_and_earlier_tasks_kept():
    buffer = ReplayBuffer(per_task=5, seed=3)
    first = buffer.add_task("T3", 24)
    assert len(first) == 5 and len(set(first)) == 5 and all(0 <= i < 24 for i in first)
    buffer.add_task("T7", 3)  # fewer images than the quota
    assert buffer.entries["T3"] == first and len(buffer.entries["T7"]) == 3
    assert len(buffer) == 8
    again = ReplayBuffer(per_task=5, seed=3)
    assert again.add_task("T3", 24) == first
    assert ReplayBuffer(per_task=5, seed=4).add_task("T3", 24) != first
    clone = ReplayBuffer(1, 0)
    clone.load_state_dict(buffer.state_dict())
    assert clone.items() == buffer.items()


def test_lwf_and_podnet_distillation_zero_for_the_same_model_positive_after_change():
    torch.manual_seed(0)
    model = GraspNet()
    old = frozen_copy(model)
    model.eval()
    x = torch.randn(2, 4, SIZE, SIZE)
    lwf = make_method(TrainConfig(method="lwf"))
    assert float(lwf.distillation(model, old, x).detach()) == pytest.approx(0.0, abs=1e-6)
    assert float(pod_distillation(model, old, x).detach()) == pytest.approx(0.0, abs=1e-6)
    with torch.no_grad():
        model.res[2].conv1.weight.add_(0.05 * torch.randn_like(model.res[2].conv1.weight))
        model.heads["quality"].bias.add_(0.3)
    assert float(lwf.distillation(model, old, x).detach()) > 1e-4
    assert float(pod_distillation(model, old, x).detach()) > 1e-4
    assert all(not p.requires_grad for p in old.parameters())


@pytest.fixture(scope="module")
def build_path(tiny_build):
    return tiny_build.h5_path


@pytest.fixture(scope="module")
def runs(build_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    return (
        {m: train_run(build_path, tiny_config(m), out) for m in METHODS},
        out,
        build_path,
    )


def result_build(runs):
    return runs[2]


@pytest.mark.parametrize("method", METHODS)
def test_every_method_runs_a_two_task_stream(runs, method):
    results, out, _ = runs
    result = results[method]
    assert (out / f"{method}-order0.json").exists()
    assert not (out / f".{method}-order0.ckpt").exists()
    rows = 1 if method == "offline" else 2
    for metric in ("one_grasp", "ten_grasp", "ten_grasp_any", "class_accuracy"):
        a = np.asarray(result["matrices"][metric])
        assert a.shape == (rows, 2)
        assert ((a >= 0) & (a <= 1)).all()
        summary = result["metrics"][metric]
        assert summary["final_A"] == pytest.approx(a[-1].mean())
        assert (summary["final_BF"] is None) == (method == "offline")
        assert len(result["validation"][metric]) == rows
    assert len(result["epochs"]) == rows and "seconds" not in result["epochs"][0][0]
    timing = json.loads((out / result["timing"]).read_text())  # wall times: beside the result
    assert len(timing["epochs"]) == rows and timing["epochs"][0][0]["images_per_second"] > 0
    assert timing["total_seconds"] == pytest.approx(sum(timing["task_seconds"]))
    from jacquard_cl_gen.data import orders

    assert result["config"]["method"] == method
    assert result["tasks"] == orders(result_build(runs))[0][:2]
    assert result["torch_version"] == torch.__version__ and result["device"].startswith("cpu")


def test_memory_methods_fill_the_buffer_and_regularisers_add_their_terms(build_path, tmp_path):
    # One step of the second task, through the real data: the extra terms are present.
    from jacquard_cl_gen.train.source import BuildSource

    for method, key in (("replay", "memory_loss"), ("lwf-mem", "distill"), ("ewc", "ewc_penalty")):
        config = tiny_config(method)
        source = BuildSource(build_path, config)
        plugin = make_method(config)
        model = GraspNet()
        first, second = source.task_ids
        datasets = {t: source.dataset(t, "train") for t in source.task_ids}
        ctx0 = context(model, config, 0, first, datasets[first], datasets)
        plugin.before_task(ctx0)
        plugin.after_task(ctx0)
        if plugin.buffer is not None:
            assert len(plugin.buffer.entries[first]) == 3
        ctx1 = context(model, config, 1, second, datasets[second], datasets)
        plugin.before_task(ctx1)
        sgd_steps(model, plugin, ctx1, n=1)
        assert key in ctx1.extra


def test_two_runs_are_identical(build_path, runs, tmp_path):
    results, _, _ = runs
    again = train_run(build_path, tiny_config("replay"), tmp_path)
    first = results["replay"]
    assert again["matrices"] == first["matrices"]
    assert again["validation"] == first["validation"]
    assert [e["loss"] for t in again["epochs"] for e in t] == [
        e["loss"] for t in first["epochs"] for e in t
    ]


def test_resume_after_an_interruption_equals_an_uninterrupted_run(build_path, runs, tmp_path):
    results, _, _ = runs
    config = tiny_config("si")

    def stop(position):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_run(build_path, config, tmp_path, on_task_end=stop)
    assert (tmp_path / ".si-order0.ckpt").exists()
    assert not (tmp_path / "si-order0.json").exists()
    other = dataclasses.replace(config, lr=1e-3)
    with pytest.raises(JclError, match="option lr"):
        train_run(build_path, other, tmp_path)
    resumed = train_run(build_path, config, tmp_path)
    full = results["si"]
    assert resumed["matrices"] == full["matrices"]
    assert resumed["validation"] == full["validation"]
    assert [e["loss"] for t in resumed["epochs"] for e in t] == [
        e["loss"] for t in full["epochs"] for e in t
    ]
    assert not (tmp_path / ".si-order0.ckpt").exists()
