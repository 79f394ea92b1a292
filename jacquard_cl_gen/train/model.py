"""GR-ConvNet ("grconvnet3" layout) with the paper's class head.

Input (B, 4, S, S) float32: depth, R, G, B normalised as in
``grasp-conventions.md``; S a multiple of 4. Outputs, at the same size S:
quality, cos 2φ, sin 2φ and width maps (B, 1, S, S) and class logits (B, C).
"""

from typing import Dict, List

import torch
from torch import nn
import torch.nn.functional as F

MAP_NAMES = ("quality", "cos", "sin", "width")
# Intermediate outputs returned with ``return_features=True`` (PodNet's POD-spatial layers).
FEATURE_NAMES = ("conv1", "conv2", "conv3", "res1", "res3", "res5", "deconv1", "deconv2")


def _conv_bn(conv: nn.Module, channels: int) -> nn.Sequential:
    return nn.Sequential(conv, nn.BatchNorm2d(channels), nn.ReLU(inplace=True))


class ResidualBlock(nn.Module):
    """conv 3×3 → BN → ReLU → conv 3×3 → BN, plus the input (no ReLU after the sum)."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, 3, padding=1)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        return self.bn2(self.conv2(y)) + x


class GraspNet(nn.Module):
    """GR-ConvNet with a class head on the last residual block.

    Parameters
    ----------
    n_classes : int
        Outputs of the class head (5 on the benchmark).
    in_channels : int
        4 (depth, R, G, B).
    dropout : float
        Dropout probability before each map head (0 = none). As GR-ConvNet, each of
        the four heads has its own dropout (an independent mask per head); dropout
        has no parameters, so the state-dict keys do not depend on it.
    """

    def __init__(self, n_classes: int = 5, in_channels: int = 4, dropout: float = 0.0):
        super().__init__()
        self.conv1 = _conv_bn(nn.Conv2d(in_channels, 32, 9, stride=1, padding=4), 32)
        self.conv2 = _conv_bn(nn.Conv2d(32, 64, 4, stride=2, padding=1), 64)
        self.conv3 = _conv_bn(nn.Conv2d(64, 128, 4, stride=2, padding=1), 128)
        self.res = nn.ModuleList(ResidualBlock(128) for _ in range(5))
        self.deconv1 = _conv_bn(
            nn.ConvTranspose2d(128, 64, 4, stride=2, padding=1, output_padding=1), 64
        )
        self.deconv2 = _conv_bn(
            nn.ConvTranspose2d(64, 32, 4, stride=2, padding=2, output_padding=1), 32
        )
        self.deconv3 = nn.ConvTranspose2d(32, 32, 9, stride=1, padding=4)
        self.heads = nn.ModuleDict({name: nn.Conv2d(32, 1, 2) for name in MAP_NAMES})
        self.dropouts = nn.ModuleDict(
            {name: nn.Dropout(dropout) if dropout > 0 else nn.Identity() for name in MAP_NAMES}
        )
        self.classifier = nn.Linear(128, n_classes)
        # speed switches (train/speed.py): bf16 autocast inside forward, NHWC input
        self.autocast_dtype = None
        self.channels_last = False
        for module in self.modules():
            if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
                nn.init.xavier_uniform_(module.weight, gain=1)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)

    def forward(self, x: torch.Tensor, return_features: bool = False) -> Dict[str, torch.Tensor]:
        """Run the network.

        Parameters
        ----------
        x : (B, 4, S, S) float32
        return_features : bool
            Also return ``features`` (a list of the :data:`FEATURE_NAMES` maps,
            (B, C_l, H_l, W_l)) and ``embedding`` (B, 128), the pooled last
            residual block.

        Returns
        -------
        dict
            ``maps`` (B, 4, S, S) in :data:`MAP_NAMES` order, each map also
            under its name as (B, 1, S, S), ``logits`` (B, C), and the
            features when asked.
        """
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        if self.autocast_dtype is None:
            return self._forward(x, return_features)
        with torch.autocast(x.device.type, dtype=self.autocast_dtype):
            out = self._forward(x, return_features)
        # losses, decoding and distillation see float32 whatever the compute precision
        return {
            k: ([f.float() for f in v] if isinstance(v, list) else v.float())
            for k, v in out.items()
        }

    def _forward(self, x: torch.Tensor, return_features: bool) -> Dict[str, torch.Tensor]:
        features: List[torch.Tensor] = []
        h = self.conv1(x)
        features.append(h)
        h = self.conv2(h)
        features.append(h)
        h = self.conv3(h)
        features.append(h)
        for i, block in enumerate(self.res):
            h = block(h)
            if i in (0, 2, 4):
                features.append(h)
        embedding = h.mean(dim=(2, 3))
        logits = self.classifier(embedding)
        h = self.deconv1(h)
        features.append(h)
        h = self.deconv2(h)
        features.append(h)
        h = self.deconv3(h)
        maps = torch.cat([self.heads[name](self.dropouts[name](h)) for name in MAP_NAMES], dim=1)
        out = {"maps": maps, "logits": logits}
        out.update({name: maps[:, i : i + 1] for i, name in enumerate(MAP_NAMES)})
        if return_features:
            out["features"] = features
            out["embedding"] = embedding
        return out


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
