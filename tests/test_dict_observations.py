"""Composite observations (Dict, Tuple): the flat rows rlhp keeps, r̂ per part, a Dict env end to
end (async run, page, export/import, video, rlhp.load, LearnedReward), SAC's Dict replay buffer
through a resume, and the goal teacher."""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import user_envs
from rlhp.cli import main
from rlhp.core.layout import LAYOUT_KEY, ObsLayout
from rlhp.core.segments import Segment
from rlhp.envs.observations import Rows, composite_obs, normalised_keys
from rlhp.envs.presets import get_preset
from rlhp.feedback.goals import CloserToGoal
from rlhp.reward import CompositeEncoder, EnsembleMultiInput, PreferenceData, make_reward_model
from rlhp.reward.config import RewardFitConfig
from rlhp.store import Store
from rlhp.store.transfer import IMPORTED_KEY

DICT_ENV = f"user_envs:{user_envs.DICT_ENV_ID}"


class _Nested(gym.Env):
    """A nested composite space with a text part, for the flattening alone."""

    observation_space = gym.spaces.Dict(
        {
            "arm": gym.spaces.Tuple((gym.spaces.Box(-1, 1, (2,)), gym.spaces.Discrete(3))),
            "mission": gym.spaces.Text(10),
            "grip": gym.spaces.MultiBinary(2),
        }
    )
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        return self._obs(), {}

    def step(self, action):
        return self._obs(), 0.0, False, False, {}

    def _obs(self):
        return {
            "arm": (np.array([0.5, -0.5], np.float32), 2),
            "mission": "go",
            "grip": np.array([1, 0], np.int8),
        }


def test_a_nested_space_becomes_a_flat_dict_of_its_numeric_parts_without_the_text():
    env = composite_obs(_Nested())
    assert list(env.observation_space.spaces) == ["arm/0", "arm/1", "grip"]
    obs, _ = env.reset()
    assert set(obs) == {"arm/0", "arm/1", "grip"} and obs["arm/1"] == 2
    layout = ObsLayout.of(env.observation_space)
    assert [(p.key, p.kind, p.width) for p in layout.parts] == [
        ("arm/0", "vector", 2), ("arm/1", "discrete", 1), ("grip", "vector", 2)
    ]  # fmt: skip
    # A reader given the raw env gets the same rows as the run's wrapped env.
    raw_rows = Rows(_Nested.observation_space)(_Nested()._obs())
    np.testing.assert_array_equal(raw_rows, layout.flatten(obs))
    np.testing.assert_array_equal(raw_rows, [0.5, -0.5, 2.0, 1.0, 0.0])


def test_rows_read_back_into_their_parts_exactly_and_a_bad_layout_is_refused():
    env = get_preset(DICT_ENV).make_env()
    layout = ObsLayout.of(env.observation_space)
    assert layout is not None and {p.key: p.kind for p in layout.parts}["view"] == "image"
    env.reset(seed=3)
    batch = [env.step(env.action_space.sample())[0] for _ in range(4)]
    stacked = {k: np.stack([o[k] for o in batch]) for k in batch[0]}
    rows = layout.flatten(stacked)
    assert rows.shape == (4, 2 + 2 + 2 + 1 + user_envs.VIEW**2 * 3) and rows.dtype == np.float32
    back = layout.unflatten(rows)
    for key, value in stacked.items():
        np.testing.assert_array_equal(back[key], value)
    assert ObsLayout.from_json(json.loads(json.dumps(layout.to_json()))) == layout
    for bad in ([], [{"key": "a"}], [{"key": "a", "shape": [-1], "kind": "vector", "n": 0}],
                [{"key": "a", "shape": [2], "kind": "sound", "n": 0}],
                [{"key": "a", "shape": [], "kind": "discrete", "n": 0}],
                [{"key": "a", "shape": [2], "kind": "vector", "n": 0}] * 2, "rows"):  # fmt: skip
        with pytest.raises(ValueError):
            ObsLayout.from_json(bad)
    # VecNormalize standardises the vector parts only: not the flag, not the picture.
    assert normalised_keys(env.observation_space) == [
        "achieved_goal",
        "desired_goal",
        "observation",
    ]


def _segment(layout: ObsLayout, rng: np.random.Generator, near: int, left: int | None) -> Segment:
    """Six steps; the picture is dark but for one lit pixel in its left or right half (none
    where ``left`` is None). Its true return: ``near``, plus 1 for a pixel on the left."""
    n = 6
    view = np.zeros((n, user_envs.VIEW, user_envs.VIEW, 3), np.uint8)
    if left is not None:
        half = user_envs.VIEW // 2
        for t in range(n):
            col = rng.integers(0, half) + (0 if left else half)
            view[t, rng.integers(0, user_envs.VIEW), col, rng.integers(0, 3)] = 255
    point = rng.normal(size=(n, 2)) * 0.1
    parts = {
        "observation": point, "achieved_goal": point,
        "desired_goal": rng.normal(size=(n, 2)) * 0.1, "near": np.full(n, near),
        "view": view,
    }  # fmt: skip
    rows = layout.flatten(parts)
    actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
    return Segment(rows, actions, np.zeros(n, np.float32) + near + (left or 0))


