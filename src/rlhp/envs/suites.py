"""The env suites people who learn from preferences use, as optional extras of rlhp.

* MiniGrid (``pip install 'rlhp[minigrid]'``): grid worlds with a ``Dict`` observation (a
  symbolic 7×7 view, the agent's direction, a mission string);
* Gymnasium-Robotics (``rlhp[robotics]``): the Fetch arm reaching for and pushing to a goal,
  a ``Dict`` of ``observation``, ``achieved_goal`` and ``desired_goal``;
* Meta-World (``rlhp[metaworld]``): a Sawyer arm's manipulation tasks, scored by success rate
  (PEBBLE, SURF, RUNE and B-Pref report on them);
* DeepMind Control through Shimmy (``rlhp[dmc]``): walker-walk, cheetah-run, as ``Dict``s of
  vectors.

Each suite is imported only when one of its envs is made (:func:`needs`): a missing extra is one
line naming what to install. The wrappers here give each suite what rlhp's clips need of an env
(a state to replay a clip from, ``get_render_state``/``set_render_state``) and the paper's fixed
horizon without early termination (an episode's end that the env would signal becomes an
absorbing state: the agent stays where it ended, earning nothing, until the horizon).
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import io
import sys
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np

from rlhp.core.errors import RlhpError

# The extra that installs each suite's package.
EXTRAS = {
    "minigrid": "minigrid",
    "gymnasium_robotics": "robotics",
    "metaworld": "metaworld",
    "shimmy": "dmc",
}


def needs(module: str) -> Any:
    """Import a suite's package, or fail in one line naming the extra that installs it.

    Gymnasium-Robotics prints a notice about its Adroit hand tasks' rewards on import (to
    stderr, in every process that makes one of its envs); rlhp's presets use none of them, and
    the notice is kept out of a run's output."""
    try:
        if module == "gymnasium_robotics" and module not in sys.modules:
            with contextlib.redirect_stderr(io.StringIO()):
                return importlib.import_module(module)
        return importlib.import_module(module)
    except ImportError as exc:
        extra = EXTRAS[module]
        raise RlhpError(
            f"this env needs {module} ({exc}); install it with: pip install 'rlhp[{extra}]'"
        ) from None


class Absorbing(gym.Wrapper):
    """After the env's own episode end the agent stays where it ended: the same observation,
    reward 0, until rlhp's fixed horizon. The return is the env's own episodic return, and
    nothing is earned by ending early or by ending again (MiniGrid pays each arrival at the
    goal; stepping on after it would let an agent pay itself again and again).

    A Dict observation gets an ``ended`` part (Discrete(2)): 1 from the step that ended the
    episode on. Without it the absorbing state can look like one before the end (MiniGrid's view
    does not show the goal square the agent stands on), and neither the policy nor r̂ could tell
    them apart; a person watching the clip sees the agent on the goal."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._last: tuple[Any, dict[str, Any]] | None = None
        space = env.observation_space
        self._flag = isinstance(space, gym.spaces.Dict)
        if self._flag:
            assert isinstance(space, gym.spaces.Dict)
            self.observation_space = gym.spaces.Dict(
                {**space.spaces, "ended": gym.spaces.Discrete(2)}
            )

    def _marked(self, obs: Any, ended: bool) -> Any:
        return {**obs, "ended": int(ended)} if self._flag else obs

    def reset(self, **kwargs: Any):
        self._last = None
        obs, info = self.env.reset(**kwargs)
        return self._marked(obs, False), info

    def step(self, action: Any):
        if self._last is not None:
            obs, info = self._last
            return obs, 0.0, True, False, dict(info)
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs = self._marked(obs, bool(terminated))
        if terminated:
            self._last = (obs, dict(info))
        return obs, reward, terminated, False, info


# -- MiniGrid --------------------------------------------------------------------------------


class SymbolicView(gym.ObservationWrapper):
    """MiniGrid's ``image`` is not a picture but a 7×7 grid of (object, colour, state) codes:
    read as numbers (float32), so that the agent's policy and r̂ take it as a vector rather
    than sending a 7×7 "image" through a CNN made for camera frames."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        assert isinstance(env.observation_space, gym.spaces.Dict)
        spaces = dict(env.observation_space.spaces)
        view = spaces["image"]
        spaces["image"] = gym.spaces.Box(0.0, 255.0, view.shape, np.float32)
        self.observation_space = gym.spaces.Dict(spaces)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        return {**observation, "image": np.asarray(observation["image"], dtype=np.float32)}


