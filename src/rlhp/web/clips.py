"""Clips for people: short looping pictures of segments, rendered only for queried segments.

A clip is a JPEG *sprite sheet* (all frames of a segment tiled in a grid) plus a small JSON file
describing it; the page draws one tile at a time on a canvas, so two clips play looping and in
sync from one timer. Rendering goes through one worker thread (an OpenGL context belongs to the
thread that made it), or through worker processes fed in order of priority, and every clip is
cached in ``RUN_DIR/clips/``, the only folder the labelling server ever serves files from.

Three kinds of clip, chosen by what a segment holds:

* ``render`` — MuJoCo: the stored simulator states (``qpos ‖ qvel`` before each step) are put back
  into a fresh env and rendered headless (EGL, else OSMesa).
* ``pixels`` — the observations are images (e.g. Atari frames): they are shown as they are.
* ``plot`` — no replayable state (classic control): an honest plot of the observation over time
  with a moving cursor, labelled as such.

A task judged by ear (its env has ``render_sound(states, actions)``, as the melody has) gets a
WAV file beside the picture, played at real time with the picture's cursor following the
sound; its frames come from the env's ``render_span(states, actions, cursor)`` where it has one
(the melody's piano roll of the clip's notes), else from its ordinary render.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import multiprocessing
import os
import pickle
import queue
import re
import signal
import threading
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from rlhp.core.errors import RlhpError
from rlhp.core.processes import die_with_parent
from rlhp.core.segments import Segment
from rlhp.envs.pixels import frame_rgb
from rlhp.envs.presets import EnvPreset, get_preset
from rlhp.envs.rendering import choose_gl_backend
from rlhp.envs.sound import wav_bytes
from rlhp.envs.wrappers import set_physics_state

log = logging.getLogger(__name__)

CLIPS_DIR = "clips"
# Hex digits of the segment's SHA-256 in a sprite's name (64 bits: no collision in a run).
DIGEST_CHARS = 16
# The issue asks for clips of 1–2 s; a segment is played at real time when that fits.
MIN_CLIP_SECONDS = 1.0
MAX_CLIP_SECONDS = 2.0
# Without a simulator time step (plots, pixels) a clip lasts the paper's 1.5 s segment time.
DEFAULT_CLIP_SECONDS = 1.5

# Highest priority first: a page waiting for a clip, then render-ahead, then the policy clip.
# The files a renderer writes: a segment's sprite sheet (named with its content's digest) and its
# metadata.
CLIP_FILE_RE = re.compile(r"segment-[0-9]{1,19}(-[0-9a-f]{16})?\.(jpg|json|wav)")
PRIORITY_NOW = 0
PRIORITY_AHEAD = 1
PRIORITY_POLICY = 2
# The page of a run (rlhp train --teacher human, rlhp label) draws clips in this many worker
# processes, two at a time: a laptop's cores, not one thread beside the page's own requests.
CLIP_PROCESSES = 2
# A worker process that draws one clip for longer than this is taken for hung.
DRAW_SECONDS = 300.0


def check_processes(processes: int) -> int:
    """``processes`` if it is a number of clip-drawing processes (0 or more), else RlhpError."""
    if processes < 0:
        raise RlhpError(f"--clip-processes must be 0 or more, got {processes}")
    return processes


@dataclass(frozen=True)
class Clip:
    """A rendered clip: ``name`` is the sprite's file name in ``RUN_DIR/clips/``.

    Attributes:
        name: file name of the JPEG sprite sheet.
        segment_id: the segment shown.
        frames: number of frames (tiles) in the sprite.
        fps: playback rate, frames per second.
        width: width of one frame in pixels.
        height: height of one frame in pixels.
        columns: tiles per row of the sprite (rows follow from ``frames``).
        kind: ``render``, ``pixels`` or ``plot`` (see the module docstring).
        env_step: environment step at which the segment started.
        sound: file name of the clip's sound (WAV) for a task judged by ear, else ``None``.
        steps: the segment's steps (frames may be fewer: evenly spaced steps); 0 where a
            clip rendered by an older rlhp did not say.
    """

    name: str
    segment_id: int
    frames: int
    fps: float
    width: int
    height: int
    columns: int
    kind: str
    env_step: int
    sound: str | None = None
    steps: int = 0

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["url"] = f"/clips/{self.name}"
        data["sound_url"] = f"/clips/{self.sound}" if self.sound else None
        return data


def clip_fps(n_frames: int, n_steps: int, dt: float | None) -> float:
    """Frames per second so that a clip of ``n_steps`` steps lasts 1–2 s (real time if it fits)."""
    if dt is None or dt <= 0:
        seconds = DEFAULT_CLIP_SECONDS
    else:
        seconds = min(MAX_CLIP_SECONDS, max(MIN_CLIP_SECONDS, n_steps * dt))
    return n_frames / seconds


def frame_indices(n_steps: int, max_frames: int) -> np.ndarray:
    """Which steps of a segment become frames: all of them, or evenly spaced ones if too many."""
    if n_steps <= max_frames:
        return np.arange(n_steps)
    return np.unique(np.linspace(0, n_steps - 1, max_frames).round().astype(int))


def sprite_sheet(frames: list[np.ndarray]) -> tuple[Image.Image, int]:
    """Tile equally sized RGB frames into a near-square grid; returns the image and its columns."""
    if not frames:
        raise ValueError("a clip needs at least one frame")
    h, w = frames[0].shape[:2]
    columns = math.ceil(math.sqrt(len(frames)))
    rows = math.ceil(len(frames) / columns)
    sheet = Image.new("RGB", (columns * w, rows * h))
    for k, frame in enumerate(frames):
        if frame.shape[:2] != (h, w):
            raise ValueError(f"frame {k} has shape {frame.shape}, expected {(h, w)}")
        tile = Image.fromarray(np.ascontiguousarray(frame[..., :3]).astype(np.uint8), "RGB")
        sheet.paste(tile, ((k % columns) * w, (k // columns) * h))
    return sheet, columns


def pixel_frames(obs: np.ndarray) -> list[np.ndarray] | None:
    """Frames from image observations of uint8, else ``None``; small frames are enlarged.

    * ``(L, H, W)`` grayscale and ``(L, H, W, 3)`` colour are shown as they are;
    * ``(L, S, H, W)`` channel-first stacks (Atari's 4 stacked grayscale frames) show the newest
      frame, ``[:, -1]``;
    * ``(L, C, H, W)`` grids of 0/1 (MinAtar: one channel per kind of object) show each kind in
      its own colour (:func:`rlhp.envs.pixels.frame_rgb`).

    Frames are enlarged by whole pixels (nearest neighbour) to at least :data:`MIN_PIXEL_SIZE`,
    so an 84×84 Atari frame or a 10×10 MinAtar grid is big enough to judge.
    """
    if obs.dtype != np.uint8 or obs.ndim not in (3, 4):
        return None
    if obs.ndim == 3 or (obs.shape[-1] != 3 and obs.shape[1] >= min(obs.shape[2:])):
        # Grayscale, or a channel-last stack shown by its newest frame (as before).
        if min(obs.shape[1:3]) < 8:
            return None
        gray = obs if obs.ndim == 3 else obs[..., -1]
        frames = [np.repeat(g[..., None], 3, axis=-1) for g in gray]
    elif obs.shape[-1] == 3:
        frames = [np.asarray(o) for o in obs]
    elif int(obs.max(initial=0)) <= 1:  # channel-first 0/1 grids (MinAtar)
        frames = [frame_rgb(o) for o in obs]
    else:  # a channel-first stack (Atari): the newest frame
        frames = [np.repeat(o[-1][..., None], 3, axis=-1) for o in obs]
    h, w = frames[0].shape[:2]
    scale = max(1, math.ceil(MIN_PIXEL_SIZE / min(h, w)))
    if scale > 1:
        frames = [np.repeat(np.repeat(f, scale, axis=0), scale, axis=1) for f in frames]
    return frames


# Pixel clips are enlarged to at least this many screen pixels on their short side.
MIN_PIXEL_SIZE = 200


_PLOT_COLOURS = [
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
]  # fmt: skip


def plot_frames(
    obs: np.ndarray, size: int = 256, names: list[str] | None = None
) -> list[np.ndarray]:
    """Frames of a plot of the observation over time, a cursor marking the current step.

    The last resort, for segments without a simulator state to replay or images to show: each
    observation dimension (the first 10) is one line, scaled to the segment's own range. A
    legend names each line (``names``, else ``obs[i]``) with its value at the cursor; the x axis
    is the step in the clip.
    """
    values = np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)
    values = values[:, :10]
    n, dims = values.shape
    names = [names[d] if names and d < len(names) else f"obs[{d}]" for d in range(dims)]
    lo, hi = np.nanmin(values, axis=0), np.nanmax(values, axis=0)
    span = np.where(hi - lo > 1e-9, hi - lo, 1.0)
    scaled = np.nan_to_num((values - lo) / span, nan=0.5)
    legend_rows = math.ceil(dims / 2)
    top, left, right = 30, 10, size - 10
    bottom = size - 24 - 12 * legend_rows
    font = ImageFont.load_default()
    base = Image.new("RGB", (size, size), (255, 255, 255))
    draw = ImageDraw.Draw(base)
    draw.text((left, 4), "no simulator state to replay:", fill=(60, 60, 60), font=font)
    draw.text((left, 16), "each observation, scaled to its range", fill=(60, 60, 60), font=font)
    draw.rectangle((left, top, right, bottom), outline=(200, 200, 200))
    draw.text((left, bottom + 2), "step 0", fill=(90, 90, 90), font=font)
    end = f"step {n - 1}"
    draw.text((right - 6 * len(end), bottom + 2), end, fill=(90, 90, 90), font=font)

    def x_of(t: int) -> float:
        return left + (right - left) * (t / max(1, n - 1))

    for d in range(dims):
        points = [(x_of(t), bottom - (bottom - top) * scaled[t, d]) for t in range(n)]
        if n == 1:
            points = points * 2
        draw.line(points, fill=_PLOT_COLOURS[d % len(_PLOT_COLOURS)], width=2)
    column = (right - left) // 2
    frames = []
    for t in range(n):
        frame = base.copy()
        fd = ImageDraw.Draw(frame)
        x = x_of(t)
        fd.line([(x, top), (x, bottom)], fill=(0, 0, 0), width=2)
        for d in range(dims):
            y = bottom - (bottom - top) * scaled[t, d]
            colour = _PLOT_COLOURS[d % len(_PLOT_COLOURS)]
            fd.ellipse((x - 3, y - 3, x + 3, y + 3), fill=colour)
            lx = left + column * (d % 2)
            ly = bottom + 16 + 12 * (d // 2)
            fd.rectangle((lx, ly + 2, lx + 8, ly + 9), fill=colour)
            label = f"{names[d][:14]} {values[t, d]:+.3g}"
            fd.text((lx + 12, ly), label, fill=(40, 40, 40), font=font)
        frames.append(np.asarray(frame))
    return frames


class ClipPainter:
    """Draws a segment's clip and writes it to ``clips_dir`` (no threads, no queue): what
    :class:`ClipRenderer` runs in its worker thread, or in each of its worker processes.

    Args:
        clips_dir: where the clip's files go.
        env_id: the Gymnasium id of the run's task (needed to replay simulator states);
            setting another one later replaces the env.
        presets: the preset of an env id as the run made its envs; must pickle (a module's
            function, or a ``functools.partial`` of one) where the painter runs in a process.
        size: width and height of a rendered frame in pixels.
        max_frames: at most this many frames per clip (longer segments are sampled evenly).
        jpeg_quality: JPEG quality of the sprite sheets.
    """

    def __init__(
        self,
        clips_dir: Path,
        env_id: str | None,
        presets: Callable[[str], EnvPreset] = get_preset,
        size: int = 256,
        max_frames: int = 60,
        jpeg_quality: int = 85,
    ) -> None:
        self.clips_dir = clips_dir
        self.presets = presets
        self.size = size
        self.max_frames = max_frames
        self.jpeg_quality = jpeg_quality
        self._env_id = env_id
        self._env: Any = None
        self._env_failed = False
        self._dt: float | None = None

    @property
    def env_id(self) -> str | None:
        return self._env_id

    @env_id.setter
    def env_id(self, env_id: str | None) -> None:
        if env_id != self._env_id:
            self.close()
            self._env_id, self._env_failed = env_id, False

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None

    def _state_env(self) -> Any:
        if self._env is None and not self._env_failed and self.env_id:
            try:
                self._env = self._make_env()
            except Exception:
                log.exception("cannot make %s to render clips; showing plots instead", self.env_id)
                self._env_failed = True
        return self._env

    def _make_env(self) -> Any:
        choose_gl_backend()
        assert self.env_id is not None  # _state_env asks only when it is known
        preset = self.presets(self.env_id)
        sized = preset.with_overrides(
            env_kwargs={**preset.env_kwargs, "width": self.size, "height": self.size}
        )
        try:
            env = sized.make_env(render_mode="rgb_array")
        except (TypeError, AssertionError, ValueError):
            # Classic control draws at its own size, MiniGrid reads width and height as the
            # grid's: such an env is asked to draw at the clip's size where it says its size,
            # and its frames are scaled otherwise.
            env = preset.make_env(render_mode="rgb_array")
            draw_at_size(env.unwrapped, self.size)
        env.reset(seed=0)
        # A MuJoCo viewer places its camera from the state it is first drawn in: drawn first
        # here, every clip is drawn from the same camera, whichever segment came first.
        try:
            env.render()
        except Exception:  # an env that cannot draw: its clips are plots (or its own spans)
            log.exception("cannot draw %s; its clips show what else they can", self.env_id)
        # MuJoCo and Pendulum have dt; CartPole calls its time step tau.
        unwrapped = env.unwrapped
        self._dt = float(getattr(unwrapped, "dt", 0.0) or getattr(unwrapped, "tau", 0.0)) or None
        return env

    def render_frames(self, segment: Segment) -> tuple[list[np.ndarray], str, float | None]:
        """The frames of a segment's clip, the clip's kind and the time step between frames."""
        steps = frame_indices(len(segment), self.max_frames)
        if segment.states is not None:
            env = self._state_env()
            if env is not None:
                try:
                    frames = []
                    for t in steps:
                        set_physics_state(env, segment.states[t])
                        frames.append(self._sized(np.asarray(env.render())))
                    return frames, "render", self._dt
                except Exception:  # a state the simulator refuses: the plot still shows it
                    log.exception("cannot replay segment %s; showing a plot", segment.id)
        pixels = pixel_frames(segment.obs)
        if pixels is not None:
            return [pixels[t] for t in steps], "pixels", None
        return plot_frames(segment.obs[steps], self.size, self._obs_names()), "plot", None

    def _obs_names(self) -> list[str] | None:
        """Names of the observation's numbers, where the env gives them
        (``observation_names`` on the unwrapped env, as a user's env may define)."""
        env = self._state_env()
        names = getattr(env.unwrapped, "observation_names", None) if env is not None else None
        return [str(x) for x in names] if names is not None else None

    def _sized(self, frame: np.ndarray) -> np.ndarray:
        """A frame whose longer side is the clip size (an env that draws at its own size)."""
        h, w = frame.shape[:2]
        if max(h, w) == self.size:
            return frame
        scale = self.size / max(h, w)
        image = Image.fromarray(frame).resize(
            (max(1, round(w * scale)), max(1, round(h * scale))), Image.Resampling.LANCZOS
        )
        return np.asarray(image)

    def sound(self, segment: Segment) -> tuple[list[np.ndarray], bytes, float] | None:
        """For a task judged by ear: the clip's frames (one a step), its WAV and its frame
        rate (real time); ``None`` for a task whose clips are pictures only."""
        if segment.states is None:
            return None
        env = self._state_env()
        unwrapped = getattr(env, "unwrapped", None)
        render_sound = getattr(unwrapped, "render_sound", None)
        if not callable(render_sound):
            return None
        samples, rate = render_sound(segment.states, segment.actions)
        span = getattr(unwrapped, "render_span", None)
        frames = []
        for t in range(len(segment)):
            if callable(span):
                frame = span(segment.states, segment.actions, t)
            else:
                set_physics_state(env, segment.states[t])
                frame = env.render()
            frames.append(self._sized(np.asarray(frame)))
        seconds = len(samples) / rate
        return frames, wav_bytes(np.asarray(samples), int(rate)), len(frames) / seconds

    def paint(self, segment: Segment) -> Clip:
        """Draw the segment's clip and write its files (the JSON last); the clip."""
        try:
            heard = self.sound(segment)
        except Exception:  # the env's own sound or picture code: the clip is still shown
            log.exception("cannot render the sound of segment %s; showing pictures", segment.id)
            heard = None
        if heard is not None:
            frames, wav, fps = heard
            kind = "sound"
        else:
            frames, kind, dt = self.render_frames(segment)
            fps = clip_fps(len(frames), len(segment), dt)
        sheet, columns = sprite_sheet(frames)
        h, w = frames[0].shape[:2]
        digest = segment_digest(segment)
        name = clip_name(_stored_id(segment), digest)
        clip = Clip(
            name=name,
            segment_id=_stored_id(segment),
            frames=len(frames),
            fps=round(fps, 3),
            width=int(w),
            height=int(h),
            columns=columns,
            kind=kind,
            env_step=int(segment.env_step),
            sound=name.replace(".jpg", ".wav") if heard is not None else None,
            steps=len(segment),
        )
        if heard is not None:
            assert clip.sound is not None
            sound_path = self.clips_dir / clip.sound
            tmp = sound_path.with_suffix(".wav.tmp")
            tmp.write_bytes(wav)
            os.replace(tmp, sound_path)
        image_path = self.clips_dir / clip.name
        tmp = image_path.with_suffix(".jpg.tmp")
        sheet.save(tmp, format="JPEG", quality=self.jpeg_quality)
        os.replace(tmp, image_path)
        meta_path = self.clips_dir / f"segment-{clip.segment_id}.json"
        tmp = meta_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps({**clip.to_json(), "digest": digest}))
        # The JSON is written last: its presence means the sprite is complete.
        os.replace(tmp, meta_path)
        return clip


def draw_at_size(unwrapped: Any, size: int) -> None:
    """Ask a classic-control env whose drawing scales with its square screen (Pendulum's
    ``screen_dim``, Acrobot's ``SCREEN_DIM``) to draw at the clip's size: 256 pixels take a
    quarter of the time of drawing 500 and scaling them. CartPole and MountainCar draw their
    bodies in fixed pixels, so their frames are scaled instead."""
    for name in ("screen_dim", "SCREEN_DIM"):
        if isinstance(getattr(unwrapped, name, None), int):
            setattr(unwrapped, name, size)
            return


# The painter of a worker process (ClipRenderer(processes=N)): one per process, made by
# _start_painter, its env kept between clips.
_PAINTER: ClipPainter | None = None


def _start_painter(clips_dir: Path, presets: bytes, size: int,
                   max_frames: int, jpeg_quality: int, parent: int) -> None:  # fmt: skip
    """``presets`` comes pickled: unpickling it imports what it needs (torch, for a run's
    presets), seconds of a loaded machine, and the painter must already die with its page by
    then."""
    global _PAINTER
    die_with_parent(parent)  # the page's process killed: its painters go too
    # Ctrl-C reaches the whole process group: the page stops its painters itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _PAINTER = ClipPainter(clips_dir, None, pickle.loads(presets), size, max_frames, jpeg_quality)


def _paint_in_process(segment: Segment | None, env_id: str | None) -> Clip | None:
    """A worker process's job: the clip of ``segment`` (``None``: only start up)."""
    assert _PAINTER is not None
    if segment is None:
        return None
    _PAINTER.env_id = env_id
    return _PAINTER.paint(segment)


class ClipRenderer:
    """Renders and caches the clips of segments, in order of priority.

    Args:
        run_dir: the run directory; clips go to ``run_dir/clips/``.
        env_id: the Gymnasium id of the run's task (needed to replay MuJoCo states).
        presets: the preset of an env id as the run made its envs (the run's own choices over
            the task's); by default the task's own. It must pickle where ``processes`` > 0.
        size: width and height of a rendered frame in pixels.
        max_frames: at most this many frames per clip (longer segments are sampled evenly).
        jpeg_quality: JPEG quality of the sprite sheets.
        processes: 0 draws every clip in one thread of this process; N > 0 draws N at a time,
            each in a worker process of its own (with its own simulator), so that drawing uses
            more than one core and leaves this process's interpreter to the page.
    """

    def __init__(
        self,
        run_dir: str | Path,
        env_id: str | None,
        size: int = 256,
        max_frames: int = 60,
        jpeg_quality: int = 85,
        presets: Callable[[str], EnvPreset] = get_preset,
        processes: int = 0,
    ) -> None:
        check_processes(processes)
        self.clips_dir = Path(run_dir) / CLIPS_DIR
        self.clips_dir.mkdir(parents=True, exist_ok=True)
        # The env a clip is drawn in: set by any thread, taken up by the drawing thread (the
        # painter's env, an OpenGL context, belongs to the thread that draws).
        self.env_id = env_id
        self.painter = ClipPainter(self.clips_dir, env_id, presets, size, max_frames, jpeg_quality)
        self._closing = threading.Event()
        self._lock = threading.Lock()
        self._jobs: dict[int, Future[Clip]] = {}
        self._queue: queue.PriorityQueue[tuple[int, int, Segment | None]] = queue.PriorityQueue()
        self._counter = itertools.count()
        self._pools = [self._pool() for _ in range(processes)]
        self._threads = [
            threading.Thread(
                target=self._work,
                args=(k if processes else None,),
                name=f"rlhp-clip-renderer-{k}",
                daemon=True,
            )
            for k in range(max(1, processes))
        ]
        for thread in self._threads:
            thread.start()

    def _pool(self) -> ProcessPoolExecutor:
        """One worker process, started now (spawned: this process has threads)."""
        p = self.painter
        pool = ProcessPoolExecutor(
            1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_painter,
            initargs=(
                p.clips_dir,
                pickle.dumps(p.presets),
                p.size,
                p.max_frames,
                p.jpeg_quality,
                os.getpid(),
            ),
        )
        pool.submit(_paint_in_process, None, None)
        return pool

    # -- cache ------------------------------------------------------------------------------

    def cached(self, segment_id: int, digest: str | None = None) -> Clip | None:
        """The clip of a segment if it is already on disk (and, given the segment's
        :func:`segment_digest`, rendered from that very segment)."""
        meta = self.clips_dir / f"segment-{int(segment_id)}.json"
        try:
            data = json.loads(meta.read_text())
        except (OSError, ValueError):
            return None
        data.pop("url", None)
        data.pop("sound_url", None)
        stored = data.pop("digest", None)
        if digest is not None and stored != digest:
            return None
        try:
            return Clip(**data)
        except TypeError:
            return None

    # -- scheduling ---------------------------------------------------------------------------

    def submit(self, segment: Segment, priority: int = PRIORITY_AHEAD) -> Future[Clip]:
        """Ask for a segment's clip; the future is done at once if the clip is cached."""
        if segment.id is None:
            raise ValueError("only stored segments (with an id) have clips")
        with self._lock:
            job = self._jobs.get(segment.id)
            if job is not None and not job.done():
                # Queue it again at this priority; the worker skips jobs already done.
                self._queue.put((priority, next(self._counter), segment))
                return job
            if job is not None and not job.cancelled() and job.exception() is None:
                return job
            job = Future()
            clip = self.cached(segment.id, segment_digest(segment))
            if clip is not None:
                job.set_result(clip)
            else:
                self._queue.put((priority, next(self._counter), segment))
            self._jobs[segment.id] = job
            return job

    def file(self, name: str) -> Path | None:
        """The file of a rendered clip, or ``None``: only names this renderer writes, only in
        ``RUN_DIR/clips/`` (no link out of it)."""
        if not CLIP_FILE_RE.fullmatch(name):
            return None
        clips_dir = self.clips_dir.resolve()
        path = (clips_dir / name).resolve()
        if path.parent != clips_dir or not path.is_file():
            return None
        return path

    def known(self, segment_id: int) -> Clip | None:
        """The clip of a segment this renderer has already rendered or found on disk (no
        segment needed: the page's next query mostly shows clips rendered ahead)."""
        with self._lock:
            job = self._jobs.get(int(segment_id))
        if job is None or not job.done() or job.cancelled() or job.exception() is not None:
            return None
        return job.result()

    def clip(self, segment: Segment, timeout: float | None = 300.0) -> Clip:
        """The clip of a segment, rendering it now (ahead of everything queued) if needed."""
        return self.submit(segment, PRIORITY_NOW).result(timeout)

    def render_frames(self, segment: Segment) -> tuple[list[np.ndarray], str, float | None]:
        """The frames of a segment's clip (in this thread), its kind and the time step."""
        return self.painter.render_frames(segment)

    def close(self) -> None:
        """Stop the workers after the jobs in hand; queued jobs are cancelled."""
        self._closing.set()
        for _ in self._threads:
            self._queue.put((-1, next(self._counter), None))
        for thread in self._threads:
            thread.join(timeout=60)

    # -- workers ------------------------------------------------------------------------------

    def _work(self, k: int | None) -> None:
        """Take the most urgent job and draw it: here, or in worker process ``k``."""
        try:
            while True:
                _, _, segment = self._queue.get()
                if segment is None:
                    break
                with self._lock:  # a job queued twice is taken by one thread only
                    job = self._jobs.get(_stored_id(segment))
                    if job is None or job.done() or job.running():
                        continue
                    if not job.set_running_or_notify_cancel():
                        continue
                try:
                    if k is None:
                        self.painter.env_id = self.env_id
                        clip = self.painter.paint(segment)
                    else:
                        clip = self._drawn(k, segment)
                    job.set_result(clip)
                except Exception as exc:
                    log.exception("rendering the clip of segment %s failed", segment.id)
                    job.set_exception(exc)
        finally:
            if self._closing.is_set():
                with self._lock:
                    for job in self._jobs.values():
                        if not job.done():
                            job.cancel()
            if k is None:
                self.painter.close()
            else:
                self._pools[k].shutdown(wait=True, cancel_futures=True)

    def _drawn(self, k: int, segment: Segment) -> Clip:
        """The clip as worker process ``k`` draws it. A process that died (killed, out of
        memory) is replaced and the clip asked of the new one once; one that takes longer than
        :data:`DRAW_SECONDS` is taken for hung, killed and replaced, and the clip fails."""
        for attempt in range(2):
            pool = self._pools[k]
            try:
                job = pool.submit(_paint_in_process, segment, self.env_id)
                clip = job.result(timeout=DRAW_SECONDS)
                assert clip is not None
                return clip
            except BrokenProcessPool:
                if self._closing.is_set():
                    raise
                log.error("the clip process %d died; starting another", k)
                self._replace(k)
                if attempt:
                    raise
            except TimeoutError:
                log.error("the clip process %d drew for %g s; starting another", k, DRAW_SECONDS)
                self._replace(k, kill=True)
                raise
        raise AssertionError("unreachable")

    def _replace(self, k: int, kill: bool = False) -> None:
        """A new worker process ``k`` in place of the old one (killed first if ``kill``)."""
        old = self._pools[k]
        if kill:
            for proc in list(getattr(old, "_processes", {}).values()):
                proc.kill()
        old.shutdown(wait=False, cancel_futures=True)
        self._pools[k] = self._pool()


def clip_name(segment_id: int, digest: str) -> str:
    """A sprite's name: the segment's id and its content, so a reused id (a run directory whose
    store was deleted and begun again) never shows, nor is served from a browser's cache as,
    the clip of another segment."""
    return f"segment-{int(segment_id)}-{digest[:DIGEST_CHARS]}.jpg"


def segment_digest(segment: Segment) -> str:
    """SHA-256 of what a clip shows: the segment's observations, actions and simulator states."""
    digest = hashlib.sha256()
    for array in (segment.obs, segment.actions, segment.states):
        if array is None:
            digest.update(b"none;")
            continue
        array = np.ascontiguousarray(array)
        digest.update(f"{array.dtype.str};{array.shape};".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def _stored_id(segment: Segment) -> int:
    """The store id of a segment that :meth:`ClipRenderer.submit` accepted (it has one)."""
    assert segment.id is not None
    return int(segment.id)
