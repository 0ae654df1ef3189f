"""Clip rendering: real MuJoCo states replayed headless, plots where there is no state."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rlhp.core.segments import Segment
from rlhp.envs.presets import get_preset
from rlhp.web.clips import (
    MAX_CLIP_SECONDS,
    MIN_CLIP_SECONDS,
    ClipRenderer,
    clip_fps,
    frame_indices,
    segment_digest,
    sprite_sheet,
)
from segment_helpers import step_segment


def stepped_segment(env_id: str, steps: int, seed: int = 0, segment_id: int = 1) -> Segment:
    """A segment of a real env driven by random actions (render states kept if it has them)."""
    env = get_preset(env_id).make_env()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    try:
        return step_segment(env, steps, env_step=100, segment_id=segment_id)
    finally:
        env.close()


def tiles(path: Path, clip) -> list[np.ndarray]:
    sheet = np.asarray(Image.open(path).convert("RGB"))
    rows = -(-clip.frames // clip.columns)
    assert sheet.shape == (rows * clip.height, clip.columns * clip.width, 3)
    out = []
    for k in range(clip.frames):
        r, c = divmod(k, clip.columns)
        out.append(
            sheet[r * clip.height : (r + 1) * clip.height, c * clip.width : (c + 1) * clip.width]
        )
    return out


@pytest.fixture
def renderer(tmp_path: Path):
    r = ClipRenderer(tmp_path, "HalfCheetah-v5", size=64)
    yield r
    r.close()


def test_mujoco_clip_replays_the_stored_states(renderer: ClipRenderer, tmp_path: Path) -> None:
    segment = stepped_segment("HalfCheetah-v5", steps=12)
    clip = renderer.clip(segment)
    assert clip.kind == "render" and clip.frames == 12 and clip.segment_id == 1
    assert (clip.width, clip.height) == (64, 64) and clip.env_step == 100
    frames = tiles(tmp_path / "clips" / clip.name, clip)
    assert all(f.std() > 5 for f in frames), "every frame shows a scene, not a blank"
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1, "the body moves"
    assert renderer.cached(1) == clip


def test_same_state_renders_the_same_frame(renderer: ClipRenderer) -> None:
    segment = stepped_segment("HalfCheetah-v5", steps=2)
    segment.states = np.stack([segment.states[0], segment.states[0]])
    frames, kind, _ = renderer.render_frames(segment)
    assert kind == "render"
    np.testing.assert_array_equal(frames[0], frames[1])


def test_clips_are_cached_on_disk(renderer: ClipRenderer, tmp_path: Path) -> None:
    segment = stepped_segment("HalfCheetah-v5", steps=3)
    first = renderer.clip(segment)
    sprite = tmp_path / "clips" / first.name
    stamp = sprite.stat().st_mtime_ns
    again = ClipRenderer(tmp_path, "HalfCheetah-v5", size=64)
    try:
        assert again.clip(segment) == first
    finally:
        again.close()
    assert sprite.stat().st_mtime_ns == stamp
    assert sorted(p.name for p in (tmp_path / "clips").iterdir()) == [
        first.name,
        "segment-1.json",
    ]
    assert first.name.startswith("segment-1-") and first.name.endswith(".jpg")


def test_the_clip_cache_is_keyed_by_the_segments_content(tmp_path: Path) -> None:
    """A run directory reused after its store was deleted: segment 1 is another segment now."""
    old = stepped_segment("CartPole-v1", steps=10, seed=0)
    new = stepped_segment("CartPole-v1", steps=10, seed=1)
    assert old.id == new.id == 1
    renderer = ClipRenderer(tmp_path, "CartPole-v1", size=64)
    try:
        first = renderer.clip(old)
    finally:
        renderer.close()
    again = ClipRenderer(tmp_path, "CartPole-v1", size=64)
    try:
        assert again.cached(1, segment_digest(old)) == first
        assert again.cached(1, segment_digest(new)) is None
        second = again.clip(new)
    finally:
        again.close()
    assert not np.array_equal(old.obs, new.obs)
    assert second.name != first.name  # a new URL: no browser shows the old sprite for it
    assert (tmp_path / "clips" / second.name).is_file()


def test_segment_without_state_is_an_honest_plot(tmp_path: Path) -> None:
    stepped = stepped_segment("CartPole-v1", steps=10)
    # An env whose state rlhp cannot restore (say, a user's own): the same clip, no states.
    segment = Segment(stepped.obs, stepped.actions, stepped.true_rewards, None, 100, 1)
    renderer = ClipRenderer(tmp_path, "CartPole-v1", size=96)
    try:
        clip = renderer.clip(segment)
    finally:
        renderer.close()
    assert clip.kind == "plot" and clip.frames == 10
    frames = tiles(tmp_path / "clips" / clip.name, clip)
    assert all(f.std() > 5 for f in frames)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 100, "cursor moves"


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1", "MountainCarContinuous-v0"])
def test_classic_control_is_drawn_by_its_own_renderer_from_the_stored_state(
    tmp_path: Path, env_id: str
) -> None:
    """Issue 12: CartPole, Pendulum and MountainCar showed a plot of unlabelled lines; their
    state can be set and drawn by the env's own renderer, which is what a person can judge."""
    segment = stepped_segment(env_id, steps=12)
    assert segment.states is not None and len(segment.states) == 12
    renderer = ClipRenderer(tmp_path, env_id, size=120)
    try:
        clip = renderer.clip(segment)
    finally:
        renderer.close()
    assert clip.kind == "render" and clip.frames == 12
    assert max(clip.width, clip.height) == 120
    frames = tiles(tmp_path / "clips" / clip.name, clip)
    # The env's renderer, fed each stored state, draws the same pictures as it did in the run.
    env = get_preset(env_id).make_env(render_mode="rgb_array")
    env.reset(seed=0)
    from rlhp.envs.wrappers import set_physics_state

    set_physics_state(env, segment.states[5])
    expected = np.asarray(
        Image.fromarray(np.asarray(env.render())).resize((clip.width, clip.height))
    )
    env.close()
    assert np.abs(frames[5].astype(int) - expected.astype(int)).mean() < 12  # JPEG and scaling
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 50, "it moves"