class GridState(gym.Wrapper):
    """A MiniGrid world's state for rlhp's clips: the grid's codes, where the agent stands and
    faces and what it carries; restoring it redraws the env's own render of that moment."""

    def get_render_state(self) -> np.ndarray:
        u: Any = self.env.unwrapped
        grid = u.grid.encode().astype(np.float64).reshape(-1)
        carrying = u.carrying.encode() if u.carrying is not None else (0, 0, 0)
        head = [u.width, u.height, *u.agent_pos, u.agent_dir, *carrying]
        return np.concatenate([np.asarray(head, dtype=np.float64), grid])

    def set_render_state(self, state: np.ndarray) -> None:
        from minigrid.core.grid import Grid
        from minigrid.core.world_object import WorldObj

        u: Any = self.env.unwrapped
        s = np.rint(np.asarray(state)).astype(np.int64)
        w, h = int(s[0]), int(s[1])
        if (w, h) != (u.width, u.height) or len(s) != 8 + w * h * 3:
            raise ValueError("a MiniGrid state of another grid")
        u.grid, _ = Grid.decode(s[8:].reshape(w, h, 3).astype(np.uint8))
        u.agent_pos = (int(s[2]), int(s[3]))
        u.agent_dir = int(s[4])
        u.carrying = WorldObj.decode(*map(int, s[5:8])) if s[5] > 1 else None


class VisibleProgress(gym.Wrapper):
    """What synthetic teachers judge on MiniGrid (``info["label_reward"]``): how far along the
    task the agent is after each step, as a person watching a clip sees it: Φ = stage − 0.05 ·
    steps to the stage's target, the stage being 0 before the key is held, 1 with it, 2 once the
    door is open (the key, then the door, then the goal square as target; rooms without a key or
    door have the goal as their only target), and 3 once the goal is reached. A clip that spends
    its steps further along wins. On the env's own reward, which pays only on arrival, every
    clip of an agent that has not yet reached the goal would be judged equal.

    Measured: judged instead by the progress made within a clip (a potential difference, whose
    best policy is the env's own), r̂ learned to pay the pick-up action wherever it was taken,
    and the agent picked up the key and then pressed pick-up for the rest of the episode."""

    def _potential(self) -> float:
        u: Any = self.env.unwrapped
        found: dict[str, Any] = {}
        for x in range(u.width):
            for y in range(u.height):
                obj = u.grid.get(x, y)
                if obj is not None and obj.type in ("key", "door", "goal"):
                    found.setdefault(obj.type, (x, y, obj))
        held = u.carrying is not None and u.carrying.type == "key"
        door = found.get("door")
        opened = door is not None and door[2].is_open
        stage = 2 if opened or door is None else 1 if held else 0
        target = {0: found.get("key") or door, 1: door, 2: found.get("goal")}[stage]
        if target is None:
            return float(stage)
        ax, ay = u.agent_pos
        return stage - 0.05 * (abs(ax - target[0]) + abs(ay - target[1]))

    def reset(self, **kwargs: Any):
        self._done = False
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._done = self._done or bool(terminated)  # the goal reached (and absorbing after)
        info = dict(info)
        info["label_reward"] = 3.0 if self._done else self._potential()
        return obs, reward, terminated, truncated, info


def minigrid_wrappers(env: gym.Env) -> gym.Env:
    return GridState(SymbolicView(VisibleProgress(Absorbing(env))))


def register_minigrid() -> None:
    needs("minigrid")  # registers its envs when imported


# -- Gymnasium-Robotics (Fetch) --------------------------------------------------------------


def _mujoco_enum_fix() -> None:
    """MuJoCo 4's ``mjtJoint`` enums compare unequal to the ``numpy.int32`` joint types of
    ``model.jnt_type`` when the enum is on the left (``type in (HINGE, SLIDE)``), and
    Gymnasium-Robotics 1.4.2 (the newest) sets a joint's position only after such a test:
    every Fetch env fails to build (an ``AssertionError``). Its joint helpers are given the
    joint types as plain ints; nothing else of MuJoCo changes."""
    utils: Any = importlib.import_module("gymnasium_robotics.utils.mujoco_utils")
    real = utils.mujoco
    if isinstance(real, SimpleNamespace) or np.int32(3) in (real.mjtJoint.mjJNT_HINGE,):
        return
    joint = SimpleNamespace(**{n: int(getattr(real.mjtJoint, n)) for n in dir(real.mjtJoint)
                               if n.startswith("mjJNT_")})  # fmt: skip
    proxy = SimpleNamespace(**{n: getattr(real, n) for n in dir(real) if not n.startswith("__")})
    proxy.mjtJoint = joint
    utils.mujoco = proxy


