"""Reward networks: an ensemble of ``k`` members evaluated in one batched pass.

An ensemble network maps features ``(k, B, d)`` (one batch per member) or ``(B, d)`` (shared by
all members) to raw rewards ``(k, B)``; features are one step's, flat ``(d,)`` or frames
``(C, H, W)``. :class:`EnsembleMLP` is the paper's MuJoCo network (A.1: 2×64, leaky ReLU
α = 0.01), :class:`EnsembleCNN` its Atari network (A.2).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlhp.reward.config import REWARD_OUTPUTS


class EnsembleNetwork(nn.Module, ABC):
    """What :class:`rlhp.reward.model.EnsembleRewardModel` needs of a network: ``k`` members,
    ``forward`` from features ``(k, B, d)`` or ``(B, d)`` to raw rewards ``(k, B)``, and the L2
    penalty of the weights. A network may also have ``fused(in_mean, in_std, out_mean, out_std,
    reward_std, pessimism)`` returning a NumPy function of features (the per-step fast path)."""

    k: int

    @abstractmethod
    def l2(self) -> torch.Tensor: ...


class EnsembleMLP(EnsembleNetwork):
    """``k`` independent MLPs evaluated together; paper A.1: 2×64, leaky ReLU (α = 0.01).

    ``output="tanh"`` bounds each member's raw output to (−1, 1) before the normalisation, as
    PEBBLE's reward model does (Lee et al. 2021: 3×128, tanh)."""

    def __init__(
        self,
        k: int,
        in_dim: int,
        hidden: tuple[int, ...],
        slope: float,
        dropout: float,
        output: str = "linear",
    ) -> None:
        super().__init__()
        if output not in REWARD_OUTPUTS:  # nothing after the last layer (the paper) or tanh
            raise ValueError(f"unknown output {output!r}; choose from {', '.join(REWARD_OUTPUTS)}")
        self.k = k
        self.slope = slope
        self.dropout = dropout
        self.output = output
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
        if self.output == "tanh":
            x = torch.tanh(x)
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
        pessimism: float = 0.0,
    ) -> FusedMLP:
        """The normalised ensemble-mean r̂ as a NumPy function (see :class:`FusedMLP`)."""
        return FusedMLP(self, in_mean, in_std, out_mean, out_std, reward_std, pessimism)


class FusedMLP:
    """The ensemble mean of normalised members as one NumPy MLP (the per-step fast path).

    r̂ runs on every env step; for the few rows of one VecEnv step a torch call's overhead is
    most of the cost. So the members are laid side by side: one matmul per layer for the whole
    ensemble (block-diagonal after the first), the input standardisation folded into the first
    layer and the output normalisation and the mean over members into the last. Folding is
    done in float64, so it loses nothing; the layers are then float32. With a tanh output, or a
    pessimism λ > 0 (r̂ = the members' mean − λ × their standard deviation), the last layer stays
    one column per member, and the mean (and spread) come after it.
    """

    def __init__(
        self,
        net: EnsembleMLP,
        in_mean: torch.Tensor,
        in_std: torch.Tensor,
        out_mean: torch.Tensor,
        out_std: torch.Tensor,
        reward_std: float,
        pessimism: float = 0.0,
    ) -> None:
        k = net.k
        self.slope = net.slope
        self.tanh = net.output == "tanh"
        self.pessimism = pessimism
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
        if pessimism > 0:  # each member's normalised r̂, then their mean less λ spreads
            member = reward_std / os_
            if self.tanh:
                self.out_scale = member.astype(np.float32)
                self.out_offset = (-om * member).astype(np.float32)
            else:
                layers[-1] = (w_last * member[None, :], (b_last - om) * member)
        elif self.tanh:  # r̂ = tanh(raw) · scale − Σ mean_j · scale_j, after the last layer
            self.out_scale = scale.astype(np.float32)
            self.out_offset = np.float32(-(om * scale).sum())
        else:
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
        if self.pessimism > 0:
            members = np.tanh(x) * self.out_scale + self.out_offset if self.tanh else x
            return (members.mean(1) - self.pessimism * members.std(1)).astype(np.float32)
        if self.tanh:
            return (np.tanh(x) @ self.out_scale + self.out_offset).astype(np.float32)
        return x[:, 0].astype(np.float32)


