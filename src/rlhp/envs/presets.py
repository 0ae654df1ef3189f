"""Environment presets: each task as the paper set it up, as data.

A preset says how to build the env (kwargs that remove the control penalty and the termination),
the episode horizon, the segment length, the label-rate constant, the reward scale, the labeller's
instructions and tuned agent hyperparameters. Any other Gymnasium id gets :func:`generic_preset`,
built from the env's own spaces and ``dt`` and from rl-baselines3-zoo's tuned values where the zoo
lists the env (:mod:`rlhp.envs.zoo`); no code anywhere branches on an env name.

Agent hyperparameters are rl-baselines3-zoo's published tuned values (``hyperparams/ppo.yml``,
entries for the same tasks, MuJoCo v4 / classic control; ``trpo.yml``, ``sac.yml`` and ``a2c.yml``
for the MuJoCo tasks they list), with the paper's entropy bonus where the paper sets one. So is
the normalisation, per algorithm: the zoo runs PPO, A2C and TRPO on MuJoCo under ``VecNormalize``
and SAC without it.

Envs of the user's own are taken in two ways, both of which reach the worker processes (started
with ``spawn``, so they run none of the caller's registrations):

* ``module:EnvId``, Gymnasium's way to name an env that a module registers when imported: the
  preset keeps the whole string as its ``env_id``, so ``gym.make(preset.env_id)`` imports the
  module in whichever process makes the env, and a resumed run or a report finds it the same way.
* an id registered in the caller's process (``gym.register("MyEnv-v0", entry_point=MyEnv)``):
  the preset carries the env's :class:`~gymnasium.envs.registration.EnvSpec`, captured when the
  preset is built, and :meth:`EnvPreset.make_env` registers it where the id is missing. Its entry
  point must then be picklable: a class or function defined at module level, or a
  ``"module:Class"`` string.
"""

from __future__ import annotations

import functools
import pickle
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

from rlhp.agents.factory import ALGORITHMS
from rlhp.core.errors import RlhpError
from rlhp.envs.melody import ENV_ID as MELODY_ID
from rlhp.envs.melody import LENGTH as MELODY_LENGTH
from rlhp.envs.melody import PHRASE as MELODY_PHRASE
from rlhp.envs.melody import register as register_melody
from rlhp.envs.observations import composite_obs
from rlhp.envs.pixels import (
    END_PENALTY,
    MINATAR_GAMES,
    atari_wrappers,
    minatar_wrappers,
    register_atari,
    register_minatar,
)
from rlhp.envs.suites import (
    METAWORLD_TASKS,
    dmc_wrappers,
    fetch_wrappers,
    metaworld_wrappers,
    minigrid_wrappers,
    register_dmc,
    register_metaworld,
    register_minigrid,
    register_robotics,
)
from rlhp.envs.wrappers import (
    FixedHorizon,
    GroundContacts,
    TrueReward,
    ensure_registered,
    find_env_spec,
    quiet_repeated_mujoco_warnings,
    split_env_id,
)
from rlhp.envs.zoo import LinearSchedule, zoo_values

# Paper A.1: segments of 1.5 s of simulated time, "which varies from 15 to 60 timesteps".
SEGMENT_SECONDS = 1.5
SEGMENT_STEPS_RANGE = (15, 60)
# Paper A.1: label rate proportional to 2e6 / (T + 2e6) for the robotics tasks.
MUJOCO_LABEL_RATE_C = 2e6

_ZOO_MUJOCO_NET = {
    "log_std_init": -2.0,
    "ortho_init": False,
    "activation_fn": "relu",
    "net_arch": {"pi": [256, 256], "vf": [256, 256]},
}


