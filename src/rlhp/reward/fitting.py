"""Fitting: the reward ensemble learns from the store's labels; each fit is a new version."""

from __future__ import annotations

import copy
import logging
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

from rlhp.core.judgements import DEMO_LABELLER, DEMO_QUERY_BASE, FEEDBACK_KINDS, Judgement
from rlhp.core.rng import FIT_STREAM, stream
from rlhp.core.segments import Segment
from rlhp.reward import FitResult, PairTarget, PreferenceData, RewardModel
from rlhp.reward.data import Target, correction_target, moment_target
from rlhp.reward.model import Progress
from rlhp.reward.reliability import LabellerReliability, labeller_reliability
from rlhp.store import Store

log = logging.getLogger(__name__)

# A rating is compared with the same labeller's this many ratings before it: ratings say how good
# a clip is against the ones a person has seen lately, so nearby ones order the clips (the
# orderings ratings imply), and each rating enters as a few pairs, not as many as there are.
RATING_WINDOW = 4
# A crowd's first fit: until it has been fitted once, every labeller counts as the paper's teacher,
# bad ones too, and the first reward model the policy learns from carries their noise. The first
# fit is therefore repeated, each time with the confusions the fit before it estimated (EM over
# the model and the confusions together, before any policy sees r̂), up to this many more times
# or until no labeller's α or β moves by more than CROWD_SETTLED. On random Pendulum clips and a
# crowd of five (two careful, one at random, one flipping, one always left; 175 answers), r̂'s
# correlation with the true return after the first fit: 0.65 for one fit given as many gradient
# steps, 0.93 settled (tests/test_labellers.py).
CROWD_SETTLE_FITS = 5
CROWD_SETTLED = 0.02


