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


# SB3's NatureCNN takes pictures of at least 36×36 (8×8 stride 4, 4×4 stride 2, 3×3).
NATURE_CNN_MIN = 36


class PartsExtractor(BaseFeaturesExtractor):
    """SB3's ``CombinedExtractor`` for ``MultiInputPolicy`` (a CNN per picture, the other parts
    flattened, joined), except that pictures smaller than ``NatureCNN`` takes get
    :class:`SmallFrameCNN`. rlhp gives it to the agent only where a Dict holds such a picture."""

    def __init__(self, observation_space: gym.spaces.Dict, cnn_output_dim: int = 256) -> None:
        from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space
        from stable_baselines3.common.torch_layers import NatureCNN

        super().__init__(observation_space, features_dim=1)
        extractors: dict[str, nn.Module] = {}
        total = 0
        for key, sub in observation_space.spaces.items():
            if is_image_space(sub):
                assert isinstance(sub, gym.spaces.Box)
                small = min(sub.shape[1:]) < NATURE_CNN_MIN  # channels first (VecTransposeImage)
                cls = SmallFrameCNN if small else NatureCNN
                extractors[key] = cls(sub, features_dim=cnn_output_dim)
                total += cnn_output_dim
            else:
                extractors[key] = nn.Flatten()
                total += get_flattened_obs_dim(sub)
        self.extractors = nn.ModuleDict(extractors)
        self._features_dim = total

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([f(observations[k]) for k, f in self.extractors.items()], dim=1)


def needs_parts_extractor(space: gym.Space) -> bool:
    """Whether a Dict holds a picture too small for SB3's own ``CombinedExtractor``."""
    from stable_baselines3.common.preprocessing import is_image_space

    if not isinstance(space, gym.spaces.Dict):
        return False
    for s in space.spaces.values():
        if is_image_space(s) and s.shape is not None:
            size = min(s.shape[:2] if s.shape[-1] in (1, 3, 4) else s.shape[1:])
            if size < NATURE_CNN_MIN:
                return True
    return False