@dataclass(frozen=True)
class EnvPreset:
    """How rlhp builds and trains on one task."""

    env_id: str
    horizon: int
    segment_steps: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    action_penalty: float = 0.0
    label_rate_c: float = MUJOCO_LABEL_RATE_C
    reward_std: float = 1.0
    n_envs: int = 1
    # Environments per algorithm where an algorithm's tuned values use another number than
    # ``n_envs`` (e.g. the zoo's TRPO runs 2 on MuJoCo, its SAC and A2C 1); ``--n-envs`` wins.
    algo_n_envs: dict[str, int] = field(default_factory=dict)
    # Whether training runs under ``VecNormalize``, for algorithms without an entry in
    # ``algo_normalize``; see :meth:`normalize_for`.
    normalize: bool = True
    algo_normalize: dict[str, bool] = field(default_factory=dict)
    instructions: str = "Look at the clips and select the one in which better things happen."
    algo_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)
    # The registry entry of an env without a paper preset, so that a process that never ran the
    # env's registration (a spawned worker) can make it; ``None`` in the paper presets, whose
    # envs Gymnasium registers in every process.
    env_spec: EnvSpec | None = None
    # Pixel tasks (:mod:`rlhp.envs.pixels`): called before the env is made (registers its ids), and
    # wraps the env as made (preprocessing, masks, endless play) before rlhp's own wrappers.
    # Module-level functions or ``functools.partial`` of them, so a preset still pickles. A
    # wrapped env keeps its own time limit; ``horizon`` then only bounds evaluation and clips.
    register: Callable[[], None] | None = None
    wrap: Callable[[gym.Env], gym.Env] | None = None
    # The Stable-Baselines3 policy class by name ("CnnPolicy" for frames).
    policy: str = "MlpPolicy"
    # Values of :class:`rlhp.config.TrainConfig` this task wants where the user gave none
    # (``steps``, ``labels``, ``initial_labels``, ``eval_every``, ...).
    run_defaults: dict[str, Any] = field(default_factory=dict)
    # MuJoCo: which body parts touch the ground, appended to the observation
    # (:class:`~rlhp.envs.wrappers.GroundContacts`, ``--observe-contacts``).
    observe_contacts: bool = False

    def normalize_for(self, algo: str) -> bool:
        """Whether ``algo`` trains under ``VecNormalize`` (its own entry, else ``normalize``)."""
        return self.algo_normalize.get(algo, self.normalize)

    def make_env(self, render_mode: str | None = None) -> gym.Env:
        """One environment with the fixed horizon and the true reward recorded in ``info``."""
        quiet_repeated_mujoco_warnings()
        if self.register is not None:
            self.register()
        ensure_registered(self.env_id, self.env_spec)
        if self.wrap is None:
            env = gym.make(
                self.env_id,
                max_episode_steps=self.horizon,
                render_mode=render_mode,
                **self.env_kwargs,
            )
        else:
            env = self.wrap(gym.make(self.env_id, render_mode=render_mode, **self.env_kwargs))
        if self.observe_contacts:
            env = GroundContacts(env)
        env = FixedHorizon(env, self.horizon)
        # Dict and Tuple observations as the flat Dict of their numeric parts
        # (rlhp.envs.observations): what SB3's MultiInputPolicy and r̂ both read.
        return composite_obs(TrueReward(env, self.action_penalty))

    def with_overrides(self, **changes: Any) -> EnvPreset:
        return replace(self, **changes)

    def __getstate__(self) -> dict[str, Any]:
        # Sent to a worker process: say which env cannot go, not just that a pickle failed.
        if self.env_spec is not None:
            try:
                pickle.dumps(self.env_spec)
            except Exception as exc:
                raise RlhpError(
                    f"{self.env_id} cannot be sent to the worker processes: its entry point "
                    f"{self.env_spec.entry_point!r} cannot be pickled ({exc}); register a class "
                    "or function defined at module level (or a 'module:Class' string), or run "
                    "with --sync"
                ) from None
        return dict(self.__dict__)


def _segment_steps(dt: float) -> int:
    lo, hi = SEGMENT_STEPS_RANGE
    return int(min(hi, max(lo, round(SEGMENT_SECONDS / dt))))


# rl-baselines3-zoo's values for the other algorithms on the MuJoCo tasks it lists
# (hyperparams/trpo.yml "Mujoco Envs", sac.yml and a2c.yml "Mujoco Envs": HalfCheetah, Hopper,
# Walker2d, Ant, Swimmer). Swimmer's gamma is 0.9999. Their n_envs: TRPO 2, SAC and A2C 1.
_ZOO_TRPO_MUJOCO = {
    "batch_size": 128,
    "n_steps": 1024,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "sub_sampling_factor": 1,
    "cg_max_steps": 25,
    "cg_damping": 0.1,
    "n_critic_updates": 20,
    "learning_rate": 1e-3,
}
_ZOO_N_ENVS = {"trpo": 2, "sac": 1, "a2c": 1}
_ZOO_OTHERS = {
    "HalfCheetah-v5": {"trpo": {**_ZOO_TRPO_MUJOCO, "target_kl": 0.04}},
    "Hopper-v5": {"trpo": _ZOO_TRPO_MUJOCO},
    "Walker2d-v5": {"trpo": _ZOO_TRPO_MUJOCO},
    "Ant-v5": {"trpo": _ZOO_TRPO_MUJOCO},
    "Swimmer-v5": {
        "trpo": {**_ZOO_TRPO_MUJOCO, "gamma": 0.9999},
        "sac": {"learning_starts": 10_000, "gamma": 0.9999},
        "a2c": {"gamma": 0.9999},
    },
}


