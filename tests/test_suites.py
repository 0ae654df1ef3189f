"""The env suites' presets (MiniGrid, Fetch, Meta-World, DeepMind Control): each env builds with
the paper's wrappers, its clips replay from their states, r̂ takes its observations; MiniGrid's
absorbing goal and its teacher's measure of progress; a missing extra is one line."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from rlhp.agents.factory import make_agent
from rlhp.cli import main
from rlhp.core.errors import RlhpError
from rlhp.core.layout import ObsLayout
from rlhp.envs.observations import pictures_first
from rlhp.envs.presets import PRESETS, get_preset
from rlhp.envs.suites import METAWORLD_TASKS
from rlhp.envs.wrappers import physics_state, set_physics_state
from rlhp.reward import make_reward_model
from rlhp.reward.config import RewardFitConfig

SUITES = [
    "MiniGrid-DoorKey-5x5-v0",
    "MiniGrid-Empty-5x5-v0",
    "FetchReachDense-v4",
    "FetchPushDense-v4",
    "rlhp/MetaWorld-button-press-v3",
    "rlhp/MetaWorld-door-open-v3",
    "dm_control/walker-walk-v0",
    "dm_control/cheetah-run-v0",
]


def test_every_metaworld_task_has_a_preset():
    assert {f"rlhp/MetaWorld-{t}" for t in METAWORLD_TASKS} <= set(PRESETS)


@pytest.mark.parametrize("env_id", SUITES)
def test_a_suite_env_builds_with_the_fixed_horizon_and_replays_its_clips(env_id):
    preset = get_preset(env_id)
    env = preset.make_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.action_space.seed(0)
    steps, terminated, truncated = 0, False, False
    states = []
    while not truncated:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated, "the paper's fixed horizon: no episode ends early"
        assert np.isfinite(info["true_reward"])
        states.append(info["render_state"])
        steps += 1
    assert steps == preset.horizon
    assert preset.segment_steps <= preset.horizon
    # A clip's frame replays from the state saved with it, in another env of the task.
    want = np.asarray(env.render())
    other = preset.make_env(render_mode="rgb_array")
    other.reset(seed=123)
    set_physics_state(other, physics_state(env))
    got = np.asarray(other.render())
    assert got.shape == want.shape and np.abs(got.astype(int) - want).mean() < 3.0
    # r̂ is built for its observations (a Dict's parts, or the Box).
    model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
    layout = ObsLayout.of(env.observation_space)
    width = layout.size if layout is not None else int(np.prod(env.observation_space.shape))
    obs = env.observation_space.sample()
    rows = layout.flatten({k: np.asarray(v)[None] for k, v in obs.items()}) if layout else obs[None]
    assert rows.shape == (1, width)
    assert np.isfinite(model.predict(rows, np.asarray(env.action_space.sample())[None])).all()
    # The agent of the preset's algorithm builds on it and acts.
    algo = preset.run_defaults.get("algo", "ppo")
    venv = pictures_first(DummyVecEnv([preset.make_env]))
    agent = make_agent(algo, venv, preset, seed=0)
    action = agent.predict(venv.reset())[0]
    assert env.action_space.contains(np.asarray(action[0], dtype=env.action_space.dtype))


def test_a_minigrid_clip_on_the_page_is_the_envs_own_render(tmp_path):
    from rlhp.core.segments import Segment
    from rlhp.web.clips import ClipRenderer

    env = get_preset("MiniGrid-DoorKey-5x5-v0").make_env()
    env.reset(seed=0)
    layout = ObsLayout.of(env.observation_space)
    rows, states = [], []
    for _ in range(6):
        obs, _, _, _, info = env.step(env.action_space.sample())
        rows.append(layout.flatten(obs))
        states.append(info["render_state"])
    segment = Segment(np.stack(rows), np.zeros(6, np.int64), np.zeros(6, np.float32),
                      np.stack(states), env_step=0, id=1)  # fmt: skip
    renderer = ClipRenderer(tmp_path, "MiniGrid-DoorKey-5x5-v0", size=64)
    try:
        clip = renderer.clip(segment)
    finally:
        renderer.close()
    assert clip.kind == "render" and clip.frames == 6


def _scripted(env, actions):
    infos = []
    for a in actions:
        infos.append(env.step(a)[4])
    return infos


def test_minigrid_stays_at_its_goal_and_its_teacher_sees_the_progress():
    env = get_preset("MiniGrid-Empty-5x5-v0").make_env()
    env.reset(seed=0)
    u = env.unwrapped
    # Empty-5x5: the agent starts at (1, 1) facing right; the goal is at (3, 3).
    assert tuple(u.agent_pos) == (1, 1) and u.agent_dir == 0
    forward, right = u.actions.forward, u.actions.right
    infos = _scripted(env, [forward, forward, right, forward])  # (3, 1), then down to (3, 2)
    progress = [i["label_reward"] for i in infos]
    assert progress[0] < progress[1] and progress[1] == progress[2] < progress[3], progress
    assert env.step(u.actions.done)[0]["ended"] == 0
    obs, reward, terminated, truncated, info = env.step(forward)  # onto the goal
    assert reward > 0 and not terminated and info["label_reward"] == 3.0
    assert obs["ended"] == 1, "the absorbing end is visible in the observation"
    after = [env.step(a) for a in (u.actions.left, forward, forward)]
    assert all(r == 0.0 for _, r, *_ in after), "nothing more is earned at the goal"
    assert all(i["label_reward"] == 3.0 for *_, i in after)
    assert all(np.array_equal(o["image"], obs["image"]) for o, *_ in after), "absorbing"


def test_minigrid_progress_counts_the_key_and_the_door():
    env = get_preset("MiniGrid-DoorKey-5x5-v0").make_env()
    env.reset(seed=0)
    wrapper = env.get_wrapper_attr("_potential").__self__
    u = env.unwrapped
    before = wrapper._potential()
    key = next(u.grid.get(x, y) for x in range(u.width) for y in range(u.height)
               if u.grid.get(x, y) is not None and u.grid.get(x, y).type == "key")  # fmt: skip
    u.carrying = key
    u.grid.set(*key.cur_pos, None)
    holding = wrapper._potential()
    assert 0.5 < holding - before < 1.5, "holding the key is a stage further"
    door = next(u.grid.get(x, y) for x in range(u.width) for y in range(u.height)
                if u.grid.get(x, y) is not None and u.grid.get(x, y).type == "door")  # fmt: skip
    door.is_open = True
    assert 0.5 < wrapper._potential() - holding < 1.5, "an open door, one more"


def test_a_missing_suite_is_one_line_naming_its_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "shimmy", None)  # import shimmy fails
    with pytest.raises(RlhpError, match=r"pip install 'rlhp\[dmc\]'"):
        get_preset("dm_control/walker-walk-v0").make_env()
    assert main(["train", "--env", "dm_control/walker-walk-v0", "--steps", "1000",
                 "--run-dir", "/nonexistent/never-made"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rlhp[dmc]" in err[0]


@pytest.mark.slow
def test_minigrid_trains_with_its_preset(tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--env", "MiniGrid-Empty-5x5-v0", "--steps", "3000", "--labels", "20",
                 "--eval-every", "1500", "--sync", "--no-progress", "--run-dir", str(run)]) == 0  # fmt: skip
    import json

    summary = json.loads((run / "summary.json").read_text())
    assert summary["labels_used"] == 20 and summary["env_steps"] == 3000
    assert isinstance(gym.make("MiniGrid-Empty-5x5-v0").observation_space, gym.spaces.Dict)
