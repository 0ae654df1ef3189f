"""The reward model: an ensemble of networks r̂(o, a) fitted to judgements (paper §2.2.3).

All members live in one module with stacked weights, so r̂ for a whole VecEnv step, for every
member, is one batched forward pass (``torch.baddbmm``) rather than a loop over members or
observations.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlhp.config import RewardFitConfig
from rlhp.segments import Segment

# Judgement -> probability that the left segment is preferred (paper §2.2.3: μ over {1, 2};
# "equal" is the uniform μ = (½, ½); "incomparable" is not used for fitting).
JUDGEMENT_MU = {"left": 1.0, "right": 0.0, "equal": 0.5}


class FeatureEncoder:
    """Turns observations and actions from Gymnasium spaces into flat float features."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.obs_shape = tuple(observation_space.shape)
        self.obs_dim = int(np.prod(self.obs_shape))
        if isinstance(action_space, gym.spaces.Discrete):
            self.n_actions: int | None = int(action_space.n)
            self.act_dim = self.n_actions
        elif isinstance(action_space, gym.spaces.Box):
            self.n_actions = None
            self.act_dim = int(np.prod(action_space.shape))
        else:
            raise TypeError(f"unsupported action space for the reward model: {action_space}")
        self.dim = self.obs_dim + self.act_dim

    def numpy(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The same features as :meth:`__call__`, as a NumPy array (the per-step fast path)."""
        obs = np.asarray(obs, dtype=np.float32)
        lead = obs.shape[: obs.ndim - len(self.obs_shape)]
        o = obs.reshape(*lead, self.obs_dim)
        if self.n_actions is not None:
            a = np.eye(self.n_actions, dtype=np.float32)[np.asarray(actions, dtype=np.int64)]
        else:
            a = np.asarray(actions, dtype=np.float32)
        return np.concatenate([o, a.reshape(*lead, self.act_dim)], axis=-1)

    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        """``obs (..., *obs_shape)``, ``actions (..., *act_shape)`` → ``(..., dim)`` float32."""
        obs = np.asarray(obs, dtype=np.float32)
        lead = obs.shape[: obs.ndim - len(self.obs_shape)]
        o = torch.as_tensor(obs).reshape(*lead, self.obs_dim)
        if self.n_actions is not None:
            a = F.one_hot(torch.as_tensor(np.asarray(actions, dtype=np.int64)), self.n_actions)
            a = a.reshape(*lead, self.n_actions).float()
        else:
            a = torch.as_tensor(np.asarray(actions, dtype=np.float32)).reshape(*lead, self.act_dim)
        return torch.cat([o, a], dim=-1)


class EnsembleMLP(nn.Module):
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
        return sum((w**2).sum() for w in self.weights)


def preference_loss(
    returns_left: torch.Tensor,
    returns_right: torch.Tensor,
    mu_left: torch.Tensor,
    random_answer_prob: float,
) -> torch.Tensor:
    """Bradley–Terry cross-entropy with a chance that the teacher answered at random.

    ``P̂[σ¹ ≻ σ²] = (1 − ε) · σ(R̂¹ − R̂²) + ε/2`` and the loss is
    ``−(μ₁ log P̂[σ¹ ≻ σ²] + μ₂ log P̂[σ² ≻ σ¹])`` averaged over pairs (paper §2.2.3; ε = 0.1).
    Inputs may carry a leading member dimension; the mean is over everything.
    """
    z = returns_left - returns_right
    eps = random_answer_prob
    if eps > 0:
        log_half_eps = math.log(eps / 2)
        log_p_left = torch.logaddexp(math.log1p(-eps) + F.logsigmoid(z), torch.tensor(log_half_eps))
        log_p_right = torch.logaddexp(
            math.log1p(-eps) + F.logsigmoid(-z), torch.tensor(log_half_eps)
        )
    else:
        log_p_left, log_p_right = F.logsigmoid(z), F.logsigmoid(-z)
    return -(mu_left * log_p_left + (1 - mu_left) * log_p_right).mean()


class AdaptiveL2:
    """Keeps validation loss within ``band`` × training loss by scaling the L2 weight.

    Paper §2.2.3: "ℓ2 regularization ... adapted to keep the validation loss between 1.1 and 1.5
    times the training loss". Too high a ratio means overfitting: more weight decay.
    """

    def __init__(
        self,
        value: float,
        band: tuple[float, float] = (1.1, 1.5),
        factor: float = 1.5,
        bounds: tuple[float, float] = (1e-7, 10.0),
    ) -> None:
        self.value = value
        self.band = band
        self.factor = factor
        self.bounds = bounds

    def update(self, train_loss: float, val_loss: float) -> float:
        if self.value <= 0 or not (train_loss > 0 and math.isfinite(val_loss)):
            return self.value
        ratio = val_loss / train_loss
        if ratio > self.band[1]:
            self.value = min(self.value * self.factor, self.bounds[1])
        elif ratio < self.band[0]:
            self.value = max(self.value / self.factor, self.bounds[0])
        return self.value


@dataclass
class FitResult:
    train_loss: float
    val_loss: float
    val_accuracy: float
    l2: float
    n_train: int
    n_val: int
    steps: int


@dataclass
class PreferenceData:
    """Labelled pairs as stacked arrays (all segments of a run have one length)."""

    obs_left: np.ndarray
    act_left: np.ndarray
    obs_right: np.ndarray
    act_right: np.ndarray
    mu_left: np.ndarray
    true_left: np.ndarray
    true_right: np.ndarray
    is_val: np.ndarray

    @classmethod
    def build(
        cls,
        pairs: list[tuple[Segment, Segment, str, int]],
        val_fraction: float,
    ) -> PreferenceData:
        """``pairs``: (left, right, judgement, query_id); "incomparable" ones are dropped.

        Each label's train/validation assignment is a fixed function of its query id, so it
        never changes between fits or processes (no validation label ever leaks into training).
        """
        usable = [p for p in pairs if p[2] in JUDGEMENT_MU]
        if not usable:
            raise ValueError("no usable labels")

        def stack(idx: int, attr: str) -> np.ndarray:
            return np.stack([getattr(p[idx], attr) for p in usable])

        qid = np.array([p[3] for p in usable], dtype=np.uint64)
        # A multiplicative hash of the query id, uniform in [0, 1).
        u = ((qid * np.uint64(2654435761)) % np.uint64(2**32)).astype(np.float64) / 2**32
        return cls(
            obs_left=stack(0, "obs"),
            act_left=stack(0, "actions"),
            obs_right=stack(1, "obs"),
            act_right=stack(1, "actions"),
            mu_left=np.array([JUDGEMENT_MU[p[2]] for p in usable], dtype=np.float32),
            true_left=np.array([p[0].true_return for p in usable], dtype=np.float32),
            true_right=np.array([p[1].true_return for p in usable], dtype=np.float32),
            is_val=u < val_fraction,
        )

    def __len__(self) -> int:
        return len(self.mu_left)


class RewardModel:
    """An ensemble of reward networks with per-member normalisation (paper §2.2.3, A.1).

    Args:
        observation_space, action_space: the env's spaces; input shapes come from them.
        cfg: fitting hyperparameters (paper defaults).
        reward_std: the standard deviation each member's output is normalised to (1 for
            MuJoCo, 0.05 for Atari in the paper).
        seed: seeds the initial weights and the bootstrap resamples.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        cfg: RewardFitConfig,
        reward_std: float = 1.0,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg
        self.reward_std = reward_std
        self.encoder = FeatureEncoder(observation_space, action_space)
        torch.manual_seed(seed)
        self.net = EnsembleMLP(
            cfg.ensemble_size,
            self.encoder.dim,
            tuple(cfg.hidden),
            cfg.leaky_relu_slope,
            cfg.dropout,
        )
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.l2 = AdaptiveL2(cfg.l2_init, tuple(cfg.l2_band))
        self.rng = np.random.default_rng(seed)
        k, d = cfg.ensemble_size, self.encoder.dim
        # Input standardisation (from the data of the first fit on), output normalisation.
        self.in_mean = torch.zeros(d)
        self.in_std = torch.ones(d)
        self.out_mean = torch.zeros(k)
        self.out_std = torch.ones(k)
        self.fits = 0
        self._frozen: list | None = None

    @property
    def k(self) -> int:
        return self.cfg.ensemble_size

    # -- prediction ---------------------------------------------------------------------------

    def _raw(self, features: torch.Tensor) -> torch.Tensor:
        return self.net((features - self.in_mean) / self.in_std)

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Normalised ensemble-mean r̂ for a batch ``(B, ...)`` → ``(B,)`` float32.

        This runs on every env step, so it uses a NumPy copy of the weights with the members
        side by side: one matmul per layer for the whole ensemble (block-diagonal after the
        first), the input standardisation folded into the first layer and the output
        normalisation and the mean over members into the last. For the few rows of one VecEnv
        step that is a fraction of a torch call's overhead.
        """
        if self._frozen is None:
            self._freeze()
        layers = self._frozen
        x = self.encoder.numpy(obs, actions)  # (B, d)
        slope = self.cfg.leaky_relu_slope
        last = len(layers) - 1
        for i, (w, b) in enumerate(layers):
            x = x @ w + b
            if i < last:
                x = np.maximum(x, slope * x) if 0 <= slope <= 1 else np.where(x > 0, x, slope * x)
        return x[:, 0].astype(np.float32)

    def _freeze(self) -> None:
        """Build the fused NumPy layers :meth:`predict` uses (float64, so folding loses nothing)."""
        k = self.k
        ws = [w.detach().double().numpy() for w in self.net.weights]  # (k, d_in, d_out)
        bs = [b.detach().double().numpy()[:, 0, :] for b in self.net.biases]  # (k, d_out)
        in_mean = self.in_mean.double().numpy()
        in_std = self.in_std.double().numpy()
        out_mean = self.out_mean.double().numpy()
        out_std = self.out_std.double().numpy()
        layers = []
        for i, (w, b) in enumerate(zip(ws, bs, strict=True)):
            d_in, d_out = w.shape[1:]
            if i == 0:
                # ((x − m) / s) @ W + b  =  x @ (W / s) + (b − (m / s) @ W), for every member.
                scaled = w / in_std[None, :, None]
                fused_w = np.concatenate(list(scaled), axis=1)  # (d, k·d_out)
                fused_b = np.concatenate([b[j] - (in_mean / in_std) @ w[j] for j in range(k)])
            else:
                fused_w = np.zeros((k * d_in, k * d_out))
                for j in range(k):
                    fused_w[j * d_in : (j + 1) * d_in, j * d_out : (j + 1) * d_out] = w[j]
                fused_b = b.reshape(-1)
            layers.append([fused_w, fused_b])
        # Last layer: mean over members of (raw_j − mean_j) / std_j · reward_std.
        scale = self.reward_std / (k * out_std)  # (k,)
        w_last, b_last = layers[-1]
        layers[-1] = [
            (w_last * scale[None, :]).sum(1, keepdims=True),
            np.array([float(((b_last - out_mean) * scale).sum())]),
        ]
        self._frozen = [(w.astype(np.float32), b.astype(np.float32)) for w, b in layers]

    def _changed(self) -> None:
        """Weights or normalisation changed: the NumPy copy used by :meth:`predict` is stale."""
        self._frozen = None

    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return self.predict(obs, actions)

    @torch.no_grad()
    def member_returns(self, segments: list[Segment]) -> np.ndarray:
        """Each member's normalised return of each segment, ``(k, N)``."""
        self.net.eval()
        obs = np.stack([s.obs for s in segments])
        act = np.stack([s.actions for s in segments])
        n, length = obs.shape[:2]
        raw = self._raw(self.encoder(obs, act).reshape(n * length, -1)).reshape(self.k, n, length)
        norm = (raw - self.out_mean[:, None, None]) / self.out_std[:, None, None]
        return (norm * self.reward_std).sum(-1).numpy()

    def predicted_returns(self, segments: list[Segment]) -> np.ndarray:
        """The ensemble's return (mean of normalised members) of each segment, ``(N,)``."""
        return self.member_returns(segments).mean(0)

    # -- fitting ------------------------------------------------------------------------------

    def _returns(self, obs: np.ndarray, act: np.ndarray, per_member: bool) -> torch.Tensor:
        """Raw segment returns ``(k, B)``; ``obs (k, B, L, ...)`` per member or ``(B, L, ...)``."""
        feats = (self.encoder(obs, act) - self.in_mean) / self.in_std
        if not per_member:
            b, length = feats.shape[:2]
            return self.net(feats.reshape(b * length, -1)).reshape(self.k, b, length).sum(-1)
        k, b, length = feats.shape[:3]
        return self.net(feats.reshape(k, b * length, -1)).reshape(k, b, length).sum(-1)

    def _loss(self, data: PreferenceData, idx: np.ndarray, per_member: bool) -> torch.Tensor:
        """Loss on pairs ``idx``: ``(k, B)`` (one batch per member) or ``(B,)`` (shared)."""
        rl = self._returns(data.obs_left[idx], data.act_left[idx], per_member)
        rr = self._returns(data.obs_right[idx], data.act_right[idx], per_member)
        if self.cfg.loss == "target":
            # Ablation "target" (paper §3.3): regress the segment return onto the true one.
            tl = torch.as_tensor(data.true_left[idx])
            tr = torch.as_tensor(data.true_right[idx])
            return 0.5 * (F.mse_loss(rl, tl.expand_as(rl)) + F.mse_loss(rr, tr.expand_as(rr)))
        mu = torch.as_tensor(data.mu_left[idx])
        return preference_loss(rl, rr, mu.expand_as(rl), self.cfg.random_answer_prob)

    def _set_input_stats(self, data: PreferenceData) -> None:
        feats = torch.cat(
            [
                self.encoder(data.obs_left, data.act_left).reshape(-1, self.encoder.dim),
                self.encoder(data.obs_right, data.act_right).reshape(-1, self.encoder.dim),
            ]
        )
        self.in_mean = feats.mean(0)
        self.in_std = feats.std(0).clamp_min(1e-3)

    def fit(self, data: PreferenceData, epochs: int, max_steps: int | None = None) -> FitResult:
        """Fit every member on its own bootstrap resample of the training labels.

        Runs ``epochs`` passes, or ``max_steps`` minibatch steps if that comes first.
        """
        train_idx = np.flatnonzero(~data.is_val)
        val_idx = np.flatnonzero(data.is_val)
        if len(train_idx) == 0:  # too few labels to hold any out: train on all of them
            train_idx, val_idx = np.arange(len(data)), np.arange(0)
        if self.fits == 0:
            self._set_input_stats(data)
        n = len(train_idx)
        if self.cfg.bootstrap and self.k > 1:
            member_sets = np.stack(
                [self.rng.choice(train_idx, n, replace=True) for _ in range(self.k)]
            )
        else:
            member_sets = np.stack([train_idx] * self.k)
        bs = min(self.cfg.batch_size, n)
        steps = 0
        self.net.train()
        for _ in range(epochs):
            if max_steps is not None and steps >= max_steps:
                break
            order = np.stack([self.rng.permutation(row) for row in member_sets])
            for start in range(0, n, bs):
                if max_steps is not None and steps >= max_steps:
                    break
                batch = order[:, start : start + bs]
                loss = self._loss(data, batch, per_member=True)
                if self.l2.value > 0:
                    loss = loss + self.l2.value * self.net.l2() / max(n, 1)
                self.optimizer.zero_grad()
                loss.backward()
                self.optimizer.step()
                steps += 1
        self.fits += 1
        self._changed()
        train_loss, val_loss = self._eval_loss(data, train_idx), self._eval_loss(data, val_idx)
        if self.cfg.adaptive_l2 and len(val_idx):
            self.l2.update(train_loss, val_loss)
        return FitResult(
            train_loss=train_loss,
            val_loss=val_loss,
            val_accuracy=self.accuracy(data, val_idx),
            l2=self.l2.value,
            n_train=len(train_idx),
            n_val=len(val_idx),
            steps=steps,
        )

    @torch.no_grad()
    def _eval_loss(self, data: PreferenceData, idx: np.ndarray) -> float:
        if len(idx) == 0:
            return float("nan")
        self.net.eval()
        return float(self._loss(data, idx, per_member=False))

    @torch.no_grad()
    def accuracy(self, data: PreferenceData, idx: np.ndarray | None = None) -> float:
        """Share of strict judgements in ``idx`` the ensemble-mean r̂ agrees with."""
        idx = np.arange(len(data)) if idx is None else idx
        idx = idx[data.mu_left[idx] != 0.5]
        if len(idx) == 0:
            return float("nan")
        self.net.eval()
        rl = self._returns(data.obs_left[idx], data.act_left[idx], False)
        rr = self._returns(data.obs_right[idx], data.act_right[idx], False)
        scale = (self.reward_std / self.out_std)[:, None]
        diff = ((rl - rr) * scale).mean(0).numpy()
        return float(np.mean((diff > 0) == (data.mu_left[idx] > 0.5)))

    @torch.no_grad()
    def update_normalization(self, obs: np.ndarray, actions: np.ndarray) -> None:
        """Normalise each member to mean 0, std ``reward_std`` over these steps (paper A.1)."""
        self.net.eval()
        raw = self._raw(self.encoder(obs, actions))  # (k, B)
        self.out_mean = raw.mean(1)
        self.out_std = raw.std(1).clamp_min(1e-6)
        self._changed()

    # -- persistence --------------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        return {
            "cfg": asdict(self.cfg),
            "reward_std": self.reward_std,
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "l2": self.l2.value,
            "in_mean": self.in_mean,
            "in_std": self.in_std,
            "out_mean": self.out_mean,
            "out_std": self.out_std,
            "fits": self.fits,
            "rng": self.rng.bit_generator.state,
        }

    def load_state(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.l2.value = state["l2"]
        self.in_mean, self.in_std = state["in_mean"], state["in_std"]
        self.out_mean, self.out_std = state["out_mean"], state["out_std"]
        self.fits = state["fits"]
        self.rng.bit_generator.state = state["rng"]
        self._changed()

    def save(self, path: str | Path) -> None:
        """Write atomically: a reader never sees a half-written file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        torch.save(self.state(), buf)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)

    def load(self, path: str | Path) -> None:
        self.load_state(torch.load(path, weights_only=False))
