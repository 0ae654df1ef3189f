"""The reward model: r̂(o, a) behind one interface, and the paper's ensemble that implements it.

:class:`RewardModel` is what the rest of rlhp sees: r̂ for a batch of steps, each member's return
of a segment (for query selection), fitting on pairwise targets, normalisation and persistence.
:class:`EnsembleRewardModel` is the paper's (§2.2.3, A.1): ``k`` members, each fitted on a
bootstrap resample of the labels and normalised on its own, r̂ their mean. The network inside it
is any :class:`~rlhp.reward.nets.EnsembleNetwork`; build models with
:func:`rlhp.reward.make_reward_model`, the one place that chooses the network.
"""

from __future__ import annotations

import functools
import io
import pickle
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from rlhp.core.durable import atomic_write_bytes
from rlhp.core.errors import RlhpError
from rlhp.core.segments import Segment
from rlhp.reward.config import RewardFitConfig
from rlhp.reward.data import PreferenceData
from rlhp.reward.features import CompositeEncoder, FeatureEncoder, FrameEncoder
from rlhp.reward.losses import AdaptiveL2, backward_in_pieces, confusion_loss, preference_loss
from rlhp.reward.nets import EnsembleNetwork

# Inputs larger than this many floats are evaluated in chunks (8 M floats: 32 MB). A CNN's
# activations are several times its input (MinAtar's first layer: 7.7×), so this bounds a pass
# over a pool of frames to a few hundred MB. MuJoCo's pools stay under it and are evaluated in
# one pass (2,000 segments × steps × features: HalfCheetah 1.4 M, Ant 6.8 M).
CHUNK_FLOATS = 8 * 2**20


# Told before each pass of a fit: (passes done, passes in all).
Progress = Callable[[int, int], None]


@dataclass
class FitResult:
    train_loss: float
    val_loss: float
    val_accuracy: float
    l2: float
    n_train: int
    n_val: int
    steps: int


class RewardModel(ABC):
    """r̂(o, a) learned from judgements; ``k`` members (1 without an ensemble)."""

    k: int
    fits: int
    reward_std: float

    @abstractmethod
    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Normalised r̂ for a batch of steps ``(B, ...)`` → ``(B,)`` float32."""

    @abstractmethod
    def member_returns(self, segments: list[Segment]) -> np.ndarray:
        """Each member's normalised return of each segment, ``(k, N)``."""

    @abstractmethod
    def fit(
        self,
        data: PreferenceData,
        epochs: int,
        max_steps: int | None = None,
        progress: Progress | None = None,
    ) -> FitResult:
        """Fit on pairwise targets; ``epochs`` passes or ``max_steps`` minibatches;
        ``progress(done, epochs)`` after each pass."""

    @abstractmethod
    def left_probabilities(self, data: PreferenceData, idx: np.ndarray) -> np.ndarray:
        """The model's ``P[left ≻ right]`` of targets ``idx`` (no random-answer term)."""

    def out_of_bag_left_probabilities(self, data: PreferenceData, idx: np.ndarray) -> np.ndarray:
        """``P[left ≻ right]`` of targets ``idx`` from the members not fitted on them in the
        last fit (held-out targets: every member), NaN where every member was: an estimate
        the model's own fitting has not seen. This base version knows only the held-out ones."""
        out = np.full(len(idx), np.nan)
        held = data.is_val[idx]
        out[held] = self.left_probabilities(data, np.asarray(idx)[held])
        return out

    @abstractmethod
    def accuracy(self, data: PreferenceData, idx: np.ndarray | None = None) -> float:
        """Share of strict targets in ``idx`` the ensemble-mean r̂ agrees with."""

    @abstractmethod
    def update_normalization(self, obs: np.ndarray, actions: np.ndarray) -> None:
        """Normalise r̂ over these steps (mean 0, std ``reward_std``; paper A.1, A.2)."""

    @abstractmethod
    def state(self) -> dict[str, Any]:
        """Everything :meth:`load_state` needs to put the model back as it is now."""

    @abstractmethod
    def load_state(self, state: dict[str, Any]) -> None: ...

    @abstractmethod
    def is_finite(self) -> bool:
        """Whether every weight and normalisation statistic is finite (no NaN, no ±inf)."""

    @abstractmethod
    def save(self, path: str | Path) -> None: ...

    @abstractmethod
    def load(self, path: str | Path) -> None: ...

    def predicted_returns(self, segments: list[Segment]) -> np.ndarray:
        """The ensemble's return (mean of normalised members) of each segment, ``(N,)``."""
        return self.member_returns(segments).mean(0)

    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return self.predict(obs, actions)