class RewardFitter:
    """Fits ``model`` on every usable label in ``store`` and publishes versions.

    Args:
        store: the run's store.
        model: the ensemble being fitted (owned by whoever runs the fitting).
        models_dir: where version snapshots are written (``reward-vNNNNN.pt``).
        val_fraction: held-out share of labels (paper: 1/e).
        window: fit on the most recent this many labels only (Atari, A.2: 3,000); ``None``
            keeps every label. Older labels' segments are let go, so memory stays bounded.
        norm_segments: recent segments whose steps set each member's normalisation.
        action_space: the env's actions, for corrections (what "more" of a dimension is);
            ``None``: corrections are not fitted.
    """

    def __init__(
        self,
        store: Store,
        model: RewardModel,
        models_dir: Path,
        val_fraction: float,
        window: int | None = None,
        norm_segments: int = 500,
        base_error_rate: float = 0.1,
        labeller_weights: bool = True,
        demo_segments: list[Segment] | None = None,
        demo_pairs: int = 0,
        seed: int = 0,
        action_space: gym.Space | None = None,
    ) -> None:
        self.store = store
        self.model = model
        self.models_dir = Path(models_dir)
        self.val_fraction = val_fraction
        self.window = window
        self.norm_segments = norm_segments
        # The paper's ε for every answer; with several labellers, the prior mean of each one's.
        self.base_error_rate = base_error_rate
        # False: the error rates are estimated and shown, but every answer keeps the base ε.
        self.labeller_weights = labeller_weights
        self._pairs: list[PairTarget | Target] = []
        self._pair_label: list[int] = []  # for each pair, the index of its label (0, 1, ...)
        self._n_labels = 0  # labels read, incomparable ones included (not pairs expanded)
        self._labelled_ids: set[int] = set()  # every segment a label was given on
        self._last_label = 0
        self._removed_seen = 0  # the store's count of labels taken back (undo), as last read
        self.rejected_fits = 0  # fits not published because their loss or weights were not finite
        # Demonstrations (Ibarz et al. 2018): their clips, preferred to the initial policy's in
        # ``demo_pairs`` pairs drawn once the first queries exist (rlhp.feedback.demos).
        self.demo_segments = demo_segments or []
        self.demo_pairs = demo_pairs
        self._demo_targets: list[PairTarget] = []
        # Each labeller's latest ratings (segment, value), for the orderings they imply.
        self._rated: dict[str, list[tuple[Segment, int]]] = {}
        self._seed = seed
        self.action_space = action_space
        self.rejected_corrections = 0  # corrections that do not fit the action space
        # With several labellers: each one's standing after the last fit, and confusion (α, β).
        self.reliability: list[LabellerReliability] = []
        self.confusion: dict[str, tuple[float, float]] = self._published_confusion()

    def _published_confusion(self) -> dict[str, tuple[float, float]]:
        """Each labeller's (α, β) as the newest published version measured them, so that a
        fitter started again (a resumed run, the fitter worker) goes on from them."""
        latest = self.store.latest_model()
        stored = (latest or {}).get("metrics", {}).get("labellers", [])
        out = {}
        for r in stored if isinstance(stored, list) else []:
            ab = (r.get("p_left_when_left"), r.get("p_right_when_right"))
            if isinstance(r.get("labeller"), str) and all(isinstance(x, (int, float)) for x in ab):
                out[r["labeller"]] = (float(ab[0]), float(ab[1]))
        return out

    def dataset(self) -> PreferenceData | None:
        """All labels so far, or the most recent ``window`` (new ones are read incrementally);
        ``None`` if none is usable."""
        removed = self.store.get_meta("labels_removed", 0)
        if removed != self._removed_seen:  # an undo took a label back: read them all again
            self._removed_seen = removed
            self._pairs.clear()
            self._rated.clear()
            self._pair_label.clear()
            self._labelled_ids.clear()
            self._n_labels = 0
            self._last_label = 0
        new = self.store.labels(after_id=self._last_label)
        if new:
            segs = self.store.get_segments([i for lab in new for i in lab.segment_ids])
            start = 0
            for lab in new:
                shown = segs[start : start + len(lab.segment_ids)]
                start += len(shown)
                self._labelled_ids.update(lab.segment_ids)
                # Each label enters as the pairs it orders, (σ_i, σ_j, μ_i) for i < j (paper
                # §2.2.3); "incomparable" orders none. A two-clip label is one (left, right, μ).
                for i, j, mu in lab.judgement.pairs():
                    self._pairs.append((shown[i], shown[j], mu, lab.query_id, lab.labeller))
                    self._pair_label.append(self._n_labels)
                for target in self._extra_targets(lab.judgement, shown, lab.query_id, lab.labeller):
                    self._pairs.append(target)
                    self._pair_label.append(self._n_labels)
                self._n_labels += 1
            self._last_label = new[-1].id
            if self.window is not None:
                first = self._n_labels - self.window
                keep = next(
                    (n for n, lab_i in enumerate(self._pair_label) if lab_i >= first),
                    len(self._pair_label),
                )
                del self._pairs[:keep], self._pair_label[:keep]
        if self.demo_segments and not self._demo_targets:
            self._demo_targets = self._demonstration_pairs()
        try:
            return PreferenceData.build(self._pairs + self._demo_targets, self.val_fraction)
        except ValueError:
            return None

    def _extra_targets(
        self, judgement: Judgement, shown: list[Segment], query_id: int, labeller: str
    ) -> list[Target]:
        """The targets of a label's moments (each one's steps against the rest of its
        segment), ratings (each rated clip against the labeller's last :data:`RATING_WINDOW`
        rated ones it differs from) and corrections (the corrected action against the one
        taken, at its step)."""
        out: list[Target] = []
        for m in judgement.moments:
            target = moment_target(shown[m.position], m, query_id, labeller)
            if target is not None:
                out.append(target)
        rated = self._rated.setdefault(labeller, [])
        for r in judgement.ratings:
            seg = shown[r.position]
            for other, value in rated[-RATING_WINDOW:]:
                if value != r.value and other.id != seg.id:
                    mu = 1.0 if r.value > value else 0.0
                    out.append(Target(seg, other, mu, query_id, labeller, "ratings"))
            rated.append((seg, r.value))
        del rated[:-RATING_WINDOW]
        for fix in judgement.corrections:
            if self.action_space is None:
                continue
            try:
                target = correction_target(
                    shown[fix.position], fix, self.action_space, query_id, labeller
                )
            except (ValueError, IndexError) as exc:
                self.rejected_corrections += 1
                log.warning("query %d: a correction left out of fitting (%s)", query_id, exc)
                continue
            if target is not None:
                out.append(target)
        return out

    @property
    def n_labels(self) -> int:
        return self._n_labels

    def has_new_labels(self) -> bool:
        """Whether the store holds labels this fitter has not fitted on yet."""
        return self.n_labels < self.store.count_labels()

    def _demonstration_pairs(self) -> list[PairTarget]:
        """Demonstration clips preferred to clips of the initial policy: those its first queries
        showed (the same in every process that fits; they are never pruned)."""
        rows = self.store._read(
            "SELECT DISTINCT s.segment_id FROM query_segments s JOIN queries q "
            "ON q.id = s.query_id WHERE q.env_step = (SELECT MIN(env_step) FROM queries)"
        )
        initial = self.store.get_segments(sorted(int(r["segment_id"]) for r in rows))
        if not initial:
            return []
        rng = stream(self._seed, FIT_STREAM)
        demo = rng.integers(len(self.demo_segments), size=self.demo_pairs)
        other = rng.integers(len(initial), size=self.demo_pairs)
        return [
            (self.demo_segments[d], initial[o], 1.0, DEMO_QUERY_BASE + k, DEMO_LABELLER)
            for k, (d, o) in enumerate(zip(demo, other, strict=True))
        ]

    @property
    def error_rates(self) -> dict[str, float]:
        """Each labeller's estimated share of answers against the truth (after the last fit)."""
        return {r.labeller: r.error_rate for r in self.reliability}

    def _gold_truth(self, data: PreferenceData) -> np.ndarray:
        """For each target, the known truth (1.0: left better, 0.0: right) where its query is a
        gold one (:meth:`rlhp.store.Store.gold_answers`), NaN elsewhere."""
        truth = np.full(len(data), np.nan)
        gold = self.store.gold_answers()
        if gold and data.query_id is not None:
            for k, q in enumerate(data.query_id):
                if int(q) in gold:
                    truth[k] = gold[int(q)]
        return truth

    def _estimate_reliability(self, data: PreferenceData) -> None:
        """Each labeller's confusion against the model just fitted (:mod:`rlhp.reward.reliability`)."""
        assert data.labeller is not None
        idx = _decided(data)
        if DEMO_LABELLER in data.labellers:  # auto-labels: not a person to rate
            idx = idx[data.labeller[idx] != data.labellers.index(DEMO_LABELLER)]
        gold = self._gold_truth(data)
        # Judged on answers the model's members were not fitted on: the held-out ones, and
        # each training answer by the members whose bootstrap resample left it out. On its own
        # training answers the model has learned a bad labeller's noise, and they look good:
        # trusted, then fitted, then trusted more. Gold answers count wherever they fell.
        p_left = self.model.out_of_bag_left_probabilities(data, idx)
        usable = np.isfinite(p_left) | np.isfinite(gold[idx])
        idx, p_left = idx[usable], np.where(np.isfinite(p_left[usable]), p_left[usable], 0.5)
        self.reliability = labeller_reliability(
            data.labellers,
            p_left,
            data.mu_left[idx] > 0.5,
            data.labeller[idx],
            self.base_error_rate,
            gold[idx],
        )
        self.confusion = {
            r.labeller: (r.p_left_when_left, r.p_right_when_right) for r in self.reliability
        }

    def _finite(self, result: FitResult) -> bool:
        """Whether a fit's training loss and the model's weights are finite."""
        return math.isfinite(result.train_loss) and self.model.is_finite()

    def _weigh(self, data: PreferenceData, weighted: bool) -> None:
        """Each pair answer's confusion from the last estimate (:attr:`confusion`), where a
        crowd's answers are weighted and an estimate exists."""
        if not (weighted and self.confusion):
            return
        paper = (1 - self.base_error_rate / 2,) * 2  # the paper's teacher (demonstrations)
        ab = np.array([self.confusion.get(n, paper) for n in data.labellers])
        data.confusion = ab[data.labeller].astype(np.float32)
        if data.kind is not None:  # the crowd model is of pair answers; others keep ε
            data.confusion[data.kind != 0] = paper

    def labelled_segment_ids(self) -> set[int]:
        return set(self._labelled_ids)

    def fit_and_publish(
        self, epochs: int, max_steps: int | None = None, progress: Progress | None = None
    ) -> dict | None:
        """One fit, the normalisation refreshed on recent behaviour, and a new version.

        A fit whose training loss or weights are not finite (a NaN in a segment, a diverged
        step) is not published: it is logged, the model is put back as it was before the fit
        and the previous version stays the newest. Returns ``None`` when nothing is published.
        """
        data = self.dataset()
        if data is None:
            return None
        several = len(set(data.labellers) - {DEMO_LABELLER}) > 1
        weighted = several and self.labeller_weights
        settle = CROWD_SETTLE_FITS if weighted and not self.confusion else 0
        self._weigh(data, weighted)
        before = copy.deepcopy(self.model.state())
        result = self.model.fit(data, epochs, max_steps, progress)
        for _ in range(settle):
            if not self._finite(result):
                break
            good, good_result = copy.deepcopy(self.model.state()), result
            last = dict(self.confusion)
            self._estimate_reliability(data)
            if last and _largest_move(last, self.confusion) < CROWD_SETTLED:
                break
            self._weigh(data, weighted)
            result = self.model.fit(data, epochs, max_steps, progress)
            if not self._finite(result):
                # A refit that diverged: keep the last finite fit (and the estimate made on it).
                self.model.load_state(good)
                result = good_result
                break
        recent = self.store.recent_segments(self.norm_segments)
        if recent:
            self.model.update_normalization(
                np.concatenate([s.obs for s in recent]), np.concatenate([s.actions for s in recent])
            )
        if not self._finite(result):
            self.model.load_state(before)
            self.rejected_fits += 1
            log.error(
                "reward fit on %d labels is not finite (train loss %s); not published, the "
                "previous version is kept",
                self.n_labels,
                result.train_loss,
            )
            return None
        if several:
            self._estimate_reliability(data)
        metrics: dict[str, float] = {
            "train_loss": result.train_loss,
            "val_loss": result.val_loss,
            "val_accuracy": result.val_accuracy,
            "l2": result.l2,
            "n_train": result.n_train,
            "n_val": result.n_val,
        }
        metrics.update(kind_accuracies(self.model, data))
        path = self.models_dir / f"reward-v{self.model.fits:05d}.pt"
        self.model.save(path)
        stored: dict[str, object] = dict(metrics)
        if several:  # who gave the labels, and how far each is trusted (the page shows it)
            stored["labellers"] = [r.to_json() for r in self.reliability]
        version = self.store.add_model_version(str(path.name), self.n_labels, stored)
        return {"version": version, **metrics}