# Paper A.2: "4 convolutional layers of size 7x7, 5x5, 3x3, and 3x3 with strides 3, 2, 1, 1,
# each having 16 filters, with leaky ReLU nonlinearities (α = 0.01). This is followed by a fully
# connected layer of size 64 and then a scalar output. All convolutional layers use batch norm
# and dropout with α = 0.5".
PAPER_CONVS: tuple[tuple[int, int], ...] = ((7, 3), (5, 2), (3, 1), (3, 1))
# MinAtar's 10×10 frames are too small for four convolutions: one 3×3, stride 1 (MinAtar's own
# baselines use the same single layer).
SMALL_CONVS: tuple[tuple[int, int], ...] = ((3, 1),)
CNN_FILTERS = 16
CNN_HIDDEN = 64
CNN_DROPOUT = 0.5


def convs_for(height: int, width: int) -> tuple[tuple[int, int], ...]:
    """The paper's convolutions where frames are large enough (Atari's 84×84), else one."""
    size = min(height, width)
    for kernel, stride in PAPER_CONVS:
        if size < kernel:
            return SMALL_CONVS
        size = (size - kernel) // stride + 1
    return PAPER_CONVS


class _MemberCNN(nn.Module):
    """One member: convolutions (batch norm, leaky ReLU, dropout), a hidden layer, r̂."""

    def __init__(
        self,
        frame_shape: tuple[int, int, int],
        convs: tuple[tuple[int, int], ...],
        filters: int,
        hidden: int,
        slope: float,
        dropout: float,
    ) -> None:
        super().__init__()
        self.slope = slope
        self.dropout = dropout
        c, h, w = frame_shape
        self.convs = nn.ModuleList()
        self.norms = nn.ModuleList()
        for kernel, stride in convs:
            self.convs.append(nn.Conv2d(c, filters, kernel, stride))
            self.norms.append(nn.BatchNorm2d(filters))
            c, h, w = filters, (h - kernel) // stride + 1, (w - kernel) // stride + 1
        self.flat = c * h * w
        self.hidden = nn.Linear(self.flat, hidden)
        self.out = nn.Linear(hidden, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for conv, norm in zip(self.convs, self.norms, strict=True):
            x = F.leaky_relu(norm(conv(x)), self.slope)
            if self.dropout > 0:
                x = F.dropout2d(x, self.dropout, self.training)
        x = F.leaky_relu(self.hidden(x.flatten(1)), self.slope)
        return self.out(x).squeeze(-1)


class EnsembleCNN(EnsembleNetwork):
    """``k`` CNNs over frames (paper A.2), evaluated member by member.

    Input: frames ``(B, C, H, W)`` (shared by all members) or ``(k, B, C, H, W)``; output raw
    rewards ``(k, B)``. Batch norm and dropout follow each convolution (paper A.2). Dropout drops
    whole feature maps (channel dropout, the usual form after a convolution): element-wise
    dropout draws a random number per activation, which on a CPU cost four times the
    convolutions themselves (measured on MinAtar's frames). The members are separate modules:
    one grouped convolution for the whole ensemble was 2–3× slower on the CPU (measured: the
    first Atari layer alone 19 ms for 16 frames, against 8 ms for all four layers of all three
    members one by one).
    """

    def __init__(
        self,
        k: int,
        frame_shape: tuple[int, int, int],
        convs: tuple[tuple[int, int], ...] | None = None,
        filters: int = CNN_FILTERS,
        hidden: int = CNN_HIDDEN,
        slope: float = 0.01,
        dropout: float = CNN_DROPOUT,
    ) -> None:
        super().__init__()
        self.k = k
        self.frame_shape = frame_shape
        self.convs_spec = convs if convs is not None else convs_for(*frame_shape[1:])
        self.members = nn.ModuleList(
            _MemberCNN(frame_shape, self.convs_spec, filters, hidden, slope, dropout)
            for _ in range(k)
        )
        self.dropout = dropout
        self.flat = self.members[0].flat

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x (B, C, H, W)`` or ``(k, B, C, H, W)`` → ``(k, B)``."""
        if x.dim() == 4:
            return torch.stack([m(x) for m in self.members])
        assert x.shape[0] == self.k, f"expected {self.k} members, got input {tuple(x.shape)}"
        return torch.stack([m(x[j]) for j, m in enumerate(self.members)])

    def fused(
        self,
        in_mean: torch.Tensor,
        in_std: torch.Tensor,
        out_mean: torch.Tensor,
        out_std: torch.Tensor,
        reward_std: float,
        pessimism: float = 0.0,
    ) -> FusedCNN:
        """The normalised ensemble-mean r̂ of frames as one inference pass (:class:`FusedCNN`)."""
        return FusedCNN(self, in_mean, in_std, out_mean, out_std, reward_std, pessimism)

    def l2(self) -> torch.Tensor:
        weights: list[torch.Tensor] = []
        for member in self.members:
            assert isinstance(member, _MemberCNN)
            layers: list[nn.Module] = [*member.convs, member.hidden, member.out]
            weights += [layer.weight for layer in layers]  # type: ignore[misc]
        return torch.stack([(w**2).sum() for w in weights]).sum()  # on the weights' device


def _fold_norm(
    conv: nn.Module, norm: nn.Module
) -> tuple[torch.Tensor, torch.Tensor, tuple[int, ...]]:
    """A convolution followed by inference-time batch norm as one convolution: its weights,
    bias and stride."""
    assert isinstance(conv, nn.Conv2d) and isinstance(norm, nn.BatchNorm2d)
    assert conv.bias is not None and norm.running_var is not None
    assert norm.running_mean is not None
    scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
    weight = conv.weight * scale[:, None, None, None]
    bias = (conv.bias - norm.running_mean) * scale + norm.bias
    return weight.detach().clone(), bias.detach().clone(), tuple(conv.stride)


class FusedCNN:
    """The ensemble mean of normalised CNN members for inference (the per-step fast path).

    What :meth:`EnsembleCNN.forward` computes in eval mode, in fewer operations: each batch norm
    folded into its convolution, the hidden layers as one batched matmul, and the output layer,
    the output normalisation and the mean over members as one contraction. Where the network
    has one convolution (MinAtar's), the members' convolutions, whose input they share, are one
    convolution with ``k`` times the filters: 0.08 ms for 8 frames against 0.24 ms one by one.
    The paper's four run member by member: its first layer as one was slower (Pong, 16 frames:
    3.8 ms against 2.5 ms; one thread of the 2-core machine, busy).
    """

    def __init__(
        self,
        net: EnsembleCNN,
        in_mean: torch.Tensor,
        in_std: torch.Tensor,
        out_mean: torch.Tensor,
        out_std: torch.Tensor,
        reward_std: float,
        pessimism: float = 0.0,
    ) -> None:
        members = [m for m in net.members if isinstance(m, _MemberCNN)]
        assert len(members) == net.k
        self.k = net.k
        self.slope = members[0].slope
        identity = bool((in_mean == 0).all() and (in_std == 1).all())  # frames: not standardised
        self.standardize = None if identity else (in_mean.detach(), in_std.detach())
        with torch.no_grad():
            self.layers = [
                [_fold_norm(c, n) for c, n in zip(m.convs, m.norms, strict=True)] for m in members
            ]
            self.shared: tuple[torch.Tensor, torch.Tensor, tuple[int, ...]] | None = None
            if len(self.layers[0]) == 1:  # MinAtar's network: one convolution for all members
                self.shared = (
                    torch.cat([layers[0][0] for layers in self.layers]),
                    torch.cat([layers[0][1] for layers in self.layers]),
                    self.layers[0][0][2],
                )
                self.layers = [[] for _ in members]
            self.hidden_w = torch.stack([m.hidden.weight.T for m in members]).clone()  # (k, f, h)
            self.hidden_b = torch.stack([m.hidden.bias for m in members])[:, None, :].clone()
            # Normalise each member, then the mean over members (less λ spreads, if pessimistic).
            self.pessimism = pessimism
            scale = reward_std / (out_std if pessimism > 0 else self.k * out_std)
            self.out_w = torch.stack([m.out.weight[0] for m in members]) * scale[:, None]
            out_b = (torch.stack([m.out.bias[0] for m in members]) - out_mean) * scale
            self.out_b = out_b if pessimism > 0 else out_b.sum()
        self.device = self.out_w.device

    @torch.inference_mode()
    def __call__(self, frames: np.ndarray) -> np.ndarray:
        """Frames ``(B, C, H, W)`` as the encoder gives them → normalised r̂ ``(B,)`` float32."""
        x = torch.as_tensor(frames, device=self.device)
        if self.standardize is not None:
            x = (x - self.standardize[0]) / self.standardize[1]
        parts = [x] * self.k
        if self.shared is not None:
            x = F.leaky_relu(F.conv2d(x, *self.shared), self.slope)
            parts = list(x.chunk(self.k, dim=1))
        flat = []
        for part, layers in zip(parts, self.layers, strict=True):
            for weight, bias, stride in layers:
                part = F.leaky_relu(F.conv2d(part, weight, bias, stride), self.slope)
            flat.append(part.flatten(1))
        h = F.leaky_relu(torch.baddbmm(self.hidden_b, torch.stack(flat), self.hidden_w), self.slope)
        if self.pessimism > 0:
            each = torch.einsum("kbh,kh->kb", h, self.out_w) + self.out_b[:, None]
            r = each.mean(0) - self.pessimism * each.std(0, correction=0)
        else:
            r = torch.einsum("kbh,kh->b", h, self.out_w) + self.out_b
        return r.float().cpu().numpy()


class _MemberMultiInput(nn.Module):
    """One member over a composite observation: a convolution trunk per picture (batch norm,
    leaky ReLU, channel dropout, as :class:`_MemberCNN`'s), its features joined with the flat
    ones, then the MLP's hidden layers and r̂."""

    def __init__(
        self,
        flat_dim: int,
        frames: tuple[tuple[int, int, int], ...],
        hidden: tuple[int, ...],
        slope: float,
        dropout: float,
        filters: int,
    ) -> None:
        super().__init__()
        self.flat_dim, self.frames, self.slope, self.dropout = flat_dim, frames, slope, dropout
        self.convs = nn.ModuleList()  # per picture, its convolutions
        self.norms = nn.ModuleList()  # and the batch norm after each
        joined = flat_dim
        for c, h, w in frames:
            convs, norms = nn.ModuleList(), nn.ModuleList()
            for kernel, stride in convs_for(h, w):
                convs.append(nn.Conv2d(c, filters, kernel, stride))
                norms.append(nn.BatchNorm2d(filters))
                c, h, w = filters, (h - kernel) // stride + 1, (w - kernel) // stride + 1
            self.convs.append(convs)
            self.norms.append(norms)
            joined += c * h * w
        dims = [joined, *hidden]
        self.hidden = nn.ModuleList(
            nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:], strict=True)
        )
        self.out = nn.Linear(dims[-1], 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        parts = [x[:, : self.flat_dim]]
        start = self.flat_dim
        for (c, h, w), convs, norms in zip(self.frames, self.convs, self.norms, strict=True):
            f = x[:, start : start + c * h * w].reshape(-1, c, h, w)
            start += c * h * w
            for conv, norm in zip(convs, norms, strict=True):  # type: ignore[call-overload]
                f = F.leaky_relu(norm(conv(f)), self.slope)
                if self.dropout > 0:
                    f = F.dropout2d(f, self.dropout, self.training)
            parts.append(f.flatten(1))
        joined = torch.cat(parts, dim=1)
        for layer in self.hidden:
            joined = F.leaky_relu(layer(joined), self.slope)
        return self.out(joined).squeeze(-1)

    def weights(self) -> list[torch.Tensor]:
        return [m.weight for m in self.modules() if isinstance(m, (nn.Conv2d, nn.Linear))]


class EnsembleMultiInput(EnsembleNetwork):
    """``k`` members over composite observations with pictures among their parts (a Dict of a
    camera image and a vector, say): the paper's CNN (A.2) on each picture, the MuJoCo MLP (A.1)
    on the joined features. Input: features ``(B, flat_dim + Σ C·H·W)``, the flat parts first and
    each picture's pixels after them (:class:`rlhp.reward.features.CompositeEncoder`), or
    ``(k, B, ...)`` one batch per member; output raw rewards ``(k, B)``."""

    def __init__(
        self,
        k: int,
        flat_dim: int,
        frames: tuple[tuple[int, int, int], ...],
        hidden: tuple[int, ...],
        slope: float = 0.01,
        dropout: float = 0.0,
        filters: int = CNN_FILTERS,
    ) -> None:
        super().__init__()
        self.k = k
        self.members = nn.ModuleList(
            _MemberMultiInput(flat_dim, frames, hidden, slope, dropout, filters) for _ in range(k)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:
            return torch.stack([m(x) for m in self.members])
        assert x.shape[0] == self.k, f"expected {self.k} members, got input {tuple(x.shape)}"
        return torch.stack([m(x[j]) for j, m in enumerate(self.members)])

    def l2(self) -> torch.Tensor:
        weights = [w for m in self.members for w in m.weights()]  # type: ignore[operator]
        return torch.stack([(w**2).sum() for w in weights]).sum()