@pytest.mark.parametrize("what", ["near", "view"])
def test_the_reward_model_learns_a_preference_that_only_one_part_shows(what):
    env = get_preset(DICT_ENV).make_env()
    space = env.observation_space
    model = make_reward_model(space, env.action_space, RewardFitConfig(ensemble_size=2), seed=0)
    encoder = model.encoder
    assert isinstance(encoder, CompositeEncoder) and isinstance(model.net, EnsembleMultiInput)
    layout = encoder.layout
    rng = np.random.default_rng(0)
    pairs = []
    for q in range(200):
        if what == "near":  # the flag decides; the pictures are alike (dark)
            a, b = (_segment(layout, rng, k, None) for k in rng.permutation(2))
        else:  # where the lit pixel is decides; the flag is the same
            a, b = (_segment(layout, rng, 0, int(x)) for x in rng.permutation(2))
        pairs.append((a, b, 1.0 if a.true_return > b.true_return else 0.0, q + 1))
    data = PreferenceData.build(pairs, val_fraction=1 / math.e)
    before = model.accuracy(data, np.flatnonzero(data.is_val))
    result = model.fit(data, epochs=40)
    assert result.val_accuracy > 0.9 > before


def test_the_encoder_one_hot_encodes_discrete_parts_and_scales_pictures_channels_first():
    env = get_preset(DICT_ENV).make_env()
    model = make_reward_model(env.observation_space, env.action_space, RewardFitConfig())
    enc = model.encoder
    assert isinstance(enc, CompositeEncoder)
    layout = enc.layout
    view = np.zeros((1, user_envs.VIEW, user_envs.VIEW, 3), np.uint8)
    view[0, 1, 2, 0] = 255
    rows = layout.flatten({"observation": [[1, 2]], "achieved_goal": [[3, 4]],
                           "desired_goal": [[5, 6]], "near": [1], "view": view})  # fmt: skip
    f = enc.numpy(rows, np.array([[0.5, -0.5]], np.float32))[0]
    np.testing.assert_array_equal(f[:10], [3, 4, 5, 6, 1, 2, 0, 1, 0.5, -0.5])
    pixels = f[enc.flat_dim :].reshape(3, user_envs.VIEW, user_envs.VIEW)
    assert pixels[0, 1, 2] == 1.0 and pixels.sum() == 1.0


def _cli(*args: str) -> None:
    assert main(list(args)) == 0


@pytest.mark.slow
def test_a_dict_env_runs_end_to_end(tmp_path: Path):
    import rlhp
    from rlhp.readers.api import LearnedReward
    from rlhp.web.server import LabelServer
    from test_web_api import TOKEN, Client

    run = tmp_path / "run"
    _cli(
        "train",
        "--env",
        DICT_ENV,
        "--steps",
        "2000",
        "--labels",
        "12",
        "--eval-every",
        "1000",
        "--run-dir",
        str(run),
        "--no-progress",
    )  # fmt: skip (async: the default)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["labels_used"] == 12 and summary["env_steps"] == 2000
    with Store(run, create=False) as store:
        layout = ObsLayout.from_json(store.get_meta(LAYOUT_KEY))
        seg = store.recent_segments(1)[0]
        assert seg.obs.shape[1] == layout.size and seg.states is not None
        ids = [s.id for s in store.recent_segments(2)]
        store.add_queries([(ids[0], ids[1])], None, "random", 2000, 1)
    # Export and import keep the rows and their layout.
    out = tmp_path / "labels.zip"
    _cli("export", str(run), "--out", str(out))
    with zipfile.ZipFile(out) as zf:
        assert ObsLayout.from_json(json.loads(zf.read("manifest.json"))[LAYOUT_KEY]) == layout
    seeded = tmp_path / "seeded"
    _cli("import", str(out), "--run-dir", str(seeded))
    with Store(run, create=False) as a, Store(seeded, create=False) as b:
        assert b.get_meta(LAYOUT_KEY) == a.get_meta(LAYOUT_KEY)
        first = b.recent_segments(1)[0]
        np.testing.assert_array_equal(first.obs, a.get_segments([first.id])[0].obs)
    # The page shows the env's own render of a clip, replayed from its states.
    server = LabelServer(run, token=TOKEN, clip_size=64).start()
    try:
        status, pair = Client(server).next("ann")
        assert status == 200 and pair["clips"][0]["kind"] == "render"
        assert Client(server).label(pair["query_id"], "left", "ann")[0] == 200
    finally:
        server.stop()
    # A video with r̂, rlhp.load's policy and LearnedReward on the user's own (raw) env.
    video = tmp_path / "clip.mp4"
    _cli("video", str(run), "--out", str(video), "--episodes", "1")
    assert video.stat().st_size > 1000
    loaded = rlhp.load(run)
    obs, _ = loaded.preset.make_env().reset(seed=0)
    assert np.asarray(loaded.predict(obs)).shape == (2,)
    env = LearnedReward(gym.make(user_envs.DICT_ENV_ID), run)
    env.reset(seed=0)
    _, r_hat, _, _, info = env.step(np.zeros(2, np.float32))
    assert math.isfinite(r_hat) and "true_reward" in info


