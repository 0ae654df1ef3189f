"""Videos of a run's policy: ``rlhp video RUN_DIR`` and the clips of ``rlhp train --video-every``.

The policy acts as in the run's evaluations (deterministically, or sampled where the run's
``eval_deterministic`` is off) on the env's own renderer (MuJoCo headless through EGL, else
OSMesa; classic control through pygame), one frame per env step, after the step. Under each
frame: the step, the true reward and return so far, and, where the run learned one, r̂ and its
return. Episode ``k`` starts from seed ``seed + k``, the seed
that :func:`rlhp.loop.evaluation.evaluate` gives its ``k``-th episode, so a video and
``rlhp evaluate`` with the same ``--seed`` show the same episodes.

Heavy imports (imageio, Gymnasium, SB3) happen inside the functions: ``rlhp --help`` stays fast.
"""

from __future__ import annotations

import gc
import io
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from rlhp.core.durable import atomic_write_bytes
from rlhp.core.errors import RlhpError
from rlhp.core.rng import seeded_draws
from rlhp.envs.observations import ObsLayout, one_batch
from rlhp.envs.rendering import choose_gl_backend
from rlhp.envs.sound import wav_bytes
from rlhp.envs.wrappers import aim_at_robot, physics_state

if TYPE_CHECKING:
    from PIL import Image

    from rlhp.envs.presets import EnvPreset

Policy = Callable[[np.ndarray], np.ndarray]
RewardFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

# Clips that --video-every writes during a run: short, so they cost the policy little time.
CLIP_SECONDS = 10.0
# A GIF is for a README or an issue: small and light (GIF frames are whole images, not deltas).
GIF_WIDTH = 320
GIF_MAX_FPS = 15.0
GIF_SECONDS = 10.0
# TensorBoard keeps every clip in its event file: smaller still.
TB_GIF_WIDTH = 240
TB_GIF_MAX_FPS = 10.0
# The text panel under each frame: three lines of the default font at this size.
FONT_SIZE = 14
PANEL_HEIGHT = 3 * (FONT_SIZE + 4) + 8
# H.264 encoders want frame sides in multiples of 16 (imageio would resize the frame otherwise).
MACRO_BLOCK = 16


class FrameSink(Protocol):
    """Where frames go: an MP4 file, a GIF."""

    def open(self, fps: float) -> None: ...

    def add(self, frame: np.ndarray) -> None: ...

    def close(self) -> None: ...


class Mp4Sink:
    """An H.264 MP4 (imageio-ffmpeg), written under a temporary name and renamed when complete."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._tmp = self.path.with_name(f".{self.path.stem}.part{self.path.suffix}")
        self._writer: Any = None

    def open(self, fps: float) -> None:
        import imageio.v2 as imageio

        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._writer = imageio.get_writer(
                str(self._tmp),
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=MACRO_BLOCK,
                ffmpeg_log_level="error",
            )
        except (ImportError, RuntimeError, OSError) as exc:
            raise RlhpError(f"cannot write {self.path}: {_first_line(exc)}") from None

    def add(self, frame: np.ndarray) -> None:
        self._writer.append_data(frame)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.path)

    def abort(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self._tmp.unlink(missing_ok=True)


class GifSink:
    """A looping GIF, scaled down and at most ``max_fps``; to ``path``, or to :attr:`data`."""

    def __init__(
        self, path: str | Path | None, width: int = GIF_WIDTH, max_fps: float = GIF_MAX_FPS
    ) -> None:
        self.path = None if path is None else Path(path)
        self.width, self.max_fps = width, max_fps
        self.every, self.fps = 1, max_fps
        self.data = b""
        self._frames: list[Image.Image] = []
        self._seen = 0

    def open(self, fps: float) -> None:
        self.every = max(1, math.ceil(fps / self.max_fps))
        self.fps = fps / self.every

    def add(self, frame: np.ndarray) -> None:
        from PIL import Image

        if self._seen % self.every == 0:
            image = Image.fromarray(frame)
            height = max(1, round(image.height * self.width / image.width))
            small = image.resize((self.width, height), Image.Resampling.LANCZOS)
            self._frames.append(small.quantize(colors=128, method=Image.Quantize.MEDIANCUT))
        self._seen += 1

    @property
    def frames(self) -> int:
        return len(self._frames)

    @property
    def size(self) -> tuple[int, int]:
        """Width and height of the GIF's frames."""
        return self._frames[0].size if self._frames else (0, 0)

    def close(self) -> None:
        if not self._frames:
            return
        buf = io.BytesIO()
        first, *rest = self._frames
        duration = round(1000 / self.fps)
        first.save(buf, format="GIF", save_all=True, append_images=rest, duration=duration, loop=0)
        self.data = buf.getvalue()
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_bytes(self.data)


