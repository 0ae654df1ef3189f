"""``rlhp train``: a run from its options."""

from __future__ import annotations

import argparse

from rlhp import config as C
from rlhp.cli.args import (
    _count_or_share,
    _integer,
    _widths,
    add_eval_policy_argument,
    eval_deterministic,
)
from rlhp.core.errors import RlhpError
from rlhp.loop.run import train
from rlhp.reward.config import REWARD_INPUTS, REWARD_OUTPUTS


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train an agent from preferences (or on the true reward)",
        description=(
            "Train an agent from a teacher's preferences over clips of its own behaviour. "
            f"With no options: {C.DEFAULT_ENV}, {C.DEFAULT_STEPS} steps, {C.DEFAULT_LABELS} "
            "synthetic labels. Tasks with their own scale (Atari, MinAtar) bring their own "
            "defaults for the options not given."
        ),
    )
    p.add_argument("--env", dest="env_id", default=C.DEFAULT_ENV, help="Gymnasium env id")
    p.add_argument(
        "--steps", type=_integer, default=None, help=f"env step budget (default {C.DEFAULT_STEPS})"
    )
    p.add_argument(
        "--labels", type=_integer, default=None, help=f"label budget (default {C.DEFAULT_LABELS})"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--run-dir", default=None, help="run directory (default: runs/ENV-sSEED)")
    p.add_argument(
        "--algo",
        default=None,
        help="|".join(C.ALGOS) + " (default: the task's own; ppo, trpo on Hopper, a2c on Atari)",
    )
    p.add_argument(
        "--device", default=None, help="|".join(C.DEVICES) + " for the policy and r̂ (default auto)"
    )
    p.add_argument(
        "--initial-labels",
        type=_count_or_share,
        default=None,
        metavar="N|P%",
        help="labels from the random policy before RL, a number or a share of --labels "
        "(default: 25%%)",
    )
    p.add_argument(
        "--end-penalty",
        type=float,
        default=None,
        help="Atari, MinAtar: a lost game's cost to synthetic teachers (default: -10, Pong 0)",
    )
    p.add_argument(
        "--show-game-ends",
        action="store_true",
        help="Atari, MinAtar: r̂'s agent sees each game's end as an episode's, as the baseline "
        "does (default: endless play, the paper's A.2)",
    )
    p.add_argument(
        "--pretrain-epochs",
        type=_integer,
        default=None,
        help="epochs of reward pre-training on the first labels (default: 200, the paper's)",
    )
    p.add_argument(
        "--reward-hidden",
        type=_widths,
        default=None,
        help="r̂'s hidden layers on vector observations, e.g. 64,64 (the paper's) or 128,128,128",
    )
    p.add_argument(
        "--reward-output",
        choices=REWARD_OUTPUTS,
        default=None,
        help="r̂'s last layer: linear (the paper's) or tanh, bounded (PEBBLE's)",
    )
    p.add_argument(
        "--label-window",
        type=_integer,
        default=None,
        help="fit r̂ on the most recent this many labels (default: all)",
    )
    p.add_argument(
        "--teacher",
        default="oracle",
        help="|".join(C.SYNTHETIC_TEACHERS) + "|human|python:MODULE:FUNC",
    )
    p.add_argument("--selection", default="disagreement", help="|".join(C.SELECTIONS))
    p.add_argument("--reward", default="learned", help="learned|true")
    p.add_argument("--ablation", default=None, help="|".join(C.ABLATIONS))
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: preset)")
    p.add_argument("--segment-steps", type=int, default=None, help="segment length in steps")
    p.add_argument(
        "--eval-every", type=_integer, default=None, help="env steps between evaluations"
    )
    add_eval_policy_argument(p, "default: the preset's; sampled on Atari and MinAtar")
    p.add_argument(
        "--checkpoint-every",
        type=_integer,
        default=None,
        help="env steps between checkpoints",
    )
    p.add_argument(
        "--video-every",
        type=_integer,
        default=None,
        help="env steps between short clips of the policy (RUN_DIR/videos/, TensorBoard)",
    )
    p.add_argument(
        "--sync",
        action="store_true",
        help="run policy, queries and fitting in one deterministic process (default: 3 processes)",
    )
    p.add_argument(
        "--max-label-lag",
        type=int,
        default=None,
        help="pause the policy when the teacher is this many labels behind the schedule",
    )
    p.add_argument(
        "--relabel-replay",
        action="store_true",
        help="sac: relabel the whole replay buffer with each new reward version (PEBBLE)",
    )
    p.add_argument(
        "--clips-per-query",
        type=int,
        default=None,
        help="segments per query, 2-6; above 2 the teacher ranks them (default 2)",
    )
    p.add_argument(
        "--answers-per-query",
        type=int,
        default=None,
        help="answers each query wants from different labellers (--teacher human or "
        "crowd:...; default 1)",
    )
    p.add_argument(
        "--reward-inputs",
        choices=REWARD_INPUTS,
        default=None,
        help="what r̂ sees (default: the paper's, obs+action on MuJoCo and the frames alone on "
        "Atari and MinAtar; on frames an action is given as one-hot planes)",
    )
    p.add_argument(
        "--equal-labellers",
        action="store_true",
        help="trust every labeller alike (the paper's ε for all answers) instead of weighting "
        "each by their estimated reliability",
    )
    p.add_argument(
        "--demos",
        default=None,
        help="demonstrations, a file of rlhp demos or minari:DATASET_ID: behaviour cloning "
        "first, and their clips preferred to the initial policy's (Ibarz et al. 2018)",
    )
    p.add_argument(
        "--bc-epochs", type=int, default=None, help="behaviour-cloning passes (default 20)"
    )
    p.add_argument(
        "--reset-critic",
        action="store_true",
        help="with --relabel-replay: new critic weights at the first reward version (PEBBLE)",
    )
    p.add_argument(
        "--pretrain-steps",
        type=_integer,
        default=None,
        help="env steps of unsupervised pre-training on a state-entropy reward before the "
        "first labels (PEBBLE; default 0: the random policy's clips, the paper's)",
    )
    p.add_argument(
        "--learning-starts",
        type=_integer,
        default=None,
        help="sac: random steps before learning starts (default: the preset's)",
    )
    p.add_argument(
        "--schedule", default=None, help="|".join(C.SCHEDULES) + ": how labels spread over a run"
    )
    p.add_argument(
        "--round-every",
        type=_integer,
        default=None,
        help="env steps between asking-and-fitting rounds (default: steps/100 in [1e3, 1e4])",
    )
    p.add_argument(
        "--method",
        default=None,
        help="|".join(C.METHODS) + ": a named set of the options above (default paper; "
        "pebble: SAC, relabelling, pre-training, 50-step segments, r̂ 3×128 tanh)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument("--host", default="127.0.0.1", help="labelling server address (--teacher human)")
    p.add_argument("--port", type=int, default=0, help="labelling server port (0: any free)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)


def config_from_args(args: argparse.Namespace) -> C.TrainConfig:
    cfg = C.TrainConfig.for_env(
        args.env_id,
        steps=args.steps,
        labels=args.labels,
        seed=args.seed,
        run_dir=args.run_dir or f"runs/{args.env_id.replace('/', '-')}-s{args.seed}",
        algo=args.algo,
        device=args.device,
        initial_labels=args.initial_labels if isinstance(args.initial_labels, int) else None,
        initial_label_fraction=(
            args.initial_labels if isinstance(args.initial_labels, float) else None
        ),
        label_window=args.label_window,
        end_penalty=args.end_penalty,
        show_game_ends=args.show_game_ends or None,
        teacher=args.teacher,
        selection=args.selection,
        reward=args.reward,
        ablation=args.ablation,
        sync=args.sync,
        n_envs=args.n_envs,
        segment_steps=args.segment_steps,
        progress=not args.no_progress,
        relabel_replay=args.relabel_replay or None,
        reset_critic=args.reset_critic or None,
        clips_per_query=args.clips_per_query,
        demos=args.demos,
        bc_epochs=args.bc_epochs,
        answers_per_query=args.answers_per_query,
        pretrain_steps=args.pretrain_steps,
        learning_starts=args.learning_starts,
        schedule=args.schedule,
        round_every=args.round_every,
        method=args.method,
        video_every=args.video_every,
    )
    if args.max_label_lag is not None:
        if args.max_label_lag < 0:
            raise RlhpError(f"--max-label-lag must be non-negative, got {args.max_label_lag}")
        cfg.max_label_lag = args.max_label_lag
    if args.checkpoint_every is not None:
        cfg.checkpoint_every = args.checkpoint_every
    if args.eval_every is not None:
        cfg.eval_every = args.eval_every
    deterministic = eval_deterministic(args)
    if deterministic is not None:
        cfg.eval_deterministic = deterministic
    if args.pretrain_epochs is not None:
        if args.pretrain_epochs < 1:
            raise RlhpError(f"--pretrain-epochs must be positive, got {args.pretrain_epochs}")
        cfg.fit.pretrain_epochs = args.pretrain_epochs
    if args.reward_hidden is not None:
        cfg.fit.hidden = args.reward_hidden
    if args.reward_output is not None:
        cfg.fit.output = args.reward_output
    if args.equal_labellers:
        cfg.fit.labeller_weights = False
    if args.reward_inputs is not None:
        cfg.fit.inputs = args.reward_inputs
    cfg.validate()
    return cfg


def _train(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    summary = train(cfg, resume=args.resume, host=args.host, port=args.port)
    print(
        f"done: {summary['env']} {summary['reward']} reward, {summary['env_steps']} steps, "
        f"{summary['labels_used']} labels, true return {summary['true_return']:.1f} "
        f"(random {summary['random_return']:.1f}); summary in {cfg.run_dir}/summary.json"
    )
    return 0
