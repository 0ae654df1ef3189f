"""Typed configuration of a training run, with the paper's values as defaults."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from rlhp.agents.factory import ALGORITHMS as ALGOS
from rlhp.core.errors import RlhpError
from rlhp.feedback.selection import SELECTORS
from rlhp.feedback.teachers import CROWD_PREFIX, RANKING_TEACHERS, SIMULATED_TEACHERS, parse_crowd
from rlhp.reward.config import RewardFitConfig

# Each list of names lives beside what it names; these are the CLI's views of them.
SELECTIONS = tuple(SELECTORS)
SYNTHETIC_TEACHERS = tuple(SIMULATED_TEACHERS)
DEVICES = ("auto", "cpu", "cuda")
ABLATIONS = (
    "random-queries",
    "no-ensemble",
    "no-online-queries",
    "no-regularization",
    "segment-length-1",
    "target",
)

# The embedded default job of `rlhp train` with no options: a paper MuJoCo task that learns
# visibly within 10 minutes on 2 CPU cores.
DEFAULT_ENV = "HalfCheetah-v5"
DEFAULT_STEPS = 200_000
DEFAULT_LABELS = 700

SCHEDULES = ("paper", "uniform")
# Named sets of settings (``--method``): the paper's (the defaults), and PEBBLE's (Lee, Smith,
# Abbeel 2021) where it differs: SAC whose replay buffer is relabelled with every reward version,
# 9,000 steps of state-entropy pre-training after 1,000 random ones and the critic reset after
# them, 50-step segments, r̂ 3×128 with a tanh output, and feedback in equal batches every
# round (5,000 steps here). The ensemble of 3 and disagreement over 10× candidates are shared.
METHODS: dict[str, dict[str, Any]] = {
    "paper": {},
    "pebble": {
        "algo": "sac",
        "relabel_replay": True,
        "reset_critic": True,
        "pretrain_steps": 9_000,
        "learning_starts": 1_000,
        "segment_steps": 50,
        "schedule": "uniform",
        "round_every": 5_000,
        "initial_label_fraction": 0.1,
        "fit": {"hidden": (128, 128, 128), "output": "tanh"},
    },
}


def _at_least(option: str, value: int | None, least: int) -> None:
    """A one-line error for ``--option`` below ``least`` (0: non-negative, 1: positive); None
    is an option not given."""
    if value is not None and value < least:
        need = "positive" if least == 1 else "non-negative"
        raise RlhpError(f"--{option} must be {need}, got {value}")


@dataclass
class TrainConfig:
    """Everything a run needs; ``rlhp train`` builds one of these from its options."""

    env_id: str = DEFAULT_ENV
    steps: int = DEFAULT_STEPS
    labels: int = DEFAULT_LABELS
    seed: int = 0
    run_dir: str = "runs/default"
    algo: str = "ppo"
    teacher: str = "oracle"
    selection: str = "disagreement"
    reward: str = "learned"
    ablation: str | None = None
    sync: bool = False
    n_envs: int | None = None
    segment_steps: int | None = None
    # Paper A.1: 25% of the labels come from the random initial policy.
    initial_label_fraction: float = 0.25
    # A number of labels from the random policy instead of a fraction (Atari, A.2: 500).
    initial_labels: int | None = None
    # Fit on the most recent this many labels only (Atari, A.2: 3,000); None keeps all.
    label_window: int | None = None
    # Where the policy and the reward model compute: auto (CUDA for pixel tasks when there is
    # a GPU, else the CPU), cpu or cuda.
    device: str = "auto"
    # Atari and MinAtar: what a lost game costs in what synthetic teachers judge (the paper
    # gives no size; the presets use -10, and 0 in Pong); None keeps the preset's.
    end_penalty: float | None = None
    # Atari, MinAtar: a learned-reward agent sees a game's end as its episode's end, as the
    # true-reward baseline does. Off keeps the paper's endless play (A.2: "we removed ... episode
    # end signals"), whose end reaches the agent only through r̂; on, the end itself tells the
    # agent something about the reward (losing stops its returns), which the labels did not.
    # A diagnostic: on MinAtar's SpaceInvaders it did not help (docs/results.md, 2026-12-21).
    show_game_ends: bool = False
    label_rate_c: float | None = None
    # Segments per query: 2 (the paper's pairs) up to 6, which the teacher ranks.
    clips_per_query: int = 2
    # Answers each query wants, from different people (--teacher human).
    answers_per_query: int = 1
    # Paper §2.2.4: draw many more candidate pairs than queries and keep the most disputed.
    candidate_factor: int = 10
    pool_size: int = 2000
    eval_every: int = 25_000
    eval_episodes: int = 5
    final_eval_episodes: int = 10
    # False: evaluations sample the policy's actions (seeded), as RL Baselines3 Zoo evaluates Atari.
    eval_deterministic: bool = True
    # Labels are asked for and the reward model refitted every steps/100 env steps, within
    # [1,000, 10,000] (the paper's asynchronous fitting runs continuously).
    round_every: int | None = None
    checkpoint_every: int = 50_000
    # A short clip of the policy every this many env steps (``videos/``, TensorBoard); off if None.
    video_every: int | None = None
    max_label_lag: int | None = None
    # Off-policy agents: give the whole replay buffer the new r̂ at each reward version
    # (PEBBLE, Lee et al. 2021); off keeps the paper's method, where r̂ is applied per step only.
    relabel_replay: bool = False
    # With relabel_replay: new critic weights at the first reward version (PEBBLE does so after
    # its unsupervised pre-training, whose values the critic would otherwise keep).
    reset_critic: bool = False
    # Env steps of unsupervised pre-training on a state-entropy reward before the first labels,
    # which then come from that policy's segments (PEBBLE); 0 keeps the random policy's (paper).
    pretrain_steps: int = 0
    # Off-policy agents: random actions before learning starts (None keeps the preset's).
    learning_starts: int | None = None
    # How labels spread over the run after the first ones: "paper" (a rate ∝ c / (T + c)) or
    # "uniform" (equal batches every round, PEBBLE).
    schedule: str = "paper"
    # Demonstrations (rlhp.feedback.demos): behaviour cloning before RL, and their clips preferred to
    # the initial policy's (Ibarz et al. 2018); None: none.
    demos: str | None = None
    bc_epochs: int = 20
    # The named settings this config started from (``--method``; see METHODS).
    method: str = "paper"
    progress: bool = True
    tensorboard: bool = True
    fit: RewardFitConfig = field(default_factory=RewardFitConfig)

    def validate(self) -> None:
        """Raise :class:`RlhpError` with one line for the first bad value."""
        _at_least("steps", self.steps, 1)
        if self.reward == "learned" and self.labels <= 0:
            raise RlhpError(f"--labels must be positive, got {self.labels}")
        if self.algo not in ALGOS:
            raise RlhpError(f"unknown --algo {self.algo!r}; choose from {', '.join(ALGOS)}")
        if self.selection not in SELECTIONS:
            raise RlhpError(
                f"unknown --selection {self.selection!r}; choose from {', '.join(SELECTIONS)}"
            )
        if self.reward not in ("learned", "true"):
            raise RlhpError(f"--reward must be 'learned' or 'true', got {self.reward!r}")
        if self.ablation is not None and self.ablation not in ABLATIONS:
            raise RlhpError(
                f"unknown --ablation {self.ablation!r}; choose from {', '.join(ABLATIONS)}"
            )
        crowd = parse_crowd(self.teacher) if self.teacher.startswith(CROWD_PREFIX) else None
        if not (
            self.teacher in SYNTHETIC_TEACHERS
            or self.teacher == "human"
            or self.teacher.startswith("python:")
            or crowd
        ):
            raise RlhpError(
                f"unknown --teacher {self.teacher!r}; choose from "
                f"{', '.join(SYNTHETIC_TEACHERS)}, human, python:MODULE:FUNC, crowd:A,B,..."
            )
        _at_least("n-envs", self.n_envs, 1)
        _at_least("segment-steps", self.segment_steps, 1)
        if self.relabel_replay and self.algo != "sac":
            raise RlhpError(f"--relabel-replay needs an off-policy agent (sac), not {self.algo}")
        _at_least("seed", self.seed, 0)
        _at_least("video-every", self.video_every, 1)
        _at_least("initial-labels", self.initial_labels, 0)
        if not 0.0 <= self.initial_label_fraction <= 1.0:
            raise RlhpError(
                f"--initial-labels must be 0% to 100% of --labels, "
                f"got {self.initial_label_fraction * 100:g}%"
            )
        _at_least("label-window", self.label_window, 1)
        if self.device not in DEVICES:
            raise RlhpError(f"unknown --device {self.device!r}; choose from {', '.join(DEVICES)}")
        if not 2 <= self.clips_per_query <= 6:
            raise RlhpError(f"--clips-per-query must be 2 to 6, got {self.clips_per_query}")
        if crowd:
            ranks = set(crowd) <= set(RANKING_TEACHERS)
        else:  # people rank on the page; of the simulated teachers, those without noise
            ranks = self.teacher in RANKING_TEACHERS or self.teacher == "human"
        if self.clips_per_query > 2 and not ranks:
            raise RlhpError(
                f"--clips-per-query {self.clips_per_query}: --teacher {self.teacher} judges "
                f"pairs only; teachers that rank: human, {', '.join(RANKING_TEACHERS)}"
            )
        _at_least("answers-per-query", self.answers_per_query, 1)
        if crowd and self.answers_per_query > len(crowd):
            raise RlhpError(
                f"--answers-per-query {self.answers_per_query}: the crowd has only "
                f"{len(crowd)} members"
            )
        if self.answers_per_query > 1 and not (self.teacher == "human" or crowd):
            raise RlhpError(
                "--answers-per-query above 1 asks several labellers; a synthetic or scripted "
                "teacher answers each query once (use --teacher human or crowd:...)"
            )
        if (
            self.demos is not None
            and not self.demos.startswith("minari:")
            and not Path(self.demos).is_file()
        ):
            raise RlhpError(f"--demos {self.demos}: no such file")
        _at_least("bc-epochs", self.bc_epochs, 0)
        _at_least("round-every", self.round_every, 1)
        if self.schedule not in SCHEDULES:
            raise RlhpError(
                f"unknown --schedule {self.schedule!r}; choose from {', '.join(SCHEDULES)}"
            )
        if self.method not in METHODS:
            raise RlhpError(f"unknown --method {self.method!r}; choose from {', '.join(METHODS)}")
        if self.reset_critic and not self.relabel_replay:
            raise RlhpError("--reset-critic needs --relabel-replay (an off-policy agent)")
        _at_least("pretrain-steps", self.pretrain_steps, 0)
        if self.pretrain_steps and self.reward != "learned":
            raise RlhpError(
                "--pretrain-steps: pre-training comes before the first labels; "
                "a --reward true run has none"
            )
        if self.pretrain_steps and self.pretrain_steps >= self.steps:
            raise RlhpError(
                f"--pretrain-steps {self.pretrain_steps} leaves nothing of --steps {self.steps}"
            )
        if self.show_game_ends and self.reward != "learned":
            raise RlhpError(
                "--show-game-ends is for learned-reward runs; a --reward true run always sees "
                "each game's end"
            )
        _at_least("learning-starts", self.learning_starts, 0)
        if self.learning_starts is not None and self.algo != "sac":
            raise RlhpError(f"--learning-starts is for off-policy agents (sac), not {self.algo}")
        self.fit.validate()

    def initial_fraction(self) -> float:
        """The share of the label budget asked for on the random policy's segments."""
        if self.initial_labels is None:
            return self.initial_label_fraction
        return min(1.0, self.initial_labels / self.labels) if self.labels else 0.0

    @classmethod
    def for_env(cls, env_id: str, **given: Any) -> TrainConfig:
        """A config for ``env_id``: the task's own defaults (its preset's ``run_defaults``, e.g.
        Atari's 10M steps, A2C and 5,500 labels), then the values ``given``."""
        from rlhp.envs.presets import PRESETS

        method = given.get("method") or "paper"
        if method not in METHODS:
            raise RlhpError(f"unknown --method {method!r}; choose from {', '.join(METHODS)}")
        preset = PRESETS.get(env_id)
        values = dict(preset.run_defaults) if preset is not None else {}
        fit_values = dict(values.pop("fit", {}))
        # The method's settings come over the task's; the options given over both.
        method_values = dict(METHODS[method])
        fit_values.update(method_values.pop("fit", {}))
        values.update(method_values)
        values.update({k: v for k, v in given.items() if v is not None})
        if given.get("initial_label_fraction") is not None and given.get("initial_labels") is None:
            values["initial_labels"] = None  # a share given replaces the task's number (Atari's)
        fit = values.pop("fit", None)
        if fit is None:
            fit = RewardFitConfig(**fit_values)
        values["method"] = method
        return cls(env_id=env_id, fit=fit, **values)

    def apply_ablation(self) -> TrainConfig:
        """The paper's ablations (§3.3) as switches of the same system."""
        a = self.ablation
        if a == "random-queries":
            self.selection = "random"
        elif a == "no-ensemble":
            # A single predictor; without an ensemble there is no disagreement, so queries are
            # chosen at random (paper §3.3).
            self.fit.ensemble_size = 1
            self.fit.bootstrap = False
            self.selection = "random"
        elif a == "no-online-queries":
            self.initial_label_fraction = 1.0
            self.initial_labels = None
        elif a == "no-regularization":
            self.fit.adaptive_l2 = False
            self.fit.l2_init = 0.0
            self.fit.dropout = 0.5
        elif a == "segment-length-1":
            self.segment_steps = 1
        elif a == "target":
            self.fit.loss = "target"
        return self

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        data = dict(data)
        fit = RewardFitConfig(**_tuples(data.pop("fit", {}), RewardFitConfig))
        known = {f.name for f in fields(cls)}
        return cls(fit=fit, **{k: v for k, v in data.items() if k in known})

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2))


def _tuples(data: dict[str, Any], cls: type) -> dict[str, Any]:
    """JSON turns tuples into lists; turn them back for the tuple-typed fields."""
    out = dict(data)
    for f in fields(cls):
        if f.name in out and isinstance(out[f.name], list):
            out[f.name] = tuple(out[f.name])
    return out