# The zoo normalises PPO, A2C and TRPO on MuJoCo ("normalize: true" in ppo.yml's MuJoCo entries
# and in the "mujoco-defaults" of a2c.yml and trpo.yml) and never SAC (sac.yml has no normalize).
_ZOO_MUJOCO_NORMALIZE = {"ppo": True, "a2c": True, "trpo": True, "sac": False}


def _mujoco(env_id: str, dt: float, ppo: dict[str, Any], **kw: Any) -> EnvPreset:
    kw.setdefault("horizon", 1000)
    kw.setdefault("segment_steps", _segment_steps(dt))
    kw.setdefault("algo_normalize", dict(_ZOO_MUJOCO_NORMALIZE))
    zoo = _ZOO_OTHERS.get(env_id)
    if zoo is None:
        # Not in the zoo's MuJoCo lists: the paper's TRPO discounting (A.1), SB3's defaults.
        algos = {"ppo": ppo, "trpo": {"gamma": 0.995, "gae_lambda": 0.97}}
    else:
        algos = {"ppo": ppo, "sac": {"learning_starts": 10_000}, **zoo}
        kw.setdefault("algo_n_envs", dict(_ZOO_N_ENVS))
    return EnvPreset(env_id=env_id, algo_kwargs=algos, **kw)


_WALK = "Look at the clips and select the one in which the robot moves forward (to the right) faster, without falling over."