class _EnsembleState(RewardModel):
    """What an ensemble saves and loads: weights, optimiser, regulariser, normalisation, the
    fit count and the generator (the persistence half of :class:`EnsembleRewardModel`)."""

    cfg: RewardFitConfig
    net: EnsembleNetwork
    optimizer: torch.optim.Optimizer
    l2: AdaptiveL2
    rng: np.random.Generator
    device: torch.device
    in_mean: torch.Tensor
    in_std: torch.Tensor
    out_mean: torch.Tensor
    out_std: torch.Tensor

    def _changed(self) -> None:
        """Weights or normalisation changed (subclasses drop what they derived from them)."""

    @torch.no_grad()
    def is_finite(self) -> bool:
        tensors = [*self.net.parameters(), self.in_mean, self.in_std, self.out_mean, self.out_std]
        return all(bool(torch.isfinite(t).all()) for t in tensors)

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
        """Write atomically and durably: a reader never sees a half-written file, and the file
        and its directory entry are on disk before the store names the version."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        torch.save(self.state(), buf)
        atomic_write_bytes(path, buf.getvalue())

    def load(self, path: str | Path) -> None:
        """Read a saved state. ``weights_only``: the file holds tensors and plain Python values
        only (the config as a dict, the generator state as a dict of ints), so opening someone
        else's run directory runs none of their code."""
        try:
            state = torch.load(path, weights_only=True, map_location=self.device)
        except pickle.UnpicklingError as exc:
            raise RlhpError(f"{path} is not a reward model rlhp can load safely: {exc}") from None
        self.load_state(state)