def test_image_observations_are_shown_as_they_are(tmp_path: Path) -> None:
    # A bright square moving across a dark frame, as an Atari-like pixel observation.
    obs = np.full((6, 32, 32, 3), 30, dtype=np.uint8)
    for k in range(6):
        obs[k, 8:16, 4 * k : 4 * k + 8] = 230
    segment = Segment(obs, np.zeros(6), np.zeros(6, dtype=np.float32), id=3)
    renderer = ClipRenderer(tmp_path, None)
    try:
        clip = renderer.clip(segment)
    finally:
        renderer.close()
    # Enlarged by whole pixels to at least 200 on a side: 7 × 32.
    assert clip.kind == "pixels" and clip.frames == 6 and clip.width == clip.height == 224
    frames = [t[3::7, 3::7] for t in tiles(tmp_path / "clips" / clip.name, clip)]
    # JPEG is lossy: the tiles are close to the observations, not equal.
    assert np.abs(frames[4].astype(int) - obs[4].astype(int)).mean() < 8
    assert np.abs(frames[4].astype(int) - obs[0].astype(int)).mean() > 20


def test_long_segments_are_sampled_evenly_and_play_for_one_to_two_seconds() -> None:
    assert list(frame_indices(5, 60)) == [0, 1, 2, 3, 4]
    picked = frame_indices(200, 50)
    assert len(picked) == 50 and picked[0] == 0 and picked[-1] == 199
    assert clip_fps(60, 60, 0.008) == pytest.approx(60 / MIN_CLIP_SECONDS)
    assert clip_fps(60, 60, 0.05) == pytest.approx(60 / MAX_CLIP_SECONDS)
    assert clip_fps(30, 30, 0.05) == pytest.approx(20.0)


def test_sprite_sheet_tiles_frames_in_order() -> None:
    frames = [np.full((4, 6, 3), 20 * k, dtype=np.uint8) for k in range(5)]
    sheet, columns = sprite_sheet(frames)
    assert columns == 3 and sheet.size == (18, 8)
    pixels = np.asarray(sheet)
    assert pixels[0, 0, 0] == 0 and pixels[0, 6, 0] == 20 and pixels[4, 0, 0] == 60
    with pytest.raises(ValueError):
        sprite_sheet([])