PRESETS: dict[str, EnvPreset] = {
    p.env_id: p
    for p in [
        _mujoco(
            "HalfCheetah-v5",
            0.05,
            {
                "batch_size": 64,
                "n_steps": 512,
                "gamma": 0.98,
                "learning_rate": 2.0633e-05,
                "ent_coef": 0.000401762,
                "clip_range": 0.1,
                "n_epochs": 20,
                "gae_lambda": 0.92,
                "max_grad_norm": 0.8,
                "vf_coef": 0.58096,
                "policy_kwargs": _ZOO_MUJOCO_NET,
            },
            env_kwargs={"ctrl_cost_weight": 0.0},
            instructions="Look at the clips and select the one in which the cheetah runs forward (to the right) faster.",
            # Half the labels on the random policy's clips, as Swimmer's. 150k steps, 700
            # labels, 5 seeds: lowest 0.67 of the true-reward mean with half, 0.37 with the
            # paper's quarter (IQM 1.05 and 1.08); on 3 seeds half is ahead at 100 labels and
            # level at 200 and 350, and reaches 0.9 from 350 (docs/results.md, 2026-12-20).
            run_defaults={"initial_label_fraction": 0.5},
        ),
        _mujoco(
            "Hopper-v5",
            0.008,
            {
                "batch_size": 32,
                "n_steps": 512,
                "gamma": 0.999,
                "learning_rate": 9.80828e-05,
                "ent_coef": 0.00229519,
                "clip_range": 0.2,
                "n_epochs": 5,
                "gae_lambda": 0.99,
                "max_grad_norm": 0.7,
                "vf_coef": 0.835671,
                "policy_kwargs": _ZOO_MUJOCO_NET,
            },
            env_kwargs={"ctrl_cost_weight": 0.0, "terminate_when_unhealthy": False},
            instructions=_WALK,
            # The paper's own algorithm (TRPO, §3.1.1) with the zoo's values. On this
            # fixed-horizon Hopper PPO with the zoo's values (tuned with termination) learns to
            # stand, or stands and lies down, on the true reward itself; TRPO hops. 150k steps,
            # 5 seeds, 700 labels (docs/results.md, 2026-12-17): with TRPO every seed scores
            # 0.79-1.01 of TRPO's true-reward mean (IQM 0.93); with PPO 0.27-1.23 of PPO's (0.50).
            run_defaults={"algo": "trpo"},
        ),
        _mujoco(
            "Walker2d-v5",
            0.008,
            {
                "batch_size": 32,
                "n_steps": 512,
                "gamma": 0.99,
                "learning_rate": 5.05041e-05,
                "ent_coef": 0.000585045,
                "clip_range": 0.1,
                "n_epochs": 20,
                "gae_lambda": 0.95,
                "max_grad_norm": 1.0,
                "vf_coef": 0.871923,
                "policy_kwargs": _ZOO_MUJOCO_NET,
            },
            env_kwargs={"ctrl_cost_weight": 0.0, "terminate_when_unhealthy": False},
            instructions=_WALK,
        ),
        _mujoco(
            "Swimmer-v5",
            0.04,
            {
                "gamma": 0.9999,
                "n_steps": 1024,
                "batch_size": 256,
                "learning_rate": 6e-4,
                "gae_lambda": 0.98,
                "ent_coef": 0.001,
            },
            env_kwargs={"ctrl_cost_weight": 0.0},
            n_envs=4,
            instructions="Look at the clips and select the one in which the swimmer moves forward (to the right) faster.",
            # Half the labels on the random policy's clips, not the paper's quarter (A.1). With
            # a quarter, one seed in five kept to the slow gait its first reward models paid
            # for (lowest 0.28 of the true-reward mean); with half, every seed swam (0.78-1.03,
            # IQM 0.96). 300k steps, 700 labels (docs/results.md, 2026-12-17). HalfCheetah's
            # preset does the same; on Hopper (TRPO) the same change lost a seed.
            run_defaults={"initial_label_fraction": 0.5},
        ),
        _mujoco(
            "Ant-v5",
            0.05,
            {"ent_coef": 0.01},
            env_kwargs={"ctrl_cost_weight": 0.0, "terminate_when_unhealthy": False},
            instructions=_WALK,
        ),
        _mujoco(
            "Reacher-v5",
            0.02,
            {
                "batch_size": 32,
                "n_steps": 512,
                "gamma": 0.9,
                "learning_rate": 0.000104019,
                "ent_coef": 7.52585e-08,
                "clip_range": 0.3,
                "n_epochs": 5,
                "gae_lambda": 1.0,
                "max_grad_norm": 0.9,
                "vf_coef": 0.950368,
            },
            env_kwargs={"reward_control_weight": 0.0},
            horizon=50,
            # The episode is 50 steps (1 s); a 1.5 s segment would not fit in it.
            segment_steps=25,
            instructions="Look at the clips and select the one in which the arm's tip stays closer to the red target.",
        ),
        _mujoco(
            "InvertedPendulum-v5",
            0.04,
            {
                "batch_size": 64,
                "n_steps": 32,
                "gamma": 0.999,
                "learning_rate": 0.000222425,
                "ent_coef": 1.37976e-07,
                "clip_range": 0.4,
                "n_epochs": 5,
                "gae_lambda": 0.9,
                "max_grad_norm": 0.3,
                "vf_coef": 0.19816,
            },
            instructions="Look at the clips and select the one in which the pole stays upright.",
        ),
        _mujoco(
            "InvertedDoublePendulum-v5",
            0.05,
            {
                "batch_size": 512,
                "n_steps": 128,
                "gamma": 0.98,
                "learning_rate": 0.000155454,
                "ent_coef": 1.05057e-06,
                "clip_range": 0.4,
                "n_epochs": 10,
                "gae_lambda": 0.8,
                "max_grad_norm": 0.5,
                "vf_coef": 0.695929,
            },
            instructions="Look at the clips and select the one in which the double pole stays upright and still.",
        ),
        EnvPreset(
            env_id="CartPole-v1",
            horizon=500,
            segment_steps=_segment_steps(0.02),
            n_envs=8,
            normalize=False,
            algo_kwargs={
                "ppo": {
                    "n_steps": 32,
                    "batch_size": 256,
                    "gae_lambda": 0.8,
                    "gamma": 0.98,
                    "n_epochs": 20,
                    "ent_coef": 0.0,
                    "learning_rate": 0.001,
                    "clip_range": 0.2,
                }
            },
            instructions="Look at the clips and select the one in which the pole stays upright and the cart stays near the centre.",
        ),
        EnvPreset(
            env_id="Pendulum-v1",
            horizon=200,
            segment_steps=_segment_steps(0.05),
            # Pendulum-v1 charges 0.001·u² for torque; a person cannot see torque.
            action_penalty=0.001,
            n_envs=4,
            normalize=False,
            label_rate_c=2e5,
            algo_kwargs={
                "ppo": {
                    "n_steps": 1024,
                    "gae_lambda": 0.95,
                    "gamma": 0.9,
                    "n_epochs": 10,
                    "ent_coef": 0.0,
                    "learning_rate": 1e-3,
                    "clip_range": 0.2,
                    "use_sde": True,
                    "sde_sample_freq": 4,
                }
            },
            instructions="Look at the clips and select the one in which the pendulum is closer to upright and steadier.",
        ),
        EnvPreset(
            env_id="MountainCarContinuous-v0",
            horizon=999,
            segment_steps=50,
            # MountainCarContinuous-v0 charges 0.1·a² for power; removed as a torque penalty.
            action_penalty=0.1,
            label_rate_c=2e5,
            algo_kwargs={
                "ppo": {
                    "batch_size": 256,
                    "n_steps": 8,
                    "gamma": 0.9999,
                    "learning_rate": 7.77e-05,
                    "ent_coef": 0.00429,
                    "clip_range": 0.1,
                    "n_epochs": 10,
                    "gae_lambda": 0.9,
                    "max_grad_norm": 5.0,
                    "vf_coef": 0.19,
                    "use_sde": True,
                    "policy_kwargs": {"log_std_init": -3.29, "ortho_init": False},
                }
            },
            instructions="Look at the clips and select the one in which the car gets higher up the right hill.",
        ),
    ]
}


