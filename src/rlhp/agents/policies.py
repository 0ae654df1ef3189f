"""Policy networks of rlhp's own, for Stable-Baselines3 (named in presets as ``module:Class``)."""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class SmallFrameCNN(BaseFeaturesExtractor):
    """Features of small frames (MinAtar's 10×10 grid): one 3×3 convolution with 16 filters and
    a ReLU, then a 128-unit layer, as in MinAtar's own baselines (Young & Tian 2019). SB3's
    ``NatureCNN`` needs frames of at least 36×36."""

    def __init__(self, observation_space: gym.spaces.Box, features_dim: int = 128) -> None:
        super().__init__(observation_space, features_dim)
        c, h, w = observation_space.shape
        self.net = nn.Sequential(
            nn.Conv2d(c, 16, kernel_size=3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(16 * (h - 2) * (w - 2), features_dim),
            nn.ReLU(),
        )

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.net(observations.float())
