"""HandPoseNet: a compact CNN that regresses the 21 hand joints from a normalised depth crop.

The design follows DeepPrior (M. Oberweger, P. Wohlhart, V. Lepetit, "Hands Deep in Deep Learning
for Hand Pose Estimation", CVWW 2015) and DeepPrior++ (M. Oberweger, V. Lepetit, "DeepPrior++:
Improving Fast and Accurate 3D Hand Pose Estimation", ICCVW 2017):

- input: the depth crop of a metric cube around the hand's centre of mass, normalised to [-1, 1]
  (``preprocess.crop``);
- a small residual CNN (DeepPrior++ replaced DeepPrior's plain conv net by ResNet blocks), here
  four stride-2 stages (96 -> 48 -> 24 -> 12 -> 6 pixels, 16..128 channels), a 1x1 reduction and
  one fully connected layer;
- the *prior*: a linear bottleneck of ``prior_dim`` (30) units followed by a linear layer to the
  63 joint coordinates, initialised with the PCA of the training poses (``init_prior``), so that
  the network predicts pose-space coefficients and the output stays close to plausible hands;
- the output: the 21 joints (MANO order, docs/contracts.md §4) as 3D offsets from the cube centre in
  units of half the cube edge; ``Crop.to_camera`` gives metres in the camera optical frame.

Why not 2.5D heatmaps (Iqbal et al., ECCV 2018): per-joint heatmaps need a decoder at a useful
resolution (21 maps of 24x24 or more), several times the compute of direct regression, and on a
2-core CPU they would blow the 10 ms/frame budget; DeepPrior++ reaches 8.0 mm on ICVL and 12.3 mm
on NYU with direct regression, and our synthetic domain is far narrower than those datasets.

About 35 M multiply-accumulates and 1.6 M parameters (6.5 MB float32): ~2 ms per crop on one core.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

N_JOINTS = 21


def default_config() -> dict:
    return {
        "size": 96,
        "channels": [16, 32, 64, 128],
        "reduce": 48,
        "fc": 512,
        "prior_dim": 30,
        "n_joints": N_JOINTS,
        "dropout": 0.1,
    }


class ResBlock(nn.Module):
    """Basic residual block (He et al. 2016): two 3x3 convs, stride on the first, 1x1 projection."""

    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.c1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.b1 = nn.BatchNorm2d(cout)
        self.c2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.b2 = nn.BatchNorm2d(cout)
        self.proj = None
        if stride != 1 or cin != cout:
            self.proj = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.act(self.b1(self.c1(x)))
        y = self.b2(self.c2(y))
        return self.act(y + (x if self.proj is None else self.proj(x)))


class HandPoseNet(nn.Module):
    """(B, 1, S, S) normalised depth crops -> (B, 21, 3) normalised joint offsets (see module doc)."""

    def __init__(self, config: dict | None = None):
        super().__init__()
        cfg = {**default_config(), **(config or {})}
        unknown = set(cfg) - set(default_config())
        if unknown:
            raise ValueError(f"unknown HandPoseNet config keys: {sorted(unknown)}")
        self.config = cfg
        s, ch = int(cfg["size"]), [int(c) for c in cfg["channels"]]
        if s % 16:
            raise ValueError(f"crop size must be a multiple of 16, got {s}")
        self.stem = nn.Sequential(nn.Conv2d(1, ch[0], 5, 2, 2, bias=False), nn.BatchNorm2d(ch[0]), nn.ReLU(True))
        blocks = [ResBlock(ch[i], ch[i + 1], 2) for i in range(len(ch) - 1)]
        self.features = nn.Sequential(*blocks)
        side = s // 2 ** len(ch)
        self.reduce = nn.Sequential(
            nn.Conv2d(ch[-1], cfg["reduce"], 1, bias=False), nn.BatchNorm2d(cfg["reduce"]), nn.ReLU(True)
        )
        self.fc = nn.Sequential(
            nn.Flatten(), nn.Linear(cfg["reduce"] * side * side, cfg["fc"]), nn.ReLU(True), nn.Dropout(cfg["dropout"])
        )
        self.bottleneck = nn.Linear(cfg["fc"], cfg["prior_dim"])
        self.prior = nn.Linear(cfg["prior_dim"], cfg["n_joints"] * 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.fc(self.reduce(self.features(self.stem(x))))
        return self.prior(self.bottleneck(f)).view(-1, self.config["n_joints"], 3)

    @torch.no_grad()
    def init_prior(self, targets: np.ndarray) -> None:
        """DeepPrior's pose prior: the last layer = the PCA basis (``prior_dim`` components) and mean of
        the training targets (N, 21, 3), so the bottleneck holds (scaled) PCA coefficients."""
        y = np.asarray(targets, np.float64).reshape(len(targets), -1)
        mean = y.mean(0)
        _, sv, vt = np.linalg.svd(y - mean, full_matrices=False)
        k = self.prior.in_features
        basis = vt[:k] * (sv[:k, None] / np.sqrt(len(y)))  # unit-variance coefficients
        w = np.zeros((y.shape[1], k))
        w[:, : basis.shape[0]] = basis.T
        self.prior.weight.copy_(torch.as_tensor(w, dtype=torch.float32))
        self.prior.bias.copy_(torch.as_tensor(mean, dtype=torch.float32))


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