# -- pixels: Atari (paper §3.1.2, A.2) and MinAtar --------------------------------------------

# Paper A.2: 25-step segments (1.7 s at 15 agent steps per second), the label rate
# ∝ 5·10⁶ / (T + 5·10⁶), 500 labels from the random policy before RL, and r̂ normalised to a
# standard deviation of 0.05.
ATARI_SEGMENT_STEPS = 25
ATARI_LABEL_RATE_C = 5e6
ATARI_INITIAL_LABELS = 500
ATARI_REWARD_STD = 0.05
# Paper §3.1.2: 10M steps, and 5.5k labels in its main comparison with the true reward.
ATARI_STEPS = 10_000_000
ATARI_LABELS = 5_500

# Paper A.2's A2C: 16 envs, n = 5, lr 7·10⁻⁴ decaying linearly, entropy 0.01, RMSProp
# (α = 0.99, ε = 10⁻⁵), γ = 0.99; SB3's A2C uses RMSProp with α = 0.99 by default.
_PAPER_A2C = {
    "n_steps": 5,
    "learning_rate": LinearSchedule(7e-4),
    "ent_coef": 0.01,
    "gamma": 0.99,
    "vf_coef": 0.5,
    "use_rms_prop": True,
    "rms_prop_eps": 1e-5,
}
# rl-baselines3-zoo's PPO on Atari (hyperparams/ppo.yml "atari"): 8 envs.
_ZOO_PPO_ATARI = {
    "n_steps": 128,
    "n_epochs": 4,
    "batch_size": 256,
    "learning_rate": LinearSchedule(2.5e-4),
    "clip_range": LinearSchedule(0.1),
    "vf_coef": 0.5,
    "ent_coef": 0.01,
}

# Rows and columns (84×84, after preprocessing) that show the score, read off each game's
# frames; BeamRider's block includes its count of enemies left, Enduro's its speedometer and
# odometer panel (A.2 names both).
_ATARI_MASKS: dict[str, tuple[tuple[int, int, int, int], ...]] = {
    "BeamRider": ((0, 17, 0, 84),),
    "Breakout": ((0, 6, 0, 84),),
    "Enduro": ((62, 84, 0, 84),),
    "Pong": ((0, 8, 0, 84),),
    "Qbert": ((0, 12, 0, 84),),
    "Seaquest": ((0, 7, 0, 84),),
    "SpaceInvaders": ((0, 10, 0, 84),),
}
_ATARI_INSTRUCTIONS = {
    "BeamRider": "Select the clip in which the ship destroys more enemies and is not hit.",
    "Breakout": "Select the clip in which the paddle hits the ball and more bricks are broken; missing the ball is bad.",
    "Enduro": "Select the clip in which the car passes more cars and does not crash or slow down.",
    "Pong": "Select the clip in which the right-hand paddle (the agent's) returns the ball and scores more points.",
    "Qbert": "Select the clip in which Q*bert changes the colour of more cubes and does not fall off or get caught.",
    "Seaquest": "Select the clip in which the submarine shoots more enemies, rescues divers and surfaces before its air runs out.",
    "SpaceInvaders": "Select the clip in which the cannon shoots more invaders and is not hit.",
}


def _atari(game: str) -> EnvPreset:
    # A.2: the end of a game is penalised in every game but Pong (whose game lasts to 21 points).
    penalty = 0.0 if game == "Pong" else END_PENALTY
    return EnvPreset(
        env_id=f"ALE/{game}-v5",
        # Bounds an evaluation game and a clip (10⁴ agent steps, 11 minutes of play).
        horizon=10_000,
        segment_steps=ATARI_SEGMENT_STEPS,
        # The emulator's every frame (AtariPreprocessing skips), no sticky actions (the paper's
        # Gym Atari had none).
        env_kwargs={"frameskip": 1, "repeat_action_probability": 0.0},
        label_rate_c=ATARI_LABEL_RATE_C,
        reward_std=ATARI_REWARD_STD,
        n_envs=16,
        algo_n_envs={"ppo": 8},
        normalize=False,
        instructions=_ATARI_INSTRUCTIONS[game],
        algo_kwargs={"a2c": _PAPER_A2C, "ppo": _ZOO_PPO_ATARI},
        register=register_atari,
        wrap=functools.partial(atari_wrappers, regions=_ATARI_MASKS[game], end_penalty=penalty),
        policy="CnnPolicy",
        run_defaults={
            "algo": "a2c",
            "steps": ATARI_STEPS,
            "labels": ATARI_LABELS,
            "initial_labels": ATARI_INITIAL_LABELS,
            "eval_every": 250_000,
            # Games are evaluated on the sampled policy, as RL Baselines3 Zoo does: a game's most
            # likely action can stand still (a MinAtar Freeway policy: 0.0 so, 6.9 sampled).
            "eval_deterministic": False,
            "checkpoint_every": 500_000,
            # Paper A.2: fitting uses the most recent 3,000 labels.
            "label_window": 3_000,
            # The paper's minibatch of 64 pairs, 8 at a time through the CNN: one step held
            # 3.1 GB whole and 0.5 GB so, and was no slower (benchmarks/fit_memory.py).
            "fit": {"micro_batch": 8},
        },
    )


