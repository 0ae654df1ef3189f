"""Environment wrappers that make a Gymnasium task the way the paper used it (appendix A.1).

* :class:`FixedHorizon` removes the leak of variable-length episodes: the episode always lasts
  ``horizon`` steps, and a termination of the underlying task is hidden from the agent (the
  simulation goes on). What was the termination condition must be learned from the (learned)
  reward instead.
* :class:`TrueReward` puts the task's own reward, with action penalties removed, into
  ``info["true_reward"]`` and the simulator state before the step into ``info["render_state"]``.
* :class:`GroundContacts` adds to a MuJoCo task's observation which body parts touch the ground,
  as a person watching the clip sees them (``--observe-contacts``).

And the registry side of any Gymnasium env, a user's own included: :func:`find_env_spec` follows
Gymnasium's ``module:EnvId`` convention (import ``module``, then look ``EnvId`` up), and
:func:`ensure_registered` puts a captured :class:`~gymnasium.envs.registration.EnvSpec` back into
a process that never saw the registration (a worker started with ``spawn``).
"""

from __future__ import annotations

import importlib
import sys
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from rlhp.core.errors import RlhpError

# Gymnasium's v5 MuJoCo models still set ``<compiler settotalmass=...>``, which MuJoCo 4 reports as
# deprecated every time such a model is compiled, i.e. for every env made. rlhp makes many
# (evaluations, clip rendering), so these are shown once per process; every other MuJoCo warning
# is printed as MuJoCo prints it.
_ONCE_PER_PROCESS = ("compiler attribute 'settotalmass' is deprecated",)
_shown: set[str] = set()


def _mujoco_warning(message: str) -> None:
    for prefix in _ONCE_PER_PROCESS:
        if message.startswith(prefix):
            if prefix in _shown:
                return
            _shown.add(prefix)
    sys.stderr.write(f"WARNING: {message}\n")


def quiet_repeated_mujoco_warnings() -> None:
    """Show MuJoCo's known per-model deprecation warning once per process (idempotent).

    Leaves a warning handler that someone else installed in place.
    """
    try:
        import mujoco
    except ImportError:  # no MuJoCo, no MuJoCo warnings
        return
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_mujoco_warning)


def _is_classic_control(env: gym.Env) -> bool:
    return type(env.unwrapped).__module__.startswith("gymnasium.envs.classic_control")


def _own(env: gym.Env, name: str) -> Any:
    """``name`` of the env or of a wrapper around it (rlhp's suites give third-party envs their
    render state in a wrapper: :mod:`rlhp.envs.suites`), else ``None``."""
    try:
        return env.get_wrapper_attr(name)
    except AttributeError:
        return getattr(env.unwrapped, name, None)


def physics_state(env: gym.Env) -> np.ndarray | None:
    """The replayable simulator state of an env: MuJoCo's ``qpos ‖ qvel``, a classic-control
    task's own ``state`` (CartPole's cart and pole, Pendulum's angle and speed, Acrobot's two
    joints, MountainCar's position and speed, which its renderer draws from), or what an env of
    one's own (or a wrapper around it) gives from ``get_render_state()`` (an array; it restores
    it in ``set_render_state``); else ``None``."""
    unwrapped: Any = env.unwrapped
    own = _own(env, "get_render_state")
    if callable(own):
        return np.asarray(own(), dtype=np.float64).reshape(-1)
    data = getattr(unwrapped, "data", None)
    if data is not None and hasattr(data, "qpos"):
        return np.concatenate([data.qpos, data.qvel]).astype(np.float64)
    if _is_classic_control(env) and getattr(unwrapped, "state", None) is not None:
        return np.array(unwrapped.state, dtype=np.float64).reshape(-1)
    return None