@pytest.mark.slow
def test_sac_on_a_dict_env_saves_its_replay_buffer_and_loads_it_back(tmp_path: Path):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rlhp.agents.factory import make_agent
    from rlhp.config import TrainConfig
    from rlhp.envs.observations import pictures_first
    from rlhp.loop.checkpoints import Checkpoints

    run = tmp_path / "run"
    _cli("train", "--env", DICT_ENV, "--algo", "sac", "--labels", "16", "--learning-starts",
         "100", "--relabel-replay", "--sync", "--no-progress", "--run-dir", str(run),
         "--steps", "450")  # fmt: skip
    ckpt = run / "checkpoints" / "step-0000000450"
    saved = np.load(ckpt / "replay.npz")
    assert {"observations.view", "next_observations.near"} <= set(saved.files)
    cfg = TrainConfig.from_dict(json.loads((run / "config.json").read_text()))
    preset = cfg.preset()
    venv = pictures_first(DummyVecEnv([preset.make_env]))
    agent = Checkpoints.agent(ckpt, "sac", lambda: make_agent("sac", venv, preset, 0))
    buf = agent.replay_buffer
    assert buf is not None and 0 < buf.pos < 450  # the steps after the first labels' play
    assert buf.observations["view"].shape[2:] == (3, user_envs.VIEW, user_envs.VIEW)
    for key in ("view", "near", "desired_goal"):
        np.testing.assert_array_equal(buf.observations[key], saved[f"observations.{key}"])
    assert buf.observations["view"][: buf.pos].any(), "the pictures were stored"


def _goal_segment(layout: ObsLayout, gaps: list[float]) -> Segment:
    n = len(gaps)
    achieved = np.zeros((n, 3))
    achieved[:, 0] = gaps
    parts = {
        "achieved_goal": achieved,
        "desired_goal": np.zeros((n, 3)),
        "observation": np.zeros((n, 10)),
    }
    return Segment(layout.flatten(parts), np.zeros((n, 4), np.float32), np.zeros(n, np.float32))


def test_the_goal_teacher_prefers_the_clip_that_stays_closer_and_cannot_tell_a_centimetre():
    teacher = CloserToGoal("FetchReachDense-v4")
    layout = teacher.layout()
    assert [p.key for p in layout.parts] == ["achieved_goal", "desired_goal", "observation"]
    near, far = _goal_segment(layout, [0.10, 0.05, 0.02]), _goal_segment(layout, [0.2, 0.2, 0.1])
    assert teacher(near, far) > 0 > teacher(far, near)
    almost = _goal_segment(layout, [0.105, 0.055, 0.025])
    assert teacher(near, almost) == 0.0


def test_sacs_buffer_of_channels_first_pictures_is_read_back_in_the_envs_layout():
    from stable_baselines3.common.buffers import DictReplayBuffer
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rlhp.envs.observations import pictures_first
    from rlhp.loop.consumers import buffered_steps

    venv = pictures_first(DummyVecEnv([get_preset(DICT_ENV).make_env]))
    raw = venv.venv.observation_space  # the env's: the picture channels last
    layout = ObsLayout.of(raw)
    assert venv.observation_space["view"].shape == (3, user_envs.VIEW, user_envs.VIEW)
    buf = DictReplayBuffer(8, venv.observation_space, venv.action_space, n_envs=1)
    seen = []
    obs = venv.reset()
    for _ in range(5):
        action = np.array([venv.action_space.sample()])
        new, reward, done, _ = venv.step(action)
        seen.append({k: np.moveaxis(v, 1, -1) if k == "view" else v.copy() for k, v in obs.items()})
        buf.add(dict(obs), dict(new), action, reward, done, [{}])  # (it reshapes their "near")
        obs = new
    rows, _ = buffered_steps(buf, layout)
    want = np.concatenate([layout.flatten(o) for o in seen])
    np.testing.assert_array_equal(rows, want)


def test_a_run_on_rows_of_another_layout_is_refused_before_anything_is_written(
    tmp_path: Path, capsys
):
    run = tmp_path / "seeded"
    with Store(run) as store:  # as `rlhp import` leaves it, from another layout's export
        store.set_meta("env_id", DICT_ENV)
        store.set_meta(IMPORTED_KEY, {"file": "old.zip", "env_id": DICT_ENV})
        store.set_meta(LAYOUT_KEY, [{"key": "observation", "shape": [2], "kind": "vector", "n": 0}])
    before = sorted(p.name for p in run.iterdir())
    code = main(["train", "--env", DICT_ENV, "--steps", "500", "--run-dir", str(run)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "laid out as" in err[0]
    assert sorted(p.name for p in run.iterdir()) == before
    (tmp_path / "d.npz").write_bytes(b"")  # refused before it is read
    code = main(["train", "--env", DICT_ENV, "--demos", str(tmp_path / "d.npz"),
                 "--run-dir", str(tmp_path / "other")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "Box observations only" in err[-1]
