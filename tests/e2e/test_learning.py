"""The training loss's grasp-pixel terms and the training profiles (``--profile``)."""

import json

import pytest

from jacquard_cl_gen.train.config import (
    PROFILES,
    TrainConfig,
    TrainError,
    describe_profile,
    profile_config,
    quick_config,
)

torch = pytest.importorskip("torch")
F = torch.nn.functional

pytestmark = pytest.mark.usefixtures("torch_one_thread")


def _targets(positive: bool):
    """A (2, 4, 6, 6) target batch: background cos 1, sin 0, width 0; a 2 × 3 grasp region."""
    maps = torch.zeros(2, 4, 6, 6)
    maps[:, 1] = 1.0
    if positive:
        maps[0, 0, 1:3, 2:5] = 1.0
        maps[0, 1, 1:3, 2:5] = 0.0  # phi = 45 degrees
        maps[0, 2, 1:3, 2:5] = 1.0
        maps[0, 3, 1:3, 2:5] = 0.25
    return maps


def test_positive_terms_are_the_mean_over_grasp_pixels_only():
    from jacquard_cl_gen.train.loss import grasp_loss

    torch.manual_seed(0)
    maps = _targets(True)
    pred = {"maps": torch.randn(2, 4, 6, 6), "logits": torch.randn(2, 5)}
    labels = torch.tensor([1, 3])
    public = float(grasp_loss(pred, maps, labels, class_weight=0.0))
    per_pixel = F.smooth_l1_loss(pred["maps"], maps, reduction="none")
    assert public == pytest.approx(float(per_pixel.mean(dim=(0, 2, 3)).sum()), rel=1e-6)
    inside = maps[:, 0] > 0
    expected = sum(float(per_pixel[:, k][inside].mean()) for k in (1, 2, 3))
    weighted = float(grasp_loss(pred, maps, labels, class_weight=0.0, positive_weight=2.0))
    assert weighted - public == pytest.approx(2.0 * expected, rel=1e-5)
    ce = float(F.cross_entropy(pred["logits"], labels))
    both = float(grasp_loss(pred, maps, labels, class_weight=0.5, positive_weight=2.0))
    assert both == pytest.approx(weighted + 0.5 * ce, rel=1e-6)


def test_positive_terms_vanish_without_grasp_pixels_and_move_only_angle_and_width():
    from jacquard_cl_gen.train.loss import grasp_loss

    maps = _targets(False)
    pred = {"maps": torch.randn(2, 4, 6, 6), "logits": torch.randn(2, 5)}
    labels = torch.tensor([0, 0])
    assert float(grasp_loss(pred, maps, labels, 1.0, 5.0)) == float(grasp_loss(pred, maps, labels))
    # the extra term's gradient reaches the cos, sin and width outputs inside the region only
    maps = _targets(True)
    out = {"maps": torch.full((2, 4, 6, 6), 0.5, requires_grad=True), "logits": torch.zeros(2, 5)}
    (grasp_loss(out, maps, labels, 0.0, 1.0) - grasp_loss(out, maps, labels, 0.0, 0.0)).backward()
    grad = out["maps"].grad
    assert float(grad[:, 0].abs().sum()) == 0.0
    inside = maps[:, 0] > 0
    for k in (1, 2, 3):
        assert float(grad[:, k][~inside].abs().sum()) < 1e-7
        assert float(grad[:, k][inside].abs().min()) > 0


def test_profiles_set_their_fields_and_the_paper_profile_is_the_default():
    assert TrainConfig().profile == "paper"
    assert profile_config(TrainConfig(), "paper") == TrainConfig()
    cpu = profile_config(TrainConfig(method="offline"), "cpu")
    assert cpu.profile == "cpu" and cpu.method == "offline"
    for name, value in PROFILES["cpu"].items():
        assert getattr(cpu, name) == value
    line = describe_profile(cpu)
    assert "size 64" in line and "20 epochs" in line and "lr 0.001 x 0.9^epoch" in line
    assert "smoke test" in describe_profile(quick_config(cpu))
    with pytest.raises(TrainError, match="profile"):
        profile_config(TrainConfig(), "gpu")
    with pytest.raises(TrainError, match="profile"):
        TrainConfig(profile="nope")
    with pytest.raises(TrainError, match="positive_weight"):
        TrainConfig(positive_weight=-1.0)
    with pytest.raises(TrainError, match="lr"):
        TrainConfig(lr=0.0)


def test_cli_profile_is_printed_and_recorded(tiny_build, tmp_path):
    from click.testing import CliRunner
    from jacquard_cl_gen.cli import main

    build = str(tiny_build.h5_path.parent)
    result = CliRunner().invoke(
        main,
        [
            "train",
            build,
            "--method",
            "finetune",
            "--profile",
            "cpu",
            "--quick",
            "--tasks",
            "1",
            "--class-weight",
            "0.25",
            "--device",
            "cpu",
            "-o",
            str(tmp_path),
        ],
    )
    assert result.exit_code == 0, result.output
    assert "profile cpu (quick smoke test: not a benchmark result)" in result.output
    data = json.loads((tmp_path / "finetune-order0.json").read_text())
    assert data["profile"] == "cpu" and data["config"]["profile"] == "cpu"
    assert data["config"]["positive_weight"] == 1.0 and data["config"]["class_weight"] == 0.25
    assert data["config"]["lr"] == 1e-3 and data["config"]["size"] == 32  # --quick over cpu
    assert "size 32" in data["protocol"]