def aim_at_robot(env: gym.Env) -> None:
    """Aim a MuJoCo env's free render camera at the robot's root body (call before each render).

    Gymnasium's locomotion tasks render through a free camera aimed where the robot starts: a
    robot that runs leaves the picture within seconds (HalfCheetah after ~100 steps). Envs with
    a fixed or named camera, and non-MuJoCo envs, are left alone.
    """
    unwrapped: Any = env.unwrapped
    renderer = getattr(unwrapped, "mujoco_renderer", None)
    if renderer is None or renderer.camera_id not in (None, -1):
        return
    viewer = renderer._get_viewer(unwrapped.render_mode)
    cam = getattr(viewer, "cam", None)
    if cam is not None and cam.type == 0:  # mjCAMERA_FREE
        cam.lookat[:] = unwrapped.data.xpos[1]  # body 0 is the world, 1 the robot's root


def set_physics_state(env: gym.Env, state: np.ndarray) -> None:
    """Restore a state captured by :func:`physics_state` (used to render clips)."""
    unwrapped: Any = env.unwrapped
    own = _own(env, "set_render_state")
    if callable(own):
        own(np.asarray(state))
    elif hasattr(unwrapped, "model") and hasattr(unwrapped, "set_state"):  # a MujocoEnv
        nq = unwrapped.model.nq
        unwrapped.set_state(state[:nq], state[nq:])
    elif _is_classic_control(env):
        unwrapped.state = np.array(state, dtype=np.float64)
    else:
        raise TypeError(f"{type(unwrapped).__name__} has no state rlhp can restore")


class FixedHorizon(gym.Wrapper):
    """Episodes of exactly ``horizon`` steps; the agent never sees ``terminated=True``.

    After the task's termination condition the simulation goes on (a fallen Hopper lies on the
    ground and stops earning its healthy reward); ``info["task_terminated"]`` marks such steps.

    Args:
        env: the environment (its own time limit should be at least ``horizon``).
        horizon: episode length in steps.
    """

    def __init__(self, env: gym.Env, horizon: int) -> None:
        super().__init__(env)
        if horizon < 1:
            raise ValueError(f"horizon must be positive, got {horizon}")
        self.horizon = horizon
        self._t = 0

    def reset(self, **kwargs: Any):
        self._t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        with warnings.catch_warnings():
            # Stepping on after a termination is intended here; Gymnasium warns about it.
            warnings.filterwarnings("ignore", message=".*already returned terminated.*")
            warnings.filterwarnings("ignore", message=".*step.*terminated.*")
            obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += 1
        info = dict(info)
        if terminated:
            info["task_terminated"] = True
        # Our horizon is the only episode end the agent sees.
        truncated = self._t >= self.horizon
        return obs, reward, False, truncated, info


class TrueReward(gym.Wrapper):
    """Record the task's true reward and the simulator state in ``info``.

    ``action_penalty`` is the coefficient of a quadratic action cost that the underlying env
    subtracts; it is added back, since a person watching a clip cannot see torques (paper A.1).
    """

    def __init__(self, env: gym.Env, action_penalty: float = 0.0) -> None:
        super().__init__(env)
        self.action_penalty = action_penalty
        self._state: np.ndarray | None = None

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._state = physics_state(self.env)
        return obs, info

    def step(self, action):
        before = self._state
        obs, reward, terminated, truncated, info = self.env.step(action)
        reward = float(reward)
        if self.action_penalty:
            reward += self.action_penalty * float(np.sum(np.square(action)))
        self._state = physics_state(self.env)
        info = dict(info)
        info["true_reward"] = reward
        if before is not None:
            info["render_state"] = before
        return obs, reward, terminated, truncated, info


def touching_ground(model: Any, data: Any) -> set[int]:
    """The ids of the geoms that touch the ground in ``data``'s current contacts."""
    pairs = np.asarray(data.contact.geom[: data.ncon], dtype=np.int64).reshape(-1, 2)
    pairs = pairs[(pairs >= 0).all(axis=1)]  # a flex's contacts name no geom (-1)
    on_ground = np.asarray(model.geom_bodyid)[pairs] == 0
    other = np.where(on_ground[:, 0], pairs[:, 1], pairs[:, 0])
    return set(other[on_ground[:, 0] != on_ground[:, 1]].tolist())