# MinAtar's games at CPU scale: PPO with a small CNN over the 10×10 grid (one 3×3 convolution,
# 16 filters, as in MinAtar's own baselines), the paper's Atari label settings scaled to 1M steps.
_MINATAR_PPO = {
    "n_steps": 128,
    "n_epochs": 4,
    "batch_size": 256,
    "learning_rate": 2.5e-4,
    "clip_range": 0.2,
    "ent_coef": 0.01,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "policy_kwargs": {
        "features_extractor_class": "rlhp.agents.policies:SmallFrameCNN",
        "normalize_images": False,
        "net_arch": [],
    },
}
_MINATAR_INSTRUCTIONS = {
    "Asterix": "Select the clip in which the player collects more treasure and avoids the enemies.",
    "Breakout": "Select the clip in which the paddle keeps the ball in play and more bricks are broken.",
    "Freeway": "Select the clip in which the chicken crosses the road more often without being hit.",
    "Seaquest": "Select the clip in which the submarine shoots more enemies, rescues divers and surfaces in time.",
    "SpaceInvaders": "Select the clip in which the cannon shoots more aliens and is not hit.",
}


# r̂'s standard deviation on MinAtar: about that of the games' own per-step reward (0.2-0.3 on
# Breakout and SpaceInvaders), so that PPO's entropy bonus weighs against r̂ as it does against
# the score in a true-reward run. The paper's 0.05 was for A2C on Atari; with it, PPO here
# scored 4.0 / 10.7 (Breakout / SpaceInvaders, mean of 3 seeds) against 4.5 / 13.3 with 0.3
# (docs/results.md, MinAtar).
MINATAR_REWARD_STD = 0.3


# A game that ends on a timer, never by a loss, gets no end penalty (as Pong on Atari): Freeway
# stops after 2,500 steps whatever the chicken does. (Freeway does not learn from 25-step clips
# either way on 1,000 labels: the random policy's clips hardly ever cross, so its first pairs
# are ties; docs/results.md, MinAtar.)
_MINATAR_TIMED = frozenset({"Freeway"})


def _minatar(game: str) -> EnvPreset:
    penalty = 0.0 if game in _MINATAR_TIMED else END_PENALTY
    return EnvPreset(
        env_id=f"MinAtar/{game}-v1",
        horizon=2_000,
        segment_steps=ATARI_SEGMENT_STEPS,
        label_rate_c=ATARI_LABEL_RATE_C / 10,
        reward_std=MINATAR_REWARD_STD,
        n_envs=8,
        normalize=False,
        instructions=_MINATAR_INSTRUCTIONS[game],
        algo_kwargs={
            "ppo": _MINATAR_PPO,
            "a2c": {**_PAPER_A2C, "policy_kwargs": _MINATAR_PPO["policy_kwargs"]},
        },
        register=register_minatar,
        wrap=functools.partial(minatar_wrappers, end_penalty=penalty),
        policy="CnnPolicy",
        run_defaults={
            "steps": 1_000_000,
            "labels": 1_000,
            "initial_labels": 200,
            "eval_every": 100_000,
            "eval_episodes": 8,
            "eval_deterministic": False,
            "label_window": 3_000,
            # On 2 CPU cores a CNN fit step over 32 pairs of 25 frames takes ~0.3 s: shorter
            # fits and a shorter pre-training than the paper's 200 epochs keep r̂ current.
            "fit": {"batch_size": 32, "max_steps_per_fit": 50, "pretrain_epochs": 50},
        },
    )


PRESETS.update({p.env_id: p for p in [*map(_atari, _ATARI_MASKS), *map(_minatar, MINATAR_GAMES)]})


