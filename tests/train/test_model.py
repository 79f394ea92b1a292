"""GR-ConvNet shapes and size, the loss, the distillation terms, the training config."""

import math

import pytest

torch = pytest.importorskip("torch")

from jacquard_cl_gen.errors import JclError  # noqa: E402
from jacquard_cl_gen.train.config import TrainConfig, derive_seed, grid_values, quick_config  # noqa: E402
from jacquard_cl_gen.train.loss import distill_outputs, grasp_loss, pod_flat, pod_spatial  # noqa: E402
from jacquard_cl_gen.train.model import FEATURE_NAMES, MAP_NAMES, GraspNet, count_parameters  # noqa: E402


pytestmark = pytest.mark.usefixtures("torch_one_thread")


def test_parameter_count_is_grconvnet_sized():
    n = count_parameters(GraspNet(n_classes=5))
    assert 1.85e6 < n < 1.95e6
    # the class head is Linear(128, C)
    assert count_parameters(GraspNet(n_classes=7)) - n == 2 * 129


@pytest.mark.parametrize("size", [32, 64, 224])
def test_output_shapes(size):
    torch.manual_seed(0)
    model = GraspNet(n_classes=5).eval()
    batch = 1 if size == 224 else 2
    with torch.no_grad():
        out = model(torch.randn(batch, 4, size, size), return_features=True)
    for name in MAP_NAMES:
        assert out[name].shape == (batch, 1, size, size)
    assert out["maps"].shape == (batch, 4, size, size)
    assert out["logits"].shape == (batch, 5)
    assert out["embedding"].shape == (batch, 128)
    assert len(out["features"]) == len(FEATURE_NAMES)
    assert out["features"][2].shape == (batch, 128, size // 4, size // 4)
    assert out["features"][-1].shape == (batch, 32, size + 1, size + 1)


def test_xavier_uniform_init_and_zero_bias():
    model = GraspNet()
    conv = model.conv1[0]
    weight = conv.weight.detach()
    fan_in, fan_out = 4 * 81, 32 * 81
    bound = math.sqrt(6.0 / (fan_in + fan_out))
    assert float(weight.abs().max()) <= bound
    assert float(weight.abs().max()) > 0.9 * bound
    assert float(conv.bias.detach().abs().max()) == 0.0


def test_dropout_only_when_asked():
    x = torch.randn(2, 4, 32, 32)
    torch.manual_seed(0)
    model = GraspNet(dropout=0.5).train()
    a, b = model(x)["maps"], model(x)["maps"]
    assert not torch.equal(a, b)
    model.eval()
    assert torch.equal(model(x)["maps"], model(x)["maps"])


def test_grasp_loss_is_map_smooth_l1_plus_weighted_cross_entropy():
    maps = torch.rand(3, 4, 8, 8)
    labels = torch.tensor([0, 2, 4])
    logits = torch.randn(3, 5)
    ce = torch.nn.functional.cross_entropy(logits, labels)
    exact = {"maps": maps.clone(), "logits": logits}
    assert float(grasp_loss(exact, maps, labels, class_weight=2.0)) == pytest.approx(2 * float(ce))
    off = {"maps": maps + 0.5, "logits": logits}  # smooth-L1 of 0.5 = 0.125 per pixel, 4 maps
    assert float(grasp_loss(off, maps, labels, class_weight=0.0)) == pytest.approx(4 * 0.125)


def test_grasp_loss_per_sample():
    """reduction="none": one loss per sample; their mean is the batch loss without the
    grasp-pixel terms; with them each sample's terms are over its own grasp pixels."""
    torch.manual_seed(2)
    maps = torch.rand(3, 4, 8, 8)
    maps[:, 0] = (maps[:, 0] > 0.7).float()
    labels = torch.tensor([0, 2, 4])
    outputs = {"maps": torch.rand(3, 4, 8, 8), "logits": torch.randn(3, 5)}
    each = grasp_loss(outputs, maps, labels, class_weight=0.5, reduction="none")
    assert each.shape == (3,)
    assert float(each.mean()) == pytest.approx(float(grasp_loss(outputs, maps, labels, 0.5)))
    alone = [
        float(
            grasp_loss(
                {k: v[i : i + 1] for k, v in outputs.items()},
                maps[i : i + 1],
                labels[i : i + 1],
                0.5,
                2.0,
            )
        )
        for i in range(3)
    ]
    weighted = grasp_loss(outputs, maps, labels, 0.5, 2.0, reduction="none")
    assert weighted.tolist() == pytest.approx(alone)
    with pytest.raises(ValueError, match="reduction must be 'mean' or 'none'"):
        grasp_loss(outputs, maps, labels, reduction="sum")


def test_distillation_terms_vanish_for_identical_outputs():
    torch.manual_seed(1)
    model = GraspNet().eval()
    x = torch.randn(2, 4, 32, 32)
    with torch.no_grad():
        a = model(x, return_features=True)
        b = model(x + 0.5, return_features=True)
    assert float(distill_outputs(a, a)) == pytest.approx(0.0, abs=1e-6)
    assert float(pod_spatial(a["features"], a["features"])) == pytest.approx(0.0, abs=1e-6)
    assert float(pod_flat(a["embedding"], a["embedding"])) == pytest.approx(0.0, abs=1e-6)
    assert float(distill_outputs(b, a)) > 1e-4
    assert float(pod_spatial(b["features"], a["features"])) > 1e-4


def test_config_defaults_validation_and_quick():
    config = TrainConfig()
    assert (config.epochs, config.lr, config.lr_decay, config.batch_size) == (20, 5e-5, 0.9, 8)
    assert config.hyperparameters == {} and not config.quick
    assert TrainConfig(method="replay").hyperparameters == {"buffer_per_task": 20}
    quick = quick_config(TrainConfig(method="replay"))
    assert quick.quick and quick.size == 32 and quick.epochs == 1 and quick.method == "replay"
    assert TrainConfig.from_dict(quick.to_dict()) == quick
    with pytest.raises(JclError, match="unknown method 'foo'"):
        TrainConfig(method="foo")
    with pytest.raises(JclError, match="size must be a multiple of 4"):
        TrainConfig(size=30)
    with pytest.raises(JclError, match="--grid"):
        grid_values("1e2,abc")
    assert grid_values("1e2, 1e3") == (100.0, 1000.0)
    assert derive_seed(0, "a") == derive_seed(0, "a") != derive_seed(1, "a")


def test_dropout_is_one_independent_mask_per_map_head_and_off_by_default(torch_one_thread):
    import torch
    from jacquard_cl_gen.train.model import MAP_NAMES, GraspNet

    torch.manual_seed(0)
    model, plain = GraspNet(dropout=0.5), GraspNet()
    assert list(model.state_dict()) == list(
        plain.state_dict()
    )  # no new keys: checkpoints load either way
    assert all(isinstance(plain.dropouts[n], torch.nn.Identity) for n in MAP_NAMES)
    features = torch.ones(1, 32, 16, 16)
    masks = [model.dropouts[n](features) == 0 for n in MAP_NAMES]
    assert all(m.any() for m in masks) and not any(torch.equal(masks[0], m) for m in masks[1:])
    model.eval()
    assert all(torch.equal(model.dropouts[n](features), features) for n in MAP_NAMES)
