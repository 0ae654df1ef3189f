"""The learned reward r̂ (paper §2.2.3): interface, networks, data, loss and the one factory."""

from __future__ import annotations

import gymnasium as gym
import torch

from rlhp.core.layout import ObsLayout
from rlhp.reward.config import REWARD_INPUTS, RewardFitConfig
from rlhp.reward.data import PairTarget, PreferenceData
from rlhp.reward.features import CompositeEncoder, FeatureEncoder, FrameEncoder, is_image_space
from rlhp.reward.losses import AdaptiveL2, preference_loss
from rlhp.reward.model import EnsembleRewardModel, FitResult, RewardModel
from rlhp.reward.nets import EnsembleCNN, EnsembleMLP, EnsembleMultiInput, EnsembleNetwork

__all__ = [
    "AdaptiveL2",
    "CompositeEncoder",
    "EnsembleCNN",
    "EnsembleMLP",
    "EnsembleMultiInput",
    "EnsembleRewardModel",
    "FeatureEncoder",
    "FrameEncoder",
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
    device: str = "cpu",
) -> RewardModel:
    """The reward model for these spaces: the one place that chooses the network.

    Input shapes come from the spaces. Frames (a ``(C, H, W)`` integer Box: Atari's stacked
    grayscale, MinAtar's grid) get the paper's CNN on the observation alone (A.2; one
    convolution for frames too small for four); every other space the paper's MuJoCo MLP (A.1)
    on flat ``obs ‖ action`` features. Composite observations (a ``Dict`` of parts, kept as flat
    rows: :mod:`rlhp.envs.observations`) get the MLP on their parts, one-hot where discrete, and a
    CNN per picture among them (:class:`EnsembleMultiInput`). ``cfg.inputs`` overrides whether
    the action is an input (for frames, as constant planes: :class:`FrameEncoder`).

    Raises:
        TypeError: a space the reward networks cannot take.
    """
    if cfg.inputs is not None and cfg.inputs not in REWARD_INPUTS:
        raise ValueError(f"reward inputs must be obs or obs+action, got {cfg.inputs!r}")
    # The members' initial weights come from ``seed``, on a generator of their own: the global one
    # (the policy's) is left as it was.
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        net: EnsembleNetwork
        encoder: FeatureEncoder | FrameEncoder | CompositeEncoder
        layout = ObsLayout.of(observation_space)
        if layout is not None:
            encoder = CompositeEncoder(layout, action_space, cfg.inputs != "obs")
        elif is_image_space(observation_space):
            encoder = FrameEncoder(observation_space, action_space, cfg.inputs == "obs+action")
        else:
            encoder = FeatureEncoder(observation_space, action_space, cfg.inputs != "obs")
        if isinstance(encoder, FrameEncoder):
            c, h, w = encoder.shape
            net = EnsembleCNN(cfg.ensemble_size, (c, h, w), slope=cfg.leaky_relu_slope)
        elif isinstance(encoder, CompositeEncoder) and encoder.images:
            net = EnsembleMultiInput(
                cfg.ensemble_size,
                encoder.flat_dim,
                encoder.frames,
                tuple(cfg.hidden),
                cfg.leaky_relu_slope,
                cfg.dropout,
            )
        else:  # vectors, a composite's without pictures too
            net = EnsembleMLP(
                cfg.ensemble_size,
                encoder.dim,
                tuple(cfg.hidden),
                cfg.leaky_relu_slope,
                cfg.dropout,
                cfg.output,
            )
        return EnsembleRewardModel(net, encoder, cfg, reward_std, seed, device)