class EnsembleRewardModel(_EnsembleState):
    """An ensemble of reward networks with per-member normalisation (paper §2.2.3, A.1).

    Args:
        net: the members, evaluated together (``(k, B, d)`` → ``(k, B)``).
        encoder: turns observations and actions into the network's input.
        cfg: fitting hyperparameters (paper defaults).
        reward_std: the standard deviation each member's output is normalised to (1 for
            MuJoCo, 0.05 for Atari in the paper).
        seed: seeds the bootstrap resamples and minibatch order.
        device: where the network computes (``"cpu"`` or ``"cuda"``); r̂ comes back as NumPy.

    Large inputs (frames) are evaluated in chunks of at most :data:`CHUNK_FLOATS` input floats
    (member returns, normalisation, validation), so memory stays bounded whatever the number of
    labels or segments; small ones (MuJoCo's) in one pass, as before.
    """

    def __init__(
        self,
        net: EnsembleNetwork,
        encoder: FeatureEncoder | FrameEncoder | CompositeEncoder,
        cfg: RewardFitConfig,
        reward_std: float = 1.0,
        seed: int = 0,
        device: str = "cpu",
    ) -> None:
        self.cfg = cfg
        self.device = torch.device(device)
        self.reward_std = reward_std
        self.encoder = encoder
        self.net = net.to(self.device)
        self.k = cfg.ensemble_size
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.l2 = AdaptiveL2(cfg.l2_init, (cfg.l2_band[0], cfg.l2_band[1]))
        self.rng = np.random.default_rng(seed)
        shape = encoder.shape
        # Input standardisation (from the data of the first fit on), output normalisation.
        self.in_mean = torch.zeros(shape, device=self.device)
        self.in_std = torch.ones(shape, device=self.device)
        self.out_mean = torch.zeros(self.k, device=self.device)
        self.out_std = torch.ones(self.k, device=self.device)
        self.fits = 0
        self.in_bag: np.ndarray | None = None  # (k, targets) of the last fit
        self._fast: Any = None

    # -- prediction ---------------------------------------------------------------------------

    def _features(self, obs: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        return self.encoder(obs, actions).to(self.device)

    def _raw(self, features: torch.Tensor) -> torch.Tensor:
        return self.net((features - self.in_mean) / self.in_std)

    def _chunk(self, rows: int) -> int:
        """Rows (steps) per pass: all of them when small, else :data:`CHUNK_FLOATS` floats."""
        per_row = int(np.prod(self.encoder.shape))
        return rows if rows * per_row <= CHUNK_FLOATS else max(1, CHUNK_FLOATS // per_row)

    def _raw_steps(self, obs: np.ndarray, actions: np.ndarray) -> torch.Tensor:
        """Raw member outputs ``(k, B)`` for steps ``(B, ...)``, in chunks when large."""
        n = len(obs)
        step = self._chunk(n)
        parts = [
            self._raw(self._features(obs[i : i + step], actions[i : i + step]))
            for i in range(0, n, step)
        ]
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Normalised ensemble-mean r̂ (less ``cfg.pessimism`` × the members' spread); runs on
        every env step, through the network's NumPy fast path where it has one
        (:class:`~rlhp.reward.nets.FusedMLP`)."""
        fused = getattr(self.net, "fused", None)
        if self._fast is None and fused is not None:
            self._fast = fused(
                self.in_mean,
                self.in_std,
                self.out_mean,
                self.out_std,
                self.reward_std,
                self.cfg.pessimism,
            )
        if self._fast is not None:
            return self._fast(self.encoder.numpy(obs, actions))
        return self.predict_torch(obs, actions)

    @torch.no_grad()
    def predict_torch(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """:meth:`predict` through the network's own forward pass (no fast path)."""
        self.net.eval()
        raw = self._raw_steps(obs, actions)  # (k, B)
        norm = (raw - self.out_mean[:, None]) / self.out_std[:, None] * self.reward_std
        r = norm.mean(0)
        if self.cfg.pessimism > 0:
            r = r - self.cfg.pessimism * norm.std(0, correction=0)
        return r.cpu().numpy().astype(np.float32)

    def _changed(self) -> None:
        """Weights or normalisation changed: the fast path's copy is stale."""
        self._fast = None

    @torch.no_grad()
    def member_step_rewards(self, segments: list[Segment]) -> np.ndarray:
        """Each member's normalised r̂ of each step of each segment, ``(k, N, L)``."""
        self.net.eval()
        length = len(segments[0])
        step = max(1, self._chunk(len(segments) * length) // length)
        out = []
        for i in range(0, len(segments), step):
            part = segments[i : i + step]
            obs = np.stack([s.obs for s in part])
            act = np.stack([s.actions for s in part])
            n = len(part)
            feats = self._features(obs, act).reshape(n * length, *self.encoder.shape)
            raw = self._raw(feats).reshape(self.k, n, length)
            norm = (raw - self.out_mean[:, None, None]) / self.out_std[:, None, None]
            out.append((norm * self.reward_std).cpu().numpy())
        return out[0] if len(out) == 1 else np.concatenate(out, axis=1)

    def member_returns(self, segments: list[Segment]) -> np.ndarray:
        return self.member_step_rewards(segments).sum(-1)

    # -- fitting ------------------------------------------------------------------------------

    def _returns(
        self,
        obs: np.ndarray,
        act: np.ndarray,
        per_member: bool,
        weight: np.ndarray | None = None,
    ) -> torch.Tensor:
        """Raw segment returns ``(k, B)``; ``obs (k, B, L, ...)`` per member or ``(B, L, ...)``;
        ``weight`` (shaped like ``obs`` without its feature dimensions) weighs each step."""
        feats = (self._features(obs, act) - self.in_mean) / self.in_std
        shape = self.encoder.shape
        if not per_member:
            b, length = feats.shape[:2]
            steps = self.net(feats.reshape(b * length, *shape)).reshape(self.k, b, length)
        else:
            k, b, length = feats.shape[:3]
            steps = self.net(feats.reshape(k, b * length, *shape)).reshape(k, b, length)
        if weight is not None:
            steps = steps * torch.as_tensor(weight, device=self.device)
        return steps.sum(-1)

    def _side_returns(
        self, data: PreferenceData, idx: np.ndarray, per_member: bool
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw returns of targets ``idx``'s left and right sides (each step weighed as the
        target says: a moment's marked steps against the others)."""
        rl = self._returns(*data.side(idx, False), per_member, data.step_weights(idx, False))
        rr = self._returns(*data.side(idx, True), per_member, data.step_weights(idx, True))
        return rl, rr

    def _loss(self, data: PreferenceData, idx: np.ndarray, per_member: bool) -> torch.Tensor:
        """Loss on pairs ``idx``: ``(k, B)`` (one batch per member) or ``(B,)`` (shared)."""
        rl, rr = self._side_returns(data, idx, per_member)
        if self.cfg.loss == "target":
            # Ablation "target" (paper §3.3): regress the segment return onto the true one.
            tl = torch.as_tensor(data.true_left[idx], device=self.device)
            tr = torch.as_tensor(data.true_right[idx], device=self.device)
            return 0.5 * (F.mse_loss(rl, tl.expand_as(rl)) + F.mse_loss(rr, tr.expand_as(rr)))
        mu = torch.as_tensor(data.mu_left[idx], device=self.device).expand_as(rl)
        if data.confusion is not None:  # each labeller's own (rlhp.reward.reliability)
            ab = torch.as_tensor(data.confusion[idx], device=self.device)
            return confusion_loss(rl, rr, mu, ab[..., 0].expand_as(rl), ab[..., 1].expand_as(rl))
        return preference_loss(rl, rr, mu, self.cfg.random_answer_prob)

    def _set_input_stats(self, data: PreferenceData) -> None:
        if not self.encoder.standardize:  # frames: scaled to [0, 1] by the encoder only
            return
        every = np.arange(len(data))
        feats = torch.cat(
            [
                self._features(*data.side(every, right=False)).reshape(-1, self.encoder.dim),
                self._features(*data.side(every, right=True)).reshape(-1, self.encoder.dim),
            ]
        )
        self.in_mean = feats.mean(0)
        self.in_std = feats.std(0).clamp_min(1e-3)

    def _member_sets(self, train_idx: np.ndarray) -> np.ndarray:
        """Each member's training set: a bootstrap resample (paper §2.2.3), or all of it."""
        n = len(train_idx)
        if self.cfg.bootstrap and self.k > 1:
            return np.stack([self.rng.choice(train_idx, n, replace=True) for _ in range(self.k)])
        return np.stack([train_idx] * self.k)

    def fit(
        self,
        data: PreferenceData,
        epochs: int,
        max_steps: int | None = None,
        progress: Progress | None = None,
    ) -> FitResult:
        train_idx = np.flatnonzero(~data.is_val)
        val_idx = np.flatnonzero(data.is_val)
        if len(train_idx) == 0:  # too few labels to hold any out: train on all of them
            train_idx, val_idx = np.arange(len(data)), np.arange(0)
        if self.fits == 0:
            self._set_input_stats(data)
        n = len(train_idx)
        member_sets = self._member_sets(train_idx)
        # Which targets each member is fitted on this time (out_of_bag_left_probabilities).
        self.in_bag = np.zeros((self.k, len(data)), dtype=bool)
        for m, members in enumerate(member_sets):
            self.in_bag[m, members] = True
        bs = min(self.cfg.batch_size, n)
        steps = 0
        self.net.train()
        for epoch in range(epochs):
            if max_steps is not None and steps >= max_steps:
                break
            if progress is not None:
                progress(epoch, epochs)
            order = np.stack([self.rng.permutation(row) for row in member_sets])
            for start in range(0, n, bs):
                if max_steps is not None and steps >= max_steps:
                    break
                self.optimizer.zero_grad()
                l2 = (lambda: self.l2.value * self.net.l2() / max(n, 1)) if self.l2.value else None
                loss_of = functools.partial(self._loss, data, per_member=True)
                backward_in_pieces(loss_of, order[:, start : start + bs], self.cfg.micro_batch, l2)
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
        step = self._pairs_per_pass(data, len(idx))
        if step >= len(idx):
            return float(self._loss(data, idx, per_member=False))
        total = sum(
            float(self._loss(data, idx[i : i + step], per_member=False)) * len(idx[i : i + step])
            for i in range(0, len(idx), step)
        )
        return total / len(idx)

    def _pairs_per_pass(self, data: PreferenceData, n: int) -> int:
        per_pair = data.bytes_per_target // 4
        return n if n * per_pair <= CHUNK_FLOATS else max(1, CHUNK_FLOATS // per_pair)

    @torch.no_grad()
    def _member_diffs(self, data: PreferenceData, idx: np.ndarray) -> torch.Tensor:
        """Each member's raw return difference left − right of targets ``idx``: ``(k, n)``."""
        self.net.eval()
        step = self._pairs_per_pass(data, len(idx))
        diffs = []
        for i in range(0, len(idx), step):
            rl, rr = self._side_returns(data, idx[i : i + step], False)
            diffs.append(rl - rr)
        return torch.cat(diffs, dim=1)

    def accuracy(self, data: PreferenceData, idx: np.ndarray | None = None) -> float:
        idx = np.arange(len(data)) if idx is None else idx
        idx = idx[data.mu_left[idx] != 0.5]
        if len(idx) == 0:
            return float("nan")
        scale = (self.reward_std / self.out_std)[:, None]
        diff = (self._member_diffs(data, idx) * scale).mean(0).cpu().numpy()
        return float(np.mean((diff > 0) == (data.mu_left[idx] > 0.5)))

    def left_probabilities(self, data: PreferenceData, idx: np.ndarray) -> np.ndarray:
        """The ensemble's ``P[left ≻ right]`` of targets ``idx``, as the likelihood has it
        without its random-answer term (the mean of the members' σ(R̂ˡ − R̂ʳ))."""
        if len(idx) == 0:
            return np.zeros(0)
        return torch.sigmoid(self._member_diffs(data, idx)).mean(0).cpu().numpy()

    def out_of_bag_left_probabilities(self, data: PreferenceData, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx)
        in_bag = self.in_bag
        if in_bag is None or in_bag.shape[1] != len(data) or len(idx) == 0:
            return super().out_of_bag_left_probabilities(data, idx)
        p = torch.sigmoid(self._member_diffs(data, idx)).cpu().numpy()  # (k, n)
        out_of_bag = ~in_bag[:, idx]
        counts = out_of_bag.sum(0)
        total = np.where(out_of_bag, p, 0.0).sum(0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(counts > 0, total / np.maximum(counts, 1), np.nan)

    @torch.no_grad()
    def update_normalization(self, obs: np.ndarray, actions: np.ndarray) -> None:
        self.net.eval()
        raw = self._raw_steps(obs, actions)  # (k, B)
        self.out_mean = raw.mean(1)
        self.out_std = raw.std(1).clamp_min(1e-6)
        self._changed()
