"""Tasks learned from pixels: Atari through ale-py (paper §3.1.2, appendix A.2) and MinAtar.

The wrappers make a game the way the paper's agent saw it:

* :func:`atari_wrappers` is Gymnasium's standard Atari preprocessing (0–30 no-ops at the start,
  frame skip 4 with a max-pool over the last two frames, 84×84 grayscale, 4 stacked frames; A.2
  "standard Atari preprocessing" of Mnih et al. 2015), then :class:`MaskRegions` paints the score
  (and BeamRider's enemy count, Enduro's speedometer) a constant colour, since r̂ must not read
  the score off the screen, and :class:`ContinuousPlay` hides the end of a game.
* :class:`ContinuousPlay`: "we removed ... life loss and episode end signals" (A.2). The agent
  plays one endless episode; a game over resets the game underneath. With synthetic labels the
  end of a game becomes a penalty in what the teacher judges (``info["label_reward"]``), in every
  game but Pong (A.2), so the teacher still prefers not losing.
* :class:`MinAtarEnv` is a Gymnasium env over MinAtar's games (Young & Tian 2019): 10×10 frames,
  one channel per kind of object, small enough that a CPU learns them in minutes. Its
  observations are ``uint8`` ``(channels, 10, 10)`` (MinAtar's own are ``bool`` ``(10, 10, n)``,
  which Stable-Baselines3 does not take as an image), and it renders the frame in colour for
  people itself, without the plotting packages MinAtar's own renderer imports.

Nothing here branches on a game's name: presets (:mod:`rlhp.envs.presets`) carry the regions, the
penalty and the wrapper as data.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np

# Appendix A.2 (with Mnih et al. 2015): frame skip 4, 84×84 grayscale, 4 frames stacked, a
# random number of no-ops (up to 30) at the start of each game.
FRAME_SKIP = 4
SCREEN_SIZE = 84
FRAME_STACK = 4
NOOP_MAX = 30
# A.2: with synthetic labels an episode's end is replaced by a penalty in every game but Pong.
# The paper gives no size; −10 is a lost point ten times over in every one of its games.
END_PENALTY = -10.0

Region = tuple[int, int, int, int]  # rows [top, bottom), columns [left, right), in 84×84 pixels


class MaskRegions(gym.ObservationWrapper):
    """Paint ``regions`` of each (grayscale, ``(H, W)``) frame one constant value.

    The regions were read off frames of each game after 84×84 preprocessing (see the presets);
    painting happens before frames are stacked, so every stacked observation is masked.
    """

    def __init__(self, env: gym.Env, regions: tuple[Region, ...], value: int = 0) -> None:
        super().__init__(env)
        self.regions = regions
        self.value = value

    def observation(self, observation: np.ndarray) -> np.ndarray:
        frame = np.array(observation, copy=True)
        for top, bottom, left, right in self.regions:
            frame[top:bottom, left:right] = self.value
        return frame


class ContinuousPlay(gym.Wrapper):
    """One endless episode: a game over resets the game underneath; the agent never sees it.

    ``info["game_over"]`` marks the step after which a new game began (evaluation stops counting
    there: a score is one game's), and ``info["final_obs"]`` holds the lost game's last frame.
    ``info["label_reward"]`` is the reward plus ``end_penalty`` on a lost game (terminated, not
    truncated by the emulator's frame cap): what synthetic teachers judge, while
    ``info["true_reward"]`` stays the game's own score. (The true-reward baseline sees each game
    as an episode again: :class:`rlhp.envs.reward_wrapper.LearnedRewardVecEnv`.)
    """

    def __init__(self, env: gym.Env, end_penalty: float = 0.0) -> None:
        super().__init__(env)
        self.end_penalty = end_penalty

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["label_reward"] = float(reward) + (self.end_penalty if terminated else 0.0)
        if terminated or truncated:
            info["game_over"] = True
            info["final_obs"] = obs
            info["game_terminated"] = bool(terminated)
            obs, _ = self.env.reset()
        return obs, float(reward), False, False, info


def atari_wrappers(
    env: gym.Env, regions: tuple[Region, ...] = (), end_penalty: float = 0.0
) -> gym.Env:
    """The paper's Atari pipeline on an ALE env made with ``frameskip=1`` (A.2)."""
    env = gym.wrappers.AtariPreprocessing(
        env,
        noop_max=NOOP_MAX,
        frame_skip=FRAME_SKIP,
        screen_size=SCREEN_SIZE,
        grayscale_obs=True,
        terminal_on_life_loss=False,  # A.2: no life-loss signal
        scale_obs=False,  # frames stay uint8 (the reward model and the policy scale them)
    )
    if regions:
        env = MaskRegions(env, regions)
    env = gym.wrappers.FrameStackObservation(env, FRAME_STACK)  # (4, 84, 84) uint8
    return ContinuousPlay(env, end_penalty)


def minatar_wrappers(env: gym.Env, end_penalty: float = 0.0) -> gym.Env:
    """MinAtar as the paper would have played it: one endless episode, an end penalty."""
    return ContinuousPlay(env, end_penalty)


@contextlib.contextmanager
def _quiet_root_logger() -> Iterator[None]:
    # MinAtar warns through the root logger, at import, that matplotlib or seaborn is missing;
    # rlhp renders MinAtar's frames itself and needs neither.
    previous = logging.root.manager.disable
    logging.disable(logging.WARNING)
    try:
        yield
    finally:
        logging.disable(previous)


# One colour per channel (objects), on black; chosen to be told apart at a glance.
_PALETTE = np.array(
    [
        [0, 0, 0],
        [240, 200, 60],
        [80, 170, 255],
        [250, 90, 80],
        [120, 220, 120],
        [220, 120, 230],
        [255, 160, 60],
        [160, 160, 160],
        [90, 220, 220],
        [240, 240, 240],
        [150, 110, 60],
    ],
    dtype=np.uint8,
)


class MinAtarEnv(gym.Env):
    """One MinAtar game as a Gymnasium env with ``uint8`` ``(channels, 10, 10)`` observations.

    Args:
        game: MinAtar's module name (``"breakout"``, ``"space_invaders"``, ...).
        sticky_action_prob: MinAtar's default 0.1 (its games are otherwise deterministic).
        render_mode: ``"rgb_array"`` gives the frame in colour, 10 screen pixels per cell.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self, game: str, sticky_action_prob: float = 0.1, render_mode: str | None = None
    ) -> None:
        try:
            with _quiet_root_logger():
                from minatar import Environment
        except ImportError as exc:
            raise gym.error.DependencyNotInstalled(
                "MinAtar is not installed: pip install --no-deps minatar==1.0.15"
            ) from exc
        self.game = Environment(game, sticky_action_prob=sticky_action_prob)
        self.actions = list(self.game.minimal_action_set())
        h, w, c = self.game.state_shape()
        self.action_space = gym.spaces.Discrete(len(self.actions))
        self.observation_space = gym.spaces.Box(0, 1, (c, h, w), np.uint8)
        self.render_mode = render_mode

    def _obs(self) -> np.ndarray:
        return np.ascontiguousarray(np.moveaxis(self.game.state(), -1, 0), dtype=np.uint8)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self.game.seed(seed)
        self.game.reset()
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        reward, done = self.game.act(self.actions[int(action)])
        return self._obs(), float(reward), bool(done), False, {}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return frame_rgb(self._obs(), scale=10)


def frame_rgb(obs: np.ndarray, scale: int = 1) -> np.ndarray:
    """A ``(channels, H, W)`` 0/1 grid as an RGB picture: each object kind in its own colour
    (the last channel that is set wins), each cell ``scale × scale`` pixels."""
    c = obs.shape[0]
    idx = np.zeros(obs.shape[1:], dtype=np.int64)
    for ch in range(c):
        idx[obs[ch] > 0] = 1 + ch % (len(_PALETTE) - 1)
    rgb = _PALETTE[idx]
    if scale > 1:
        rgb = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
    return rgb


MINATAR_GAMES = {
    "Asterix": "asterix",
    "Breakout": "breakout",
    "Freeway": "freeway",
    "Seaquest": "seaquest",
    "SpaceInvaders": "space_invaders",
}


def register_minatar() -> None:
    """Register ``MinAtar/<Game>-v1`` (MinAtar's minimal action sets) where it is missing."""
    for name, game in MINATAR_GAMES.items():
        env_id = f"MinAtar/{name}-v1"
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="rlhp.envs.pixels:MinAtarEnv", kwargs={"game": game})


def register_atari() -> None:
    """Register ale-py's ``ALE/<Game>-v5`` envs (Gymnasium 1.x no longer does it on import)."""
    try:
        import ale_py
    except ImportError as exc:
        raise gym.error.DependencyNotInstalled(
            "Atari needs ale-py: pip install 'ale-py>=0.12.1' opencv-python-headless"
        ) from exc

    gym.register_envs(ale_py)


register_minatar()