class GoalState(gym.Wrapper):
    """A Fetch arm's state for rlhp's clips: MuJoCo's ``qpos ‖ qvel`` and the goal, whose marker
    the env draws from it."""

    def get_render_state(self) -> np.ndarray:
        u: Any = self.env.unwrapped
        return np.concatenate([u.data.qpos, u.data.qvel, np.asarray(u.goal, dtype=np.float64)])

    def set_render_state(self, state: np.ndarray) -> None:
        import mujoco

        u: Any = self.env.unwrapped
        nq, nv = u.model.nq, u.model.nv
        if len(state) != nq + nv + len(u.goal):
            raise ValueError("a Fetch state of another model")
        u.data.qpos[:] = state[:nq]
        u.data.qvel[:] = state[nq : nq + nv]
        u.goal = np.array(state[nq + nv :])
        mujoco.mj_forward(u.model, u.data)


def fetch_wrappers(env: gym.Env) -> gym.Env:
    return GoalState(env)


def register_robotics() -> None:
    robotics = needs("gymnasium_robotics")
    gym.register_envs(robotics)
    _mujoco_enum_fix()


# -- Meta-World ------------------------------------------------------------------------------

METAWORLD_TASKS = ("button-press-v3", "door-open-v3", "drawer-open-v3", "window-open-v3",
                   "sweep-into-v3", "reach-v3")  # fmt: skip


def metaworld_env(task: str, render_mode: str | None = None, **kwargs: Any) -> gym.Env:
    """One Meta-World task (MT1: its goal positions drawn afresh each episode)."""
    needs("metaworld")
    # Meta-World's observations leave their declared bounds (its hand's reach is the bounds):
    # Gymnasium's env checker would warn at every step.
    return gym.make("Meta-World/MT1", env_name=task, render_mode=render_mode,
                    disable_env_checker=True, **kwargs)  # fmt: skip


class SceneState(gym.Wrapper):
    """A Meta-World scene's state for rlhp's clips: MuJoCo's ``qpos ‖ qvel`` and where each body
    and site was placed (each episode places the task's objects and goal anew by moving bodies,
    which ``qpos`` does not hold)."""

    def get_render_state(self) -> np.ndarray:
        u: Any = self.env.unwrapped
        m, d = u.model, u.data
        return np.concatenate([d.qpos, d.qvel, m.body_pos.reshape(-1), m.site_pos.reshape(-1)])

    def set_render_state(self, state: np.ndarray) -> None:
        import mujoco

        u: Any = self.env.unwrapped
        m, d = u.model, u.data
        sizes = [m.nq, m.nv, m.body_pos.size, m.site_pos.size]
        if len(state) != sum(sizes):
            raise ValueError("a Meta-World state of another scene")
        qpos, qvel, bodies, sites = np.split(np.asarray(state), np.cumsum(sizes)[:-1])
        d.qpos[:], d.qvel[:] = qpos, qvel
        m.body_pos[:] = bodies.reshape(m.body_pos.shape)
        m.site_pos[:] = sites.reshape(m.site_pos.shape)
        mujoco.mj_forward(m, d)


def metaworld_wrappers(env: gym.Env) -> gym.Env:
    return SceneState(env)


def register_metaworld() -> None:
    needs("metaworld")
    for task in METAWORLD_TASKS:
        env_id = f"rlhp/MetaWorld-{task}"
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=functools.partial(metaworld_env, task),
                         disable_env_checker=True)  # fmt: skip


# -- DeepMind Control (Shimmy) ---------------------------------------------------------------


class PhysicsState(gym.Wrapper):
    """A DeepMind Control task's physics state (``physics.get_state()``) for rlhp's clips."""

    def _physics(self) -> Any:
        return self.env.unwrapped._env.physics  # type: ignore[attr-defined]

    def get_render_state(self) -> np.ndarray:
        return np.asarray(self._physics().get_state(), dtype=np.float64)

    def set_render_state(self, state: np.ndarray) -> None:
        physics = self._physics()
        with physics.reset_context():
            physics.set_state(np.asarray(state))


def dmc_wrappers(env: gym.Env) -> gym.Env:
    return PhysicsState(env)


def register_dmc() -> None:
    gym.register_envs(needs("shimmy"))