# The melody (rlhp.envs.melody): a clip is one phrase, two bars (16 eighth notes, 4 s), long
# enough to hear a phrase; MusicRL's raters judged 10 s clips, the paper's 1-2 s clips are too
# short to hear one. The true reward is the taste rules' score.
PRESETS[MELODY_ID] = EnvPreset(
    env_id=MELODY_ID,
    horizon=MELODY_LENGTH,
    segment_steps=MELODY_PHRASE,
    label_rate_c=5e5,
    reward_std=1.0,
    n_envs=8,
    normalize=False,
    instructions=(
        "Listen to both melodies (a plays the left one, d the right one, s both in turn) and "
        "choose the one you like better."
    ),
    algo_kwargs={
        "ppo": {
            "n_steps": 256,
            "batch_size": 256,
            "n_epochs": 10,
            "gamma": 0.95,
            "gae_lambda": 0.95,
            "learning_rate": 3e-4,
            "ent_coef": 0.01,
        }
    },
    register=register_melody,
    run_defaults={"steps": 300_000, "labels": 600, "eval_every": 30_000, "eval_episodes": 20},
)


# The suites of rlhp.envs.suites, each an optional extra. Their observations are Dicts (but
# Meta-World's), read by SB3's MultiInputPolicy and r̂'s per-part encoders; the paper's fixed
# horizon is each env's own episode length, with its end made absorbing where the env ends early.
# rl-baselines3-zoo's ppo.yml, minigrid-defaults (solves DoorKey-5x5 in 1e5), with an entropy
# bonus of 0.01 (the zoo's is 0), as the paper gives its Atari agents: on r̂ without it the
# policy settled on one action within 50k steps (measured, DoorKey-5x5).
_MINIGRID_PPO = {
    "n_steps": 128,
    "batch_size": 64,
    "gae_lambda": 0.95,
    "gamma": 0.99,
    "n_epochs": 10,
    "ent_coef": 0.01,
    "learning_rate": 2.5e-4,
    "clip_range": 0.2,
}
# PEBBLE's SAC (Lee et al. 2021, Table 4 for Meta-World and DMC): 3×256 networks, batch 512
# (256 here for 2 CPU cores), lr 3e-4 (1e-4 for the actor there), initial temperature 0.1.
_PEBBLE_SAC = {
    "learning_rate": 3e-4,
    "batch_size": 256,
    "gamma": 0.99,
    "tau": 0.005,
    "ent_coef": "auto_0.1",
    "learning_starts": 1000,
    "policy_kwargs": {"net_arch": [256, 256, 256]},
}


def _minigrid(env_id: str, horizon: int, instructions: str, **run: Any) -> EnvPreset:
    return EnvPreset(
        env_id=env_id,
        horizon=horizon,
        segment_steps=25,  # paper A.2: 25-step clips where no simulated time is defined
        label_rate_c=5e5,
        n_envs=8,
        algo_normalize=dict(_ZOO_MUJOCO_NORMALIZE),
        instructions=instructions,
        algo_kwargs={"ppo": dict(_MINIGRID_PPO)},
        register=register_minigrid,
        wrap=minigrid_wrappers,
        # A deterministic grid policy turns on the spot where its best action is uncertain:
        # evaluations sample, as training does.
        run_defaults={"eval_deterministic": False, **run},
    )


def _fetch(env_id: str, instructions: str) -> EnvPreset:
    return EnvPreset(
        env_id=env_id,
        horizon=50,  # the Fetch tasks' own episode (2 s of simulated time)
        segment_steps=25,
        label_rate_c=5e5,
        n_envs=8,
        algo_n_envs={"sac": 1},
        algo_normalize=dict(_ZOO_MUJOCO_NORMALIZE),
        instructions=instructions,
        algo_kwargs={
            "ppo": {
                "n_steps": 256,
                "batch_size": 256,
                "n_epochs": 10,
                "gamma": 0.95,
                "learning_rate": 3e-4,
                "ent_coef": 0.0,
            },
            "sac": {**_PEBBLE_SAC, "gamma": 0.95},
        },  # fmt: skip
        register=register_robotics,
        wrap=fetch_wrappers,
        run_defaults={"steps": 300_000, "labels": 500, "eval_every": 30_000},
    )


def _metaworld(task: str) -> EnvPreset:
    what = task.removesuffix("-v3").replace("-", " ")
    return EnvPreset(
        env_id=f"rlhp/MetaWorld-{task}",
        horizon=500,  # Meta-World's own episode
        segment_steps=50,  # PEBBLE's segments on Meta-World
        label_rate_c=5e5,
        n_envs=1,
        normalize=False,
        instructions=f"Select the clip in which the robot arm gets closer to doing the task ({what}).",
        algo_kwargs={"sac": dict(_PEBBLE_SAC)},
        register=register_metaworld,
        wrap=metaworld_wrappers,
        run_defaults={"algo": "sac", "steps": 200_000, "labels": 2_000, "eval_every": 20_000},
    )


