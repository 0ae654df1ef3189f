"""Reward networks: an ensemble of ``k`` members evaluated in one batched pass.

An ensemble network maps features ``(k, B, d)`` (one batch per member) or ``(B, d)`` (shared by
all members) to raw rewards ``(k, B)``. :class:`EnsembleMLP` is the paper's MuJoCo network
(A.1: 2×64, leaky ReLU α = 0.01); a CNN for pixels (A.2) is another implementation of the same
contract.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


class EnsembleNetwork(nn.Module, ABC):
    """What :class:`rlhp.reward.model.EnsembleRewardModel` needs of a network: ``k`` members,
    ``forward`` from features ``(k, B, d)`` or ``(B, d)`` to raw rewards ``(k, B)``, and the L2
    penalty of the weights. A network may also have ``fused(in_mean, in_std, out_mean, out_std,
    reward_std)`` returning a NumPy function of features (the per-step fast path)."""

    k: int

    @abstractmethod
    def l2(self) -> torch.Tensor: ...


class EnsembleMLP(EnsembleNetwork):
    """``k`` independent MLPs evaluated together; paper A.1: 2×64, leaky ReLU (α = 0.01)."""

    def __init__(
        self, k: int, in_dim: int, hidden: tuple[int, ...], slope: float, dropout: float
    ) -> None:
        super().__init__()
        self.k = k
        self.slope = slope
        self.dropout = dropout
        dims = [in_dim, *hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for d_in, d_out in zip(dims[:-1], dims[1:], strict=True):
            bound = 1.0 / math.sqrt(d_in)  # the same scale as torch.nn.Linear's default
            self.weights.append(nn.Parameter(torch.empty(k, d_in, d_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(k, 1, d_out).uniform_(-bound, bound)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x (k, B, in)`` or ``(B, in)`` (shared by all members) → ``(k, B)``."""
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.k, -1, -1)
        assert x.shape[0] == self.k, f"expected {self.k} members, got input {tuple(x.shape)}"
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = F.leaky_relu(x, self.slope)
                if self.dropout > 0:
                    x = F.dropout(x, self.dropout, self.training)
        return x.squeeze(-1)

    def l2(self) -> torch.Tensor:
        total = (self.weights[0] ** 2).sum()
        for w in list(self.weights)[1:]:
            total = total + (w**2).sum()
        return total

    def fused(
        self,
        in_mean: torch.Tensor,
        in_std: torch.Tensor,
        out_mean: torch.Tensor,
        out_std: torch.Tensor,
        reward_std: float,
    ) -> FusedMLP:
        """The normalised ensemble-mean r̂ as a NumPy function (see :class:`FusedMLP`)."""
        return FusedMLP(self, in_mean, in_std, out_mean, out_std, reward_std)


class FusedMLP:
    """The ensemble mean of normalised members as one NumPy MLP (the per-step fast path).

    r̂ runs on every env step; for the few rows of one VecEnv step a torch call's overhead is
    most of the cost. So the members are laid side by side: one matmul per layer for the whole
    ensemble (block-diagonal after the first), the input standardisation folded into the first
    layer and the output normalisation and the mean over members into the last. Folding is
    done in float64, so it loses nothing; the layers are then float32.
    """

    def __init__(
        self,
        net: EnsembleMLP,
        in_mean: torch.Tensor,
        in_std: torch.Tensor,
        out_mean: torch.Tensor,
        out_std: torch.Tensor,
        reward_std: float,
    ) -> None:
        k = net.k
        self.slope = net.slope
        ws = [w.detach().double().numpy() for w in net.weights]  # (k, d_in, d_out)
        bs = [b.detach().double().numpy()[:, 0, :] for b in net.biases]  # (k, d_out)
        m, s = in_mean.double().numpy(), in_std.double().numpy()
        om, os_ = out_mean.double().numpy(), out_std.double().numpy()
        layers = []
        for i, (w, b) in enumerate(zip(ws, bs, strict=True)):
            d_in, d_out = w.shape[1:]
            if i == 0:
                # ((x − m) / s) @ W + b  =  x @ (W / s) + (b − (m / s) @ W), for every member.
                scaled = w / s[None, :, None]
                fused_w = np.concatenate(list(scaled), axis=1)  # (d, k·d_out)
                fused_b = np.concatenate([b[j] - (m / s) @ w[j] for j in range(k)])
            else:
                fused_w = np.zeros((k * d_in, k * d_out))
                for j in range(k):
                    fused_w[j * d_in : (j + 1) * d_in, j * d_out : (j + 1) * d_out] = w[j]
                fused_b = b.reshape(-1)
            layers.append((fused_w, fused_b))
        # Last layer: mean over members of (raw_j − mean_j) / std_j · reward_std.
        scale = reward_std / (k * os_)  # (k,)
        w_last, b_last = layers[-1]
        layers[-1] = (
            (w_last * scale[None, :]).sum(1, keepdims=True),
            np.array([float(((b_last - om) * scale).sum())]),
        )
        self.layers = [(w.astype(np.float32), b.astype(np.float32)) for w, b in layers]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Features ``(B, d)`` → r̂ ``(B,)`` float32."""
        slope = self.slope
        last = len(self.layers) - 1
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < last:
                x = np.maximum(x, slope * x) if 0 <= slope <= 1 else np.where(x > 0, x, slope * x)
        return x[:, 0].astype(np.float32)
