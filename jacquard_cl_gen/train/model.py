"""GR-ConvNet ("grconvnet3" layout) with the paper's class head.

Input (B, 4, S, S) float32: depth, R, G, B normalised as in
``grasp-conventions.md``; S a multiple of 4. Outputs, at the same size S:
quality, cos 2φ, sin 2φ and width maps (B, 1, S, S) and class logits (B, C).

The class head follows the build's scenario (``docs/scenarios.md``): one head over every
class (the paper), one head whose units of classes not yet seen are masked (class-incremental:
:meth:`GraspNet.set_active_classes`, as Avalanche's ``IncrementalClassifier(masking=True)``),
or one head per task picked by the task id (``task_heads``, as Avalanche's
``MultiHeadClassifier``), each masked to its task's classes.
"""

from typing import Dict, List, Optional, Sequence

import torch
from torch import nn
import torch.nn.functional as F

MAP_NAMES = ("quality", "cos", "sin", "width")
# Intermediate outputs returned with ``return_features=True`` (PodNet's POD-spatial layers).
FEATURE_NAMES = ("conv1", "conv2", "conv3", "res1", "res3", "res5", "deconv1", "deconv2")
#: The logit of a masked class unit (Avalanche's ``mask_value``): finite, so that softmax gives
#: it exactly 0 and the distillation terms stay finite, and no gradient reaches the unit.
MASK_VALUE = -1000.0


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
    task_heads : sequence of sequence of int, optional
        Multi-head: one class head per task, each given the labels of its task's classes (in
        the order of the task heads: head ``k`` is the ``k``-th task of the run's order). The
        heads are ``classifiers.<k>`` in the state dict instead of ``classifier``; the forward
        pass takes the head of each sample (``task=``).
    """

    def __init__(
        self,
        n_classes: int = 5,
        in_channels: int = 4,
        dropout: float = 0.0,
        task_heads: Optional[Sequence[Sequence[int]]] = None,
    ):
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
        if task_heads is None:
            self.classifier = nn.Linear(128, n_classes)
        else:
            self.classifiers = nn.ModuleList(nn.Linear(128, n_classes) for _ in task_heads)
        self.n_classes = int(n_classes)
        self.task_heads = None if task_heads is None else [list(h) for h in task_heads]
        # the active classes of the single head (None = all) and the head of a batch without
        # ``task=``: plain attributes, not buffers, so the state-dict keys do not change
        self.active_classes: Optional[List[int]] = None
        self.current_head = 0
        # speed switches (train/speed.py): bf16 autocast inside forward, NHWC input
        self.autocast_dtype = None
        self.channels_last = False
        for module in self.modules():
            if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
                nn.init.xavier_uniform_(module.weight, gain=1)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)

    def set_active_classes(self, classes: Optional[Sequence[int]]) -> None:
        """Mask the single head's units of every class not in ``classes`` (None = none masked)."""
        self.active_classes = None if classes is None else sorted(int(c) for c in classes)

    def forward(
        self, x: torch.Tensor, return_features: bool = False, task=None
    ) -> Dict[str, torch.Tensor]:
        """Run the network.

        Parameters
        ----------
        x : (B, 4, S, S) float32
        task : int or (B,) int64 tensor, optional
            Multi-head models: the head of the batch or of each sample (default
            :attr:`current_head`); ignored by a single-head model.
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
            return self._forward(x, return_features, task)
        with torch.autocast(x.device.type, dtype=self.autocast_dtype):
            out = self._forward(x, return_features, task)
        # losses, decoding and distillation see float32 whatever the compute precision
        return {
            k: ([f.float() for f in v] if isinstance(v, list) else v.float())
            for k, v in out.items()
        }

    def _logits(self, embedding: torch.Tensor, task) -> torch.Tensor:
        """Class logits (B, C) of the head(s) in use, masked units at :data:`MASK_VALUE`."""
        if self.task_heads is None:
            logits = self.classifier(embedding)
            allowed = None if self.active_classes is None else [self.active_classes]
            heads = torch.zeros(len(embedding), dtype=torch.int64, device=embedding.device)
        else:
            task = self.current_head if task is None else task
            heads = torch.as_tensor(task, dtype=torch.int64, device=embedding.device)
            heads = heads.expand(len(embedding)) if heads.ndim == 0 else heads
            every = torch.stack([head(embedding) for head in self.classifiers], dim=1)
            logits = every[torch.arange(len(embedding), device=embedding.device), heads]
            allowed = self.task_heads
        if allowed is None:
            return logits
        keep = torch.zeros(len(allowed), self.n_classes, dtype=torch.bool, device=logits.device)
        for k, classes in enumerate(allowed):
            keep[k, list(classes)] = True
        return logits.masked_fill(~keep[heads], MASK_VALUE)

    def _forward(self, x, return_features: bool, task=None) -> Dict[str, torch.Tensor]:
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
        logits = self._logits(embedding, task)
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