def _dmc(env_id: str, instructions: str) -> EnvPreset:
    return EnvPreset(
        env_id=env_id,
        horizon=1000,  # DeepMind Control's own episode
        segment_steps=50,  # PEBBLE's segments on DMC
        n_envs=1,
        algo_normalize=dict(_ZOO_MUJOCO_NORMALIZE),
        instructions=instructions,
        algo_kwargs={"sac": dict(_PEBBLE_SAC)},
        register=register_dmc,
        wrap=dmc_wrappers,
        run_defaults={"algo": "sac", "steps": 500_000, "labels": 1_000, "eval_every": 50_000},
    )


_DOORKEY = ("Select the clip in which the agent (the red triangle) gets further with its task: "
            "picking up the key, opening the door with it, reaching the green square.")  # fmt: skip
PRESETS.update(
    {
        p.env_id: p
        for p in [
            _minigrid("MiniGrid-DoorKey-5x5-v0", 250, _DOORKEY,
                      steps=200_000, labels=400, eval_every=20_000),
            _minigrid("MiniGrid-Empty-5x5-v0", 100,
                      "Select the clip in which the agent (the red triangle) gets to the green "
                      "square sooner.", steps=50_000, labels=100, eval_every=10_000),
            _fetch("FetchReachDense-v4", "Select the clip in which the gripper gets closer to "
                   "the red target ball."),
            _fetch("FetchPushDense-v4", "Select the clip in which the black box gets pushed "
                   "closer to the red target."),
            *map(_metaworld, METAWORLD_TASKS),
            _dmc("dm_control/walker-walk-v0", "Select the clip in which the walker walks "
                 "forward (to the right) faster, upright."),
            _dmc("dm_control/cheetah-run-v0", _WALK),
        ]
    }
)  # fmt: skip


def _registered_spec(env_id: str) -> EnvSpec:
    """The env's registry entry (importing the module of a ``module:EnvId`` id); one-line errors."""
    try:
        spec = find_env_spec(env_id)
    except ModuleNotFoundError as exc:
        raise RlhpError(f"unknown environment {env_id!r}: {exc}") from None
    if spec is None:
        name = split_env_id(env_id)[1]
        close = [k for k in PRESETS if k.split("-")[0].lower() == name.split("-")[0].lower()]
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise RlhpError(f"unknown environment {env_id!r}{hint}")
    return spec


def generic_preset(env_id: str) -> EnvPreset:
    """Defaults for a Gymnasium id without a preset, derived from the env itself.

    ``env_id`` may be ``module:EnvId``. Each algorithm that rl-baselines3-zoo lists the env under
    gets the zoo's tuned values (:func:`rlhp.envs.zoo.zoo_values`: its SB3 arguments, ``n_envs`` and
    normalisation); the others get SB3's defaults, one env and ``VecNormalize``.
    """
    spec = _registered_spec(env_id)
    try:
        env = gym.make(env_id)
    except gym.error.Error as exc:
        raise RlhpError(f"unknown environment {env_id!r}: {exc}") from None
    try:
        spec_steps = env.spec.max_episode_steps if env.spec else None
        horizon = int(spec_steps) if spec_steps else 1000
        dt = getattr(env.unwrapped, "dt", None)
        # Paper A.2 uses 25-step segments where no simulated time is defined.
        seg = _segment_steps(float(dt)) if dt else 25
    finally:
        env.close()
    algo_kwargs: dict[str, dict[str, Any]] = {}
    algo_n_envs: dict[str, int] = {}
    algo_normalize: dict[str, bool] = {}
    for algo in ALGORITHMS:
        entry = zoo_values(algo, split_env_id(env_id)[1])
        if entry is not None:
            algo_kwargs[algo] = entry.algo_kwargs
            algo_n_envs[algo] = entry.n_envs
            algo_normalize[algo] = entry.normalize
    return EnvPreset(
        env_id=env_id,
        horizon=horizon,
        segment_steps=min(seg, horizon),
        algo_kwargs=algo_kwargs,
        algo_n_envs=algo_n_envs,
        algo_normalize=algo_normalize,
        env_spec=spec,
    )


def get_preset(env_id: str) -> EnvPreset:
    """The preset for ``env_id``: a paper preset, or generic defaults for any registered env.

    ``env_id`` may name a module to import first, ``module:EnvId`` (Gymnasium's convention).
    """
    if env_id in PRESETS:
        return PRESETS[env_id]
    return generic_preset(env_id)
