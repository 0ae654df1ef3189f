"""The learned reward r̂ (paper §2.2.3): interface, networks, data, loss and the one factory."""

from __future__ import annotations

import gymnasium as gym
import torch

from rlhp.config import RewardFitConfig
from rlhp.reward.data import PairTarget, PreferenceData
from rlhp.reward.features import FeatureEncoder
from rlhp.reward.losses import AdaptiveL2, preference_loss
from rlhp.reward.model import EnsembleRewardModel, FitResult, RewardModel
from rlhp.reward.nets import EnsembleMLP

__all__ = [
    "AdaptiveL2",
    "EnsembleMLP",
    "EnsembleRewardModel",
    "FeatureEncoder",
    "FitResult",
    "PairTarget",
    "PreferenceData",
    "RewardModel",
    "make_reward_model",
    "preference_loss",
]


def make_reward_model(
    observation_space: gym.Space,
    action_space: gym.Space,
    cfg: RewardFitConfig,
    reward_std: float = 1.0,
    seed: int = 0,
) -> RewardModel:
    """The reward model for these spaces: the one place that chooses the network.

    Input shapes come from the spaces. Today every space gets the paper's MuJoCo MLP (A.1) on
    flat features; image observations will get the paper's CNN (A.2) here.

    Raises:
        TypeError: a space the reward networks cannot take.
    """
    encoder = FeatureEncoder(observation_space, action_space)
    torch.manual_seed(seed)  # the members' initial weights
    net = EnsembleMLP(
        cfg.ensemble_size, encoder.dim, tuple(cfg.hidden), cfg.leaky_relu_slope, cfg.dropout
    )
    return EnsembleRewardModel(net, encoder, cfg, reward_std, seed)