@dataclass
class Recording:
    """What a video showed: its frames, their rate, and each episode's returns (shown so far)."""

    frames: int = 0
    fps: float = 0.0
    true_returns: list[float] = field(default_factory=list)
    learned_returns: list[float] | None = None
    # A task judged by ear: the sound of the steps shown (samples in [-1, 1]) and its rate.
    sound: np.ndarray | None = None
    sample_rate: int = 0

    def write_sound(self, path: Path) -> None:
        """The sound as a WAV file (a task judged by ear only)."""
        assert self.sound is not None
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, wav_bytes(self.sound, self.sample_rate))

    @property
    def seconds(self) -> float:
        return self.frames / self.fps if self.fps else 0.0


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def env_fps(env: Any) -> float:
    """Real time: one frame per simulator step (``1 / dt``), else the env's ``render_fps``."""
    dt = getattr(env.unwrapped, "dt", None)
    if dt:
        return round(1.0 / float(dt), 3)
    return float(env.metadata.get("render_fps") or 30)


def prepare_rendering() -> None:
    """Choose a headless OpenGL backend for MuJoCo (EGL, else OSMesa) unless ``MUJOCO_GL`` says
    one, and have pygame draw off-screen where there is no display; one-line errors."""
    choose_gl_backend()
    try:
        import mujoco  # noqa: F401  (it refuses an unknown MUJOCO_GL when imported)
    except ImportError:
        pass
    except RuntimeError as exc:
        raise RlhpError(f"cannot render: {_first_line(exc)}") from None
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        # pygame (classic control) draws off-screen; without a display SDL needs no video driver.
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


def _render_env(preset: EnvPreset, seed: int) -> tuple[Any, Any, np.ndarray]:
    """An env that renders to arrays, reset to episode 0, and its first frame (one-line errors)."""
    prepare_rendering()
    env: Any = None
    failure, hook = None, sys.unraisablehook
    try:
        env = preset.make_env(render_mode="rgb_array")
        obs, _ = env.reset(seed=seed)
        env.render()  # makes the viewer
        aim_at_robot(env)  # a running robot stays in the picture
        frame = env.render()
    except Exception as exc:
        failure = f"cannot render {preset.env_id}: {_first_line(exc)}"
        # Gymnasium's MuJoCo viewer, when its GL context fails, raises again in its __del__
        # (freeing the context it never made); that would print a traceback after the error.
        sys.unraisablehook = lambda _: None
    if failure is not None:
        try:
            if env is not None:
                env.close()
            gc.collect()
        finally:
            sys.unraisablehook = hook
        raise RlhpError(failure)
    if not isinstance(frame, np.ndarray) or frame.ndim != 3:
        env.close()
        raise RlhpError(f"cannot render {preset.env_id}: it has no rgb_array renderer")
    return env, obs, frame