def _largest_move(
    before: dict[str, tuple[float, float]], after: dict[str, tuple[float, float]]
) -> float:
    """The largest change of any labeller's α or β between two estimates (NaNs left out)."""
    moves = [abs(x - y) for n, ab in after.items() if n in before
             for x, y in zip(ab, before[n], strict=True)]  # fmt: skip
    finite = [m for m in moves if math.isfinite(m)]
    return max(finite, default=0.0)


def _decided(data: PreferenceData) -> np.ndarray:
    """The targets that order their sides, of pair answers only (the crowd model's)."""
    decided = data.mu_left != 0.5
    if data.kind is not None:
        decided &= data.kind == 0
    return np.flatnonzero(decided)


def kind_accuracies(model: RewardModel, data: PreferenceData) -> dict[str, float]:
    """``val_accuracy_<kind>``: the held-out accuracy on each kind of feedback, where the
    labels hold more than pair answers (with pairs alone it is ``val_accuracy``)."""
    if data.kind is None or not (data.kind != 0).any():
        return {}
    out = {}
    for kind in FEEDBACK_KINDS:
        idx = data.of_kind(kind)
        idx = idx[data.is_val[idx]]
        if len(idx):
            out[f"val_accuracy_{kind}"] = model.accuracy(data, idx)
    return out


def reward_true_correlation(model: RewardModel, segments: list[Segment]) -> float:
    """Pearson correlation of predicted and true segment returns (NaN if undefined)."""
    if len(segments) < 3:
        return float("nan")
    return pearson(model.predicted_returns(segments), np.array([s.true_return for s in segments]))


def pearson(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson correlation of two series; NaN with fewer than 3 points or where either does not
    vary."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(x) < 3 or x.std() == 0 or y.std() == 0:
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])