def test_the_plot_names_each_observation_and_its_value_at_the_cursor() -> None:
    from rlhp.web.clips import plot_frames

    obs = np.cumsum(np.random.default_rng(0).normal(size=(12, 4)), axis=0)
    named = plot_frames(obs, 256, ["cart x", "cart speed", "pole angle", "pole speed"])
    plain = plot_frames(obs, 256)
    legend = slice(256 - 40, 256)  # the legend's rows under the plot
    assert not np.array_equal(named[0][legend], plain[0][legend]), "names drawn"
    assert not np.array_equal(named[0][legend], named[5][legend]), "values follow the cursor"
    assert np.array_equal(named[0][:20], named[5][:20]), "the title stays"


@pytest.mark.parametrize("env_id", ["HalfCheetah-v5", "Pendulum-v1"])
def test_worker_processes_draw_the_clips_the_thread_draws(tmp_path: Path, env_id: str) -> None:
    """Clips drawn two at a time in worker processes: the same files as one thread writes, and
    no simulator in the page's own process."""
    segments = [stepped_segment(env_id, steps=8, seed=k, segment_id=k + 1) for k in range(4)]
    here = ClipRenderer(tmp_path / "here", env_id, size=64)
    try:
        expected = [here.clip(s) for s in segments]
    finally:
        here.close()
    apart = ClipRenderer(tmp_path / "apart", env_id, size=64, processes=2)
    try:
        jobs = [apart.submit(s) for s in segments]
        drawn = [job.result(timeout=120) for job in jobs]
        assert apart.painter._env is None  # drawn in the worker processes
    finally:
        apart.close()
    assert drawn == expected
    assert drawn[0].kind == "render"
    for clip in drawn:
        assert (tmp_path / "apart" / "clips" / clip.name).read_bytes() == (
            tmp_path / "here" / "clips" / clip.name
        ).read_bytes()


def test_a_worker_process_that_dies_is_replaced(tmp_path: Path) -> None:
    import os
    import signal

    renderer = ClipRenderer(tmp_path, "Pendulum-v1", size=64, processes=1)
    try:
        first = renderer.clip(stepped_segment("Pendulum-v1", steps=6, seed=0, segment_id=1))
        for pid in list(renderer._pools[0]._processes):  # type: ignore[attr-defined]
            os.kill(pid, signal.SIGKILL)
        second = renderer.clip(stepped_segment("Pendulum-v1", steps=6, seed=1, segment_id=2))
    finally:
        renderer.close()
    assert first.kind == second.kind == "render" and second.segment_id == 2
    assert (tmp_path / "clips" / second.name).is_file()


def test_a_clip_looks_the_same_whichever_segment_was_drawn_first(tmp_path: Path) -> None:
    """The MuJoCo camera is placed when the env is first drawn: at its reset state, not at
    the first segment's, so a clip does not depend on what the renderer drew before it."""
    one = stepped_segment("HalfCheetah-v5", steps=6, seed=0, segment_id=1)
    two = stepped_segment("HalfCheetah-v5", steps=6, seed=3, segment_id=2)
    sprites = []
    for name, order in (("forward", (one, two)), ("backward", (two, one))):
        renderer = ClipRenderer(tmp_path / name, "HalfCheetah-v5", size=64)
        try:
            clips = {s.id: renderer.clip(s) for s in order}
        finally:
            renderer.close()
        sprites.append((tmp_path / name / "clips" / clips[2].name).read_bytes())
    assert sprites[0] == sprites[1]


def test_a_clip_asked_for_again_while_it_is_drawn_is_drawn_once(tmp_path: Path) -> None:
    """Render-ahead asks again for clips it asked for: with two drawing threads the second
    request for a clip in hand waits on the same job, and nothing else is dropped."""
    from rlhp.web.clips import PRIORITY_NOW

    first, other = (stepped_segment("HalfCheetah-v5", steps=30, seed=k, segment_id=k + 1)
                    for k in range(2))  # fmt: skip
    renderer = ClipRenderer(tmp_path, "HalfCheetah-v5", size=64, processes=2)
    try:
        job = renderer.submit(first)
        deadline = time.time() + 60
        while not job.running() and not job.done() and time.time() < deadline:
            time.sleep(0.01)
        again = renderer.submit(first, PRIORITY_NOW)
        later = renderer.submit(other)
        assert again is job
        assert job.result(timeout=120).segment_id == 1
        assert later.result(timeout=120).segment_id == 2
        assert all(thread.is_alive() for thread in renderer._threads)
    finally:
        renderer.close()
