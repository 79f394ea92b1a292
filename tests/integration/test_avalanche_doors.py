"""The Avalanche door gives the numbers of every other door (issue 30): the oracle of
``tests/integration/test_doors.py`` evaluated by a stock strategy with ``grasp_evaluator`` scores exactly
as the Recorder scores it, at every network size, with both decoder presets. Runs where
avalanche-lib is installed; skipped elsewhere."""

import pytest

pytest.importorskip("avalanche")
torch = pytest.importorskip("torch")

from jacquard_cl_gen.score.evaluation import METRIC_NAMES  # noqa: E402
from jacquard_cl_gen.score.recorder import Recorder  # noqa: E402
from tests.integration.test_doors import PRESETS, SIZES, TASKS, Oracle  # noqa: E402


class PackedOracle(torch.nn.Module):
    """The oracle, trained on every task, packed as ``GraspModel`` packs a network's output."""

    def __init__(self, oracle):
        super().__init__()
        self.oracle = oracle
        self.unused = torch.nn.Parameter(torch.zeros(1))  # an optimizer needs one

    def forward(self, x):
        maps, logits = self.oracle(x.numpy(), TASKS)
        return torch.cat([torch.from_numpy(logits), torch.from_numpy(maps).flatten(1)], dim=1)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("decode", PRESETS)
def test_the_avalanche_evaluator_scores_as_the_recorder(build_dir, size, decode):
    from avalanche.training import Naive

    from jacquard_cl_gen.avalanche import (
        GraspCriterion,
        GraspPlugin,
        grasp_benchmark,
        grasp_evaluator,
    )

    oracle = Oracle(build_dir, size)
    benchmark = grasp_benchmark(build_dir, oracle.order, size=size, augment=False)
    evaluator = grasp_evaluator(benchmark, decode=decode, loggers=[])
    model = PackedOracle(oracle)
    strategy = Naive(
        model=model,
        optimizer=torch.optim.SGD(model.parameters(), lr=0.0),
        criterion=GraspCriterion(),
        eval_mb_size=3,
        device="cpu",
        plugins=[GraspPlugin(benchmark)],
        evaluator=evaluator,
    )
    strategy.eval(benchmark.test_stream)
    theirs = {
        r["task"]: {m: r[m] for m in METRIC_NAMES}
        for r in evaluator.grasp_metrics.records
        if r["stream"] == "test"
    }
    recorder = Recorder(build_dir, method="oracle", order=0, tasks=TASKS, size=size, decode=decode)
    ours = {}
    for task in oracle.order:
        scores = recorder.evaluate(lambda inputs: oracle(inputs, TASKS), task)
        ours[task] = {m: scores[m] for m in METRIC_NAMES}
    recorder.close()
    assert theirs == ours
    assert all(s["class_accuracy"] == 1.0 for s in ours.values())
