"""Environment presets: each task as the paper set it up, as data.

A preset says how to build the env (kwargs that remove the control penalty and the termination),
the episode horizon, the segment length, the label-rate constant, the reward scale, the labeller's
instructions and tuned agent hyperparameters. Any other Gymnasium id gets :func:`generic_preset`,
built from the env's own spaces and ``dt``; no code anywhere branches on an env name.

Agent hyperparameters are rl-baselines3-zoo's published tuned values (``hyperparams/ppo.yml``,
entries for the same tasks, MuJoCo v4 / classic control; ``trpo.yml``, ``sac.yml`` and ``a2c.yml``
for the MuJoCo tasks they list), with the paper's entropy bonus where the paper sets one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import gymnasium as gym

from rlhp.envs import FixedHorizon, TrueReward, quiet_repeated_mujoco_warnings
from rlhp.errors import RlhpError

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
    on_termination: Literal["continue", "reset"] = "continue"
    termination_penalty: float = 0.0
    action_penalty: float = 0.0
    label_rate_c: float = MUJOCO_LABEL_RATE_C
    reward_std: float = 1.0
    n_envs: int = 1
    # Environments per algorithm where an algorithm's tuned values use another number than
    # ``n_envs`` (e.g. the zoo's TRPO runs 2 on MuJoCo, its SAC and A2C 1); ``--n-envs`` wins.
    algo_n_envs: dict[str, int] = field(default_factory=dict)
    normalize: bool = True
    instructions: str = "Look at the clips and select the one in which better things happen."
    algo_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)

    def make_env(self, render_mode: str | None = None) -> gym.Env:
        """One environment with the fixed horizon and the true reward recorded in ``info``."""
        quiet_repeated_mujoco_warnings()
        env = gym.make(
            self.env_id,
            max_episode_steps=self.horizon,
            render_mode=render_mode,
            **self.env_kwargs,
        )
        env = FixedHorizon(env, self.horizon, self.on_termination, self.termination_penalty)
        return TrueReward(env, self.action_penalty)

    def with_overrides(self, **changes: Any) -> EnvPreset:
        return replace(self, **changes)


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


def _mujoco(env_id: str, dt: float, ppo: dict[str, Any], **kw: Any) -> EnvPreset:
    kw.setdefault("horizon", 1000)
    kw.setdefault("segment_steps", _segment_steps(dt))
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


def generic_preset(env_id: str) -> EnvPreset:
    """Defaults for a Gymnasium id without a preset, derived from the env itself."""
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
    return EnvPreset(env_id=env_id, horizon=horizon, segment_steps=min(seg, horizon))


def get_preset(env_id: str) -> EnvPreset:
    """The preset for ``env_id``: a paper preset, or generic defaults for any registered env."""
    if env_id in PRESETS:
        return PRESETS[env_id]
    if env_id not in gym.registry:
        close = [k for k in PRESETS if k.split("-")[0].lower() == env_id.split("-")[0].lower()]
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise RlhpError(f"unknown environment {env_id!r}{hint}")
    return generic_preset(env_id)