class _Panel:
    """Puts the frame on a canvas of whole macro blocks with three lines of text under it."""

    def __init__(self, height: int, width: int) -> None:
        from PIL import ImageFont

        self.font = ImageFont.load_default(size=FONT_SIZE)
        self.frame_size = (height, width)
        self.width = math.ceil(width / MACRO_BLOCK) * MACRO_BLOCK
        self.height = math.ceil((height + PANEL_HEIGHT) / MACRO_BLOCK) * MACRO_BLOCK

    def __call__(self, frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
        from PIL import Image, ImageDraw

        if frame.shape[:2] != self.frame_size:
            raise RlhpError(f"the renderer changed its frame size to {frame.shape[:2]}")
        canvas = Image.new("RGB", (self.width, self.height), (24, 24, 24))
        left = (self.width - self.frame_size[1]) // 2
        canvas.paste(Image.fromarray(np.ascontiguousarray(frame[..., :3])), (left, 0))
        draw = ImageDraw.Draw(canvas)
        y = self.frame_size[0] + 4
        for line in lines:
            draw.text((8, y), line, fill=(235, 235, 235), font=self.font)
            y += FONT_SIZE + 4
        return np.asarray(canvas)


def record(
    preset: EnvPreset,
    policy: Policy,
    sinks: Sequence[FrameSink],
    reward_fn: RewardFn | None = None,
    episodes: int | None = None,
    seconds: float | None = None,
    seed: int = 0,
) -> Recording:
    """Play the policy in a rendering env and send the annotated frames to ``sinks``.

    Args:
        preset: builds the env (``preset.make_env(render_mode="rgb_array")``).
        policy: maps a batch of raw observations ``(1, ...)`` to a batch of actions.
        sinks: where the frames go (each is opened with the frame rate, then closed).
        reward_fn: r̂ of a batch of (observation before the step, action), shown per step.
        episodes: how many episodes; with ``seconds`` the video stops at whichever comes first.
            Neither given: one episode.
        seconds: the video's length at real time (one frame per env step).
        seed: episode ``k`` starts from ``env.reset(seed=seed + k)``; a sampling policy's
            draws are seeded with it too (:func:`rlhp.core.rng.seeded_draws`).

    Raises:
        RlhpError: the env cannot render, or the video cannot be written.
    """
    if episodes is None and seconds is None:
        episodes = 1
    with seeded_draws(seed):
        return _record(preset, policy, sinks, reward_fn, episodes, seconds, seed)


def _record(
    preset: EnvPreset,
    policy: Policy,
    sinks: Sequence[FrameSink],
    reward_fn: RewardFn | None,
    episodes: int | None,
    seconds: float | None,
    seed: int,
) -> Recording:
    env, obs, first = _render_env(preset, seed)
    layout = ObsLayout.of(env.observation_space)
    out = Recording(fps=env_fps(env), learned_returns=[] if reward_fn is not None else None)
    render_sound = getattr(env.unwrapped, "render_sound", None)
    heard: list[tuple[np.ndarray, list[np.ndarray]]] = []  # per episode: first state, actions
    max_frames = math.inf if seconds is None else max(1, round(seconds * out.fps))
    max_episodes = math.inf if episodes is None else episodes
    try:
        panel = _Panel(*first.shape[:2])
        for sink in sinks:
            sink.open(out.fps)
        episode = 0
        while episode < max_episodes and out.frames < max_frames:
            if episode > 0:
                obs, _ = env.reset(seed=seed + episode)
            out.true_returns.append(0.0)
            if out.learned_returns is not None:
                out.learned_returns.append(0.0)
            if callable(render_sound):
                state = physics_state(env)
                heard.append((np.zeros(0) if state is None else state, []))
            for t in range(preset.horizon):
                batch = one_batch(obs)
                action = np.asarray(policy(batch))[0]
                if heard:
                    heard[-1][1].append(action)
                # r̂ of the step, from the observation before it, as the run's wrapper gives it.
                r_hat = None
                if reward_fn is not None:
                    rows = batch if layout is None else layout.flatten(batch)
                    r_hat = float(reward_fn(rows, action[None])[0])
                obs, reward, terminated, truncated, info = env.step(action)
                true = float(info.get("true_reward", reward))
                out.true_returns[-1] += true
                lines = [
                    f"episode {episode + 1}   step {t + 1}/{preset.horizon}",
                    f"true reward     {true:+9.3f}   return {out.true_returns[-1]:+10.2f}",
                ]
                if r_hat is not None and out.learned_returns is not None:
                    out.learned_returns[-1] += r_hat
                    lines.append(
                        f"learned reward  {r_hat:+9.3f}   return {out.learned_returns[-1]:+10.2f}"
                    )
                aim_at_robot(env)
                frame = panel(env.render(), lines)
                for sink in sinks:
                    sink.add(frame)
                out.frames += 1
                if out.frames >= max_frames or terminated or truncated:
                    break
            episode += 1
        if callable(render_sound) and heard:
            parts = [render_sound(state[None], np.asarray(actions)) for state, actions in heard]
            out.sound = np.concatenate([samples for samples, _ in parts])
            out.sample_rate = int(parts[0][1])
    except BaseException:
        for sink in sinks:
            abort = getattr(sink, "abort", None)
            if abort is not None:
                abort()
        raise
    finally:
        env.close()
    for sink in sinks:
        sink.close()
    return out


def log_gif_to_tensorboard(
    logger: Any, tag: str, gif: bytes, size: tuple[int, int], step: int
) -> bool:
    """Put an animated GIF in TensorBoard's images (what ``SummaryWriter.add_video`` writes,
    without its moviepy dependency); returns whether the logger writes to TensorBoard."""
    from stable_baselines3.common.logger import TensorBoardOutputFormat
    from tensorboard.compat.proto.summary_pb2 import Summary

    for fmt in getattr(logger, "output_formats", []):
        if isinstance(fmt, TensorBoardOutputFormat) and fmt.writer.file_writer is not None:
            width, height = size
            image = Summary.Image(
                height=height, width=width, colorspace=3, encoded_image_string=gif
            )
            summary = Summary(value=[Summary.Value(tag=tag, image=image)])
            fmt.writer.file_writer.add_summary(summary, step)
            fmt.writer.flush()
            return True
    return False


def training_clip(
    preset: EnvPreset,
    policy: Policy,
    reward_fn: RewardFn | None,
    path: Path,
    seed: int,
    logger: Any,
    step: int,
) -> Recording:
    """The ``--video-every`` clip: :data:`CLIP_SECONDS` of the policy to ``path`` (MP4) and to
    TensorBoard (a small GIF under ``policy/video``)."""
    gif = GifSink(None, width=TB_GIF_WIDTH, max_fps=TB_GIF_MAX_FPS)
    recording = record(preset, policy, [Mp4Sink(path), gif], reward_fn, None, CLIP_SECONDS, seed)
    if recording.sound is not None:  # a task judged by ear: its sound beside the picture
        recording.write_sound(path.with_suffix(".wav"))
    if gif.data:
        log_gif_to_tensorboard(logger, "policy/video", gif.data, gif.size, step)
    return recording


# -- the command --------------------------------------------------------------------------------
