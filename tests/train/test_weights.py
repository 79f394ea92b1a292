"""``jcl-gen weights import``: any state dict of the reference network -> a weights file that
``predict`` takes, giving the numbers of the weights file it came from (issue 30, item 5)."""

import subprocess
import sys

import pytest

torch = pytest.importorskip("torch")

from jacquard_cl_gen.score import score_predictions  # noqa: E402
from jacquard_cl_gen.train.config import TrainError  # noqa: E402
from jacquard_cl_gen.train.predict import predict_build  # noqa: E402
from jacquard_cl_gen.train.weights import import_weights, load_weights  # noqa: E402


def jcl(*args):
    return subprocess.run(
        [sys.executable, "-c", "from jacquard_cl_gen.cli import main; main()", "-q", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_a_bare_state_dict_is_refused_with_how_to_import_it(build_dir, quick_run, tmp_path):
    model, _ = load_weights(quick_run[0] / "finetune-order0.weights.pt")
    torch.save(model.state_dict(), tmp_path / "a0.pt")
    done = jcl("predict", str(build_dir), str(tmp_path / "a0.pt"), "-o", str(tmp_path / "p.h5"))
    assert done.returncode == 2
    assert "jcl-gen weights import" in done.stderr and len(done.stderr.splitlines()) == 1


@pytest.mark.parametrize("prefix", ["", "model.", "module."])
def test_an_imported_state_dict_predicts_as_its_weights_file(
    build_dir, quick_run, tmp_path, prefix
):
    weights = quick_run[0] / "finetune-order0.weights.pt"
    model, meta = load_weights(weights)
    state = {prefix + k: v for k, v in model.state_dict().items()}
    torch.save(state, tmp_path / "a0.pt")
    done = jcl(
        "weights",
        "import",
        str(tmp_path / "a0.pt"),
        str(build_dir),
        "-o",
        str(tmp_path / "a0.weights.pt"),
        "--size",
        str(meta["size"]),
    )
    assert done.returncode == 0, done.stderr
    imported, imported_meta = load_weights(tmp_path / "a0.weights.pt")
    assert imported_meta["width_scale"] == meta["width_scale"]  # the trainer's W at S
    assert imported_meta["imported"] == {"layout": "jcl-gen"}
    scores = []
    for path in (weights, tmp_path / "a0.weights.pt"):
        out = tmp_path / f"{path.stem}.h5"
        predict_build(build_dir, path, out, tasks=["T0"])
        scores.append(score_predictions(build_dir, out)["tasks"]["T0"])
    assert scores[0] == scores[1]


def test_a_state_dict_that_does_not_fit_is_refused_in_one_line(build_dir, quick_run, tmp_path):
    model, _ = load_weights(quick_run[0] / "finetune-order0.weights.pt")
    state = model.state_dict()
    with pytest.raises(TrainError, match="class head has 3 rows"):
        import_weights(
            {**state, "classifier.weight": torch.zeros(3, state["classifier.weight"].shape[1])},
            build_dir,
            tmp_path / "x.weights.pt",
        )
    with pytest.raises(TrainError, match="tensor conv1.0.weight: expected shape"):
        import_weights(
            {**state, "conv1.0.weight": torch.zeros(1, 1)}, build_dir, tmp_path / "x.weights.pt"
        )
    torch.save(model, tmp_path / "whole.pt")  # a pickled module, not a state dict
    with pytest.raises(TrainError, match="refused"):
        import_weights(tmp_path / "whole.pt", build_dir, tmp_path / "x.weights.pt")
    assert not (tmp_path / "x.weights.pt").exists()