def touching_ground_at(model: Any, data: Any, scratch: Any) -> set[int]:
    """:func:`touching_ground` at ``data``'s current positions, worked out in ``scratch`` (an
    ``MjData`` of the same model) so that the simulation's own data is left as it is.

    After a step, ``data.contact`` holds the contacts found at the start of its last substep,
    one substep behind the positions; on HalfCheetah that misread a foot in 6-9% of steps.
    """
    import mujoco

    scratch.qpos[:] = data.qpos
    scratch.mocap_pos[:] = data.mocap_pos
    scratch.mocap_quat[:] = data.mocap_quat
    mujoco.mj_kinematics(model, scratch)
    mujoco.mj_collision(model, scratch)
    return touching_ground(model, scratch)


class GroundContacts(gym.ObservationWrapper):
    """A MuJoCo task's observation with one more entry per body part: 1.0 where it touches the
    ground, else 0.0. A part is a geom of any body but the world's, in the model's geom order
    (:attr:`parts` names them; HalfCheetah's torso and head are two geoms of one body); the
    ground is every geom of the world body (a floor, and walls or a table where the task has
    them). A geom that cannot collide with the ground keeps its flag at 0.

    What touches the ground is what a person judging a gait or a landing sees, and what a
    policy's joints tell a network only through the body's forward kinematics: with it in the
    observation, r̂ and the policy read it directly.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        model = getattr(env.unwrapped, "model", None)
        box = env.observation_space
        if model is None or not hasattr(env.unwrapped, "data"):
            raise RlhpError(
                f"--observe-contacts: {_name(env)} is not a Gymnasium MuJoCo task "
                "(no MuJoCo model and data on the env)"
            )
        if not isinstance(box, gym.spaces.Box) or len(box.shape) != 1:
            raise RlhpError(
                f"--observe-contacts: {_name(env)} has no flat vector observation to extend"
            )
        import mujoco

        self._scratch = mujoco.MjData(model)
        self._parts = np.flatnonzero(np.asarray(model.geom_bodyid) != 0)  # not the world's
        self.parts = [model.geom(int(g)).name or f"geom{int(g)}" for g in self._parts]
        n = len(self._parts)
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([box.low, np.zeros(n, box.dtype)]),
            high=np.concatenate([box.high, np.ones(n, box.dtype)]),
            dtype=box.dtype,
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        unwrapped: Any = self.env.unwrapped
        touching = touching_ground_at(unwrapped.model, unwrapped.data, self._scratch)
        flags = np.isin(self._parts, list(touching))
        return np.concatenate([observation, flags]).astype(self.observation_space.dtype)


def _name(env: gym.Env) -> str:
    return env.spec.id if env.spec is not None else type(env.unwrapped).__name__


def split_env_id(env_id: str) -> tuple[str | None, str]:
    """``"module:EnvId"`` → ``("module", "EnvId")``; a plain id → ``(None, id)``."""
    module, sep, name = env_id.partition(":")
    return (module, name) if sep else (None, env_id)


def find_env_spec(env_id: str) -> EnvSpec | None:
    """The registered spec of ``env_id``, importing the module of a ``module:EnvId`` id first.

    Returns ``None`` if the id is not registered (after the import).

    Raises:
        ModuleNotFoundError: the module of a ``module:EnvId`` id cannot be imported.
    """
    module, name = split_env_id(env_id)
    if module:
        importlib.import_module(module)
    return gym.registry.get(name)


def ensure_registered(env_id: str, spec: EnvSpec | None) -> None:
    """Make ``env_id`` makeable in this process: import its module, register ``spec`` if missing.

    A worker process started with ``spawn`` runs none of its parent's ``gym.register`` calls; the
    spec its parent captured (:func:`find_env_spec`) registers the env again there.
    """
    module, _ = split_env_id(env_id)
    if module:
        importlib.import_module(module)
    if spec is not None and spec.id not in gym.registry:
        gym.registry[spec.id] = spec
