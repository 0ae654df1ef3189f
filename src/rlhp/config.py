"""Typed configuration of a training run, with the paper's values as defaults."""

from __future__ import annotations

import functools
import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from rlhp.agents.factory import ALGORITHMS as ALGOS
from rlhp.core.errors import RlhpError
from rlhp.core.judgements import parse_feedback
from rlhp.core.options import TASK, at_least, fixed, flag_of, option, option_of
from rlhp.envs.presets import PRESETS, EnvPreset, get_preset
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
REWARDS = ("learned", "true")
# How evaluations choose the policy's actions (``eval_deterministic``).
EVAL_POLICIES = ("deterministic", "sampled")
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


def _initial_labels(value: int | float) -> dict[str, Any]:
    """``--initial-labels``: a number of labels (``350``), or a share of ``--labels`` (``50%``,
    read as 0.5)."""
    if isinstance(value, float):
        return {"initial_label_fraction": value}
    return {"initial_labels": value}


def _plays_endlessly(preset: EnvPreset) -> bool:
    # The pixel presets' wrappers (rlhp.envs.pixels) hide a game's end and penalise it for teachers.
    wrap = preset.wrap
    return isinstance(wrap, functools.partial) and "end_penalty" in wrap.keywords


@dataclass
class TrainConfig:
    """Everything a run needs; ``rlhp train`` builds one of these from its options.

    Every field is an option of ``rlhp train`` (docs/options.md), declared here once. A field
    not given is the task's own value: the paper's default, then what the task's preset
    (``run_defaults``, e.g. Atari's A2C, 10M steps and 5,500 labels) and the named method
    (``method``) set, so ``TrainConfig(env_id="ALE/Pong-v5")`` is the run that ``rlhp train
    --env ALE/Pong-v5`` is.
    """

    env_id: str = fixed(
        DEFAULT_ENV,
        "Gymnasium env id, also my_module:MyEnv-v0 (imports my_module first)",
        flag="--env",
    )
    steps: int = option(
        DEFAULT_STEPS,
        "env step budget (never exceeded)",
        kind="int",
        default_text=f"{DEFAULT_STEPS}; Atari 10M, MinAtar 1M",
    )
    labels: int = option(
        DEFAULT_LABELS,
        "label budget (never exceeded)",
        kind="int",
        default_text=f"{DEFAULT_LABELS}; Atari 5,500, MinAtar 1,000",
    )
    seed: int = option(0, "seed of the envs, the agent, r̂ and every random stream", kind="int")
    run_dir: str = option(None, "run directory", default_text="runs/ENV-sSEED")
    algo: str = option(
        "ppo",
        "the RL algorithm",
        choices=ALGOS,
        default_text="the task's own: ppo, trpo on Hopper, a2c on Atari",
    )
    teacher: str = option(
        "oracle",
        "who judges the clips: "
        + "|".join(SIMULATED_TEACHERS)
        + " (B-Pref's simulated teachers; random, flip and left are bad labellers for a "
        "crowd), human (the labelling page), python:MODULE:FUNC (your function), "
        "crowd:A,B,... (simulated labellers sharing the queries)",
    )
    selection: str = option("disagreement", "how queries are chosen", choices=tuple(SELECTORS))
    reward: str = option(
        "learned", "learned, or true: the RL baseline on the true reward", choices=REWARDS
    )
    ablation: str | None = option(
        None, "one of the paper's ablations (§3.3)", choices=ABLATIONS, default_text="none"
    )
    sync: bool = option(
        False,
        "policy, queries and fitting in one deterministic process instead of three",
        kind="switch",
    )
    n_envs: int | None = option(None, "parallel envs", kind="int", default_text="the task's")
    segment_steps: int | None = option(
        None,
        "segment length in env steps",
        kind="int",
        default_text="the task's: 1.5 s of simulated time, Atari 25",
    )
    # Paper A.1: 25% of the labels come from the random initial policy.
    initial_label_fraction: float = option(
        0.25, "share of --labels from the random policy", flag=""
    )
    # A number of labels from the random policy instead of a fraction (Atari, A.2: 500).
    initial_labels: int | None = option(
        None,
        "labels from the random policy before RL: a number, or a share of --labels",
        kind="count-or-share",
        metavar="N|P%",
        assign=_initial_labels,
        default_text="25% of --labels (Swimmer, HalfCheetah 50%; Atari 500)",
    )
    label_window: int | None = option(
        None,
        "fit r̂ on the most recent N labels only",
        kind="int",
        default_text="all (Atari, MinAtar: 3,000)",
    )
    device: str = option(
        "auto",
        "where the policy and r̂ compute: auto is CUDA for pixel "
        "tasks when a GPU is there, else the CPU",
        choices=DEVICES,
    )
    end_penalty: float | None = option(
        None,
        "Atari, MinAtar: what a lost game costs in what synthetic teachers judge",
        kind="float",
        default_text="-10, Pong and Freeway 0",
    )
    # Off keeps the paper's endless play (A.2: "we removed ... episode end signals"), whose end
    # reaches the agent only through r̂; on, the end itself tells the agent something about the
    # reward (losing stops its returns), which the labels did not. A diagnostic: on MinAtar's
    # SpaceInvaders it did not help (docs/results.md).
    show_game_ends: bool = option(
        False,
        "Atari, MinAtar: r̂'s agent sees each game's end as an episode's end, as the "
        "baseline does (a departure from the paper's endless play)",
        kind="switch",
    )
    # A person judging a gait or a landing sees what touches the ground; r̂ on the joints alone
    # has to infer it through the body's kinematics (on HalfCheetah's one-legged run it did not,
    # notes/behaviours.md).
    observe_contacts: bool = option(
        False,
        "MuJoCo: which body parts touch the ground (1/0 each), appended to the observation "
        "that the policy and r̂ see",
        kind="switch",
    )
    label_rate_c: float | None = option(
        None, "c of the label rate ∝ c/(T+c)", flag="", default_text="the task's: 2e6, Atari 5e6"
    )
    # Segments per query: 2 (the paper's pairs) up to 6, which the teacher ranks.
    clips_per_query: int = option(
        2,
        "segments per query, 2-6; above 2 the teacher ranks them "
        "(ties allowed) and r̂ learns from every pair the ranking orders",
        kind="int",
    )
    feedback: str = option(
        "pairs",
        "the kinds of feedback each query asks for, comma-separated: pairs (which clip is "
        "better; a ranking above 2 clips), moments (steps of a clip marked good or bad), "
        "ratings (each clip scored 1-5), corrections (the action a step should have taken; "
        "r̂ must see actions)",
        metavar="KINDS",
    )
    answers_per_query: int = option(
        1,
        "answers each query wants from different labellers (--teacher human or crowd:...)",
        kind="int",
    )
    # Paper §2.2.4: draw many more candidate pairs than queries and keep the most disputed.
    candidate_factor: int = option(10, "candidate pairs drawn per query", flag="")
    pool_size: int = option(2000, "recent segments that queries are drawn from", flag="")
    eval_every: int = option(25_000, "env steps between evaluations on the true reward", kind="int")
    eval_episodes: int = option(5, "episodes of each evaluation", flag="")
    final_eval_episodes: int = option(10, "episodes of the final evaluation", flag="")
    eval_deterministic: bool = option(
        True,
        "how evaluations, rlhp evaluate and videos act: the policy's most likely action "
        "(deterministic) or one sampled from it, seeded",
        flag="--eval-policy",
        choices=EVAL_POLICIES,
        strict=True,
        convert=lambda word: word == "deterministic",
        default_text="deterministic; Atari, MinAtar: sampled, as RL Baselines3 Zoo evaluates games",
    )
    # The paper's asynchronous fitting runs continuously; in rounds, every steps/100.
    round_every: int | None = option(
        None,
        "env steps between asking-and-fitting rounds",
        kind="int",
        default_text="steps/100 in [1,000, 10,000]",
    )
    checkpoint_every: int = option(50_000, "env steps between checkpoints", kind="int")
    video_every: int | None = option(
        None,
        "env steps between short clips of the policy (RUN_DIR/videos/, TensorBoard)",
        kind="int",
        default_text="no clips",
    )
    max_label_lag: int | None = option(
        None,
        "pause the policy when the teacher is this many labels behind the schedule",
        kind="int",
        default_text="never pause",
    )
    ask_ahead: int = option(
        2,
        "--teacher human: unanswered pairs kept for each person labelling, asked ahead of the "
        "schedule (up to the budget); 0 keeps to the schedule",
        kind="int",
    )
    # Off keeps the paper's method, where r̂ is applied per step only.
    relabel_replay: bool = option(
        False, "sac: give the whole replay buffer each new r̂ (PEBBLE)", kind="switch"
    )
    # PEBBLE resets the critic after its unsupervised pre-training, whose values it would keep.
    reset_critic: bool = option(
        False,
        "with --relabel-replay: new critic weights at the first reward version (PEBBLE)",
        kind="switch",
    )
    pretrain_steps: int = option(
        0,
        "env steps of unsupervised pre-training on a state-entropy "
        "reward before the first labels (PEBBLE; 0: the random "
        "policy's clips, the paper's)",
        kind="int",
    )
    learning_starts: int | None = option(
        None, "sac: random steps before learning starts", kind="int", default_text="the task's"
    )
    schedule: str = option(
        "paper",
        "how labels spread over a run: paper (a rate ∝ c/(T+c)) "
        "or uniform (equal batches every round, PEBBLE)",
        choices=SCHEDULES,
    )
    demos: str | None = option(
        None,
        "demonstrations, a file of rlhp demos or minari:DATASET_ID: "
        "behaviour cloning first, and their clips preferred to the "
        "initial policy's (Ibarz et al. 2018)",
        default_text="none",
    )
    bc_epochs: int = option(20, "behaviour-cloning passes over --demos", kind="int")
    method: str = option(
        "paper",
        "a named set of the options above: paper, or pebble (SAC, "
        "relabelling, pre-training, 50-step segments, r̂ 3×128 tanh)",
        choices=tuple(METHODS),
    )
    progress: bool = option(
        True,
        "no progress bar",
        flag="--no-progress",
        kind="switch",
        set_to=False,
        default_text="a progress bar",
    )
    tensorboard: bool = option(True, "TensorBoard logs in RUN_DIR/tb", flag="")
    fit: RewardFitConfig = field(default=TASK)

    def __post_init__(self) -> None:
        """Resolve every field left to the task: the paper's default, then the task's preset
        (``run_defaults``), then the method, under the values given."""
        given = {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not TASK
        }
        method = given.get("method", "paper")
        if method not in METHODS:
            raise RlhpError(f"unknown --method {method!r}; choose from {', '.join(METHODS)}")
        preset = PRESETS.get(self.env_id)
        values = dict(preset.run_defaults) if preset is not None else {}
        fit_values = dict(values.pop("fit", {}))
        method_values = dict(METHODS[method])
        fit_values.update(method_values.pop("fit", {}))
        values.update(method_values)
        if "initial_label_fraction" in given and "initial_labels" not in given:
            values["initial_labels"] = None  # a share given replaces the task's number (Atari's)
        for f in fields(self):
            if getattr(self, f.name) is not TASK:
                continue
            if f.name == "fit":
                self.fit = RewardFitConfig(**fit_values)
            elif f.name in values:
                setattr(self, f.name, values[f.name])
            else:
                opt = option_of(f)
                assert opt is not None, f.name
                setattr(self, f.name, opt.default)
        if self.run_dir is None:
            self.run_dir = f"runs/{self.env_id.replace('/', '-')}-s{self.seed}"

    def validate(self) -> None:
        """Raise :class:`RlhpError` with one line for the first bad value."""
        at_least("steps", self.steps, 1)
        if self.reward == "learned" and self.labels <= 0:
            raise RlhpError(f"--labels must be positive, got {self.labels}")
        if self.algo not in ALGOS:
            raise RlhpError(f"unknown --algo {self.algo!r}; choose from {', '.join(ALGOS)}")
        if self.selection not in SELECTIONS:
            raise RlhpError(
                f"unknown --selection {self.selection!r}; choose from {', '.join(SELECTIONS)}"
            )
        if self.reward not in REWARDS:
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
        at_least("n-envs", self.n_envs, 1)
        at_least("segment-steps", self.segment_steps, 1)
        if self.relabel_replay and self.algo != "sac":
            raise RlhpError(f"--relabel-replay needs an off-policy agent (sac), not {self.algo}")
        at_least("seed", self.seed, 0)
        at_least("video-every", self.video_every, 1)
        at_least("initial-labels", self.initial_labels, 0)
        if not 0.0 <= self.initial_label_fraction <= 1.0:
            raise RlhpError(
                f"--initial-labels must be 0% to 100% of --labels, "
                f"got {self.initial_label_fraction * 100:g}%"
            )
        at_least("label-window", self.label_window, 1)
        at_least("max-label-lag", self.max_label_lag, 0)
        at_least("ask-ahead", self.ask_ahead, 0)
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
        try:
            kinds = parse_feedback(self.feedback)
        except ValueError as exc:
            raise RlhpError(f"--feedback: {exc}") from None
        if self.ablation == "target" and kinds != ("pairs",):
            raise RlhpError(
                "--ablation target regresses whole clips' returns; it learns from pairs only, "
                f"not --feedback {self.feedback}"
            )
        at_least("answers-per-query", self.answers_per_query, 1)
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
        at_least("bc-epochs", self.bc_epochs, 0)
        at_least("round-every", self.round_every, 1)
        if self.schedule not in SCHEDULES:
            raise RlhpError(
                f"unknown --schedule {self.schedule!r}; choose from {', '.join(SCHEDULES)}"
            )
        if self.method not in METHODS:
            raise RlhpError(f"unknown --method {self.method!r}; choose from {', '.join(METHODS)}")
        if self.reset_critic and not self.relabel_replay:
            raise RlhpError("--reset-critic needs --relabel-replay (an off-policy agent)")
        at_least("pretrain-steps", self.pretrain_steps, 0)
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
        at_least("learning-starts", self.learning_starts, 0)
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
        """A config for ``env_id`` from the values ``given``; ``None`` is a value not given (the
        task's own)."""
        return cls(env_id=env_id, **{k: v for k, v in given.items() if v is not None})

    def preset(self) -> EnvPreset:
        """The env preset of this run: the task's, with the run's own choices put over it
        (envs, segment length, label rate, learning starts, a game end's cost, the contacts in
        the observation)."""
        preset = get_preset(self.env_id)
        overrides: dict[str, Any] = {}
        n_envs = self.n_envs if self.n_envs is not None else preset.algo_n_envs.get(self.algo)
        if n_envs is not None:
            overrides["n_envs"] = n_envs
        if self.segment_steps is not None:
            overrides["segment_steps"] = self.segment_steps
        if self.label_rate_c is not None:
            overrides["label_rate_c"] = self.label_rate_c
        if self.observe_contacts:
            overrides["observe_contacts"] = True
        if self.learning_starts is not None:
            algos = dict(preset.algo_kwargs)
            algos[self.algo] = {**algos.get(self.algo, {}), "learning_starts": self.learning_starts}
            overrides["algo_kwargs"] = algos
        if self.show_game_ends and not _plays_endlessly(preset):
            raise RlhpError(
                f"--show-game-ends: {self.env_id} has no endless play whose ends to show"
            )
        if self.end_penalty is not None:
            wrap = preset.wrap
            if not _plays_endlessly(preset):
                raise RlhpError(f"--end-penalty: {self.env_id} has no game end to penalise")
            assert isinstance(wrap, functools.partial)
            keywords = {**wrap.keywords, "end_penalty": float(self.end_penalty)}
            overrides["wrap"] = functools.partial(wrap.func, *wrap.args, **keywords)
        return preset.with_overrides(**overrides) if overrides else preset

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


def run_preset(run_dir: str | Path, env_id: str) -> EnvPreset:
    """The preset a run directory's envs were made with (its config's choices over the
    task's), or the task's own where the directory has no config of that env (imported labels)."""
    from rlhp.store.rundir import RunDir  # the store's layer, below this one

    try:
        cfg = TrainConfig.from_dict(json.loads(RunDir(run_dir).config.read_text()))
    except (OSError, ValueError, TypeError):
        return get_preset(env_id)
    return cfg.preset() if cfg.env_id == env_id else get_preset(env_id)


def _tuples(data: dict[str, Any], cls: type) -> dict[str, Any]:
    """JSON turns tuples into lists; turn them back for the tuple-typed fields."""
    out = dict(data)
    for f in fields(cls):
        if f.name in out and isinstance(out[f.name], list):
            out[f.name] = tuple(out[f.name])
    return out


def option_flags() -> dict[str, bool]:
    """The options of a run's config by name (without the dashes), each with whether it is a
    switch (takes no value)."""
    out = {}
    for cls in (TrainConfig, RewardFitConfig):
        for f in fields(cls):
            flag, opt = flag_of(f), option_of(f)
            if flag and opt is not None:
                out[flag.lstrip("-")] = opt.kind == "switch"
    return out
