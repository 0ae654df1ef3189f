"""A user's own Gymnasium env trains like any other, in the default asynchronous mode too.

The worker processes are started with ``spawn``: they run none of the test process's
registrations, and get ``user_envs`` importable only through the ``sys.path`` they inherit.
"""

from __future__ import annotations

import json
import pickle
import uuid

import gymnasium as gym
import pytest

import user_envs
from rlhp.cli import main
from rlhp.config import TrainConfig
from rlhp.core.errors import RlhpError
from rlhp.envs.presets import get_preset
from rlhp.loop.run import train

TINY = {"steps": 3000, "labels": 20, "eval_every": 1000}


@pytest.fixture
def fresh_id():
    """An id registered only in this process (and removed again afterwards)."""
    env_id = f"InProcessPoint{uuid.uuid4().hex[:8]}-v0"
    gym.register(env_id, entry_point=user_envs.PointGoal, max_episode_steps=50)
    yield env_id
    gym.registry.pop(env_id, None)


@pytest.mark.slow
def test_a_module_env_id_trains_through_the_cli_in_async_mode(tmp_path):
    run_dir = tmp_path / "point"
    code = main(
        ["train", "--env", "user_envs:PointGoal-v0", "--steps", str(TINY["steps"]),
         "--labels", str(TINY["labels"]), "--eval-every", str(TINY["eval_every"]),
         "--run-dir", str(run_dir), "--no-progress"]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((run_dir / "summary.json").read_text())
    assert 0 < summary["env_steps"] <= TINY["steps"]
    assert summary["labels_used"] == TINY["labels"]


@pytest.mark.slow
def test_an_env_registered_only_in_the_callers_process_trains_in_async_mode(tmp_path, fresh_id):
    cfg = TrainConfig(env_id=fresh_id, run_dir=str(tmp_path / "run"), progress=False, **TINY)
    assert not cfg.sync
    summary = train(cfg)
    assert 0 < summary["env_steps"] <= TINY["steps"]
    assert summary["labels_used"] == TINY["labels"]


def test_a_preset_carries_its_registration_to_a_process_without_it(fresh_id):
    sent = pickle.dumps(get_preset(fresh_id))
    gym.registry.pop(fresh_id)  # as in a spawned worker
    preset = pickle.loads(sent)
    env = preset.make_env()
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (4,)
        assert fresh_id in gym.registry
    finally:
        env.close()


def test_a_module_env_id_keeps_its_module_and_takes_its_shape_from_the_env():
    preset = get_preset("user_envs:PointGoal-v0")
    assert preset.env_id == "user_envs:PointGoal-v0"  # gym.make imports the module anywhere
    assert preset.horizon == user_envs.EPISODE_STEPS
    assert preset.segment_steps == 15  # 1.5 s at dt = 0.1 (paper A.1)


def test_an_unpicklable_entry_point_is_a_clear_error_in_async_mode():
    env_id = f"LambdaPoint{uuid.uuid4().hex[:8]}-v0"
    gym.register(env_id, entry_point=lambda **kw: user_envs.PointGoal(**kw), max_episode_steps=50)
    try:
        preset = get_preset(env_id)
        with pytest.raises(RlhpError, match="cannot be sent to the worker processes"):
            pickle.dumps(preset)
    finally:
        gym.registry.pop(env_id, None)


def test_an_unknown_module_is_a_clear_error():
    with pytest.raises(RlhpError, match="unknown environment 'no_such_module_x:Foo-v0'"):
        get_preset("no_such_module_x:Foo-v0")
    with pytest.raises(RlhpError, match="unknown environment 'user_envs:Nope-v0'"):
        get_preset("user_envs:Nope-v0")
