"""Behaviour measures (rlhp.examples.behaviours) on hand-made simulator states, and
`rlhp evaluate --measure` on a real run."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from rlhp.examples.behaviours import backflips, ground_contacts, one_leg
from rlhp.loop.evaluation import Episode

STAND_Z = 1.2  # the Hopper's root height with its foot on the floor (joints straight)


def hopper(path: list[tuple[float, float]]) -> Episode:
    """An episode of Hopper-v5 states: ``(root height, pitch)`` per step, joints straight."""
    states = np.zeros((len(path), 12))
    for t, (z, pitch) in enumerate(path):
        states[t, :6] = [0.01 * t, z, pitch, 0.0, 0.0, 0.0]
    return Episode("Hopper-v5", states, np.zeros((len(path), 3)), np.zeros(len(path)), 0.008)


def flip(
    turn_degrees: float,
    land_pitch: float | None = None,
    air_z: float = 2.5,
    land_z: float = STAND_Z,
) -> Episode:
    """Stand, jump and turn backwards by ``turn_degrees`` in the air, come down and stand (or
    come down at ``land_z`` with the pitch ``land_pitch``)."""
    turn = -math.radians(turn_degrees)
    end = turn if land_pitch is None else land_pitch
    path = [(STAND_Z, 0.0)] * 20
    path += [(air_z, turn * k / 59) for k in range(60)]
    path += [(land_z, end)] * 40
    return hopper(path)


def test_standing_touches_the_floor_with_the_foot_only_and_flying_touches_nothing():
    touching = ground_contacts("Hopper-v5", hopper([(STAND_Z, 0.0), (2.5, 0.0)]).states)
    assert touching == [frozenset({"foot_geom"}), frozenset()]


def test_a_backflip_landed_on_the_foot_counts():
    got = backflips(flip(360))
    assert got["landed_backflips"] == 1 and got["air_turns"] == 1
    assert got["largest_air_turn_degrees"] == pytest.approx(360, abs=1)


@pytest.mark.parametrize(
    ("episode", "why"),
    [
        (flip(180), "half a turn"),
        (flip(-360), "a forward flip"),
        (flip(360, -2 * math.pi + 1.3, land_z=0.6), "a full turn, then down on its side"),
        (flip(360, air_z=0.05), "a roll on the ground: the body touches it throughout"),
    ],
)
def test_what_is_not_a_landed_backflip(episode, why):
    got = backflips(episode)
    assert got["landed_backflips"] == 0, why
    if "its side" in why:
        assert got["air_turns"] == 1, "turned in the air, not landed"


def test_one_leg_reads_speed_and_which_leg_touches():
    states = np.zeros((30, 18))
    states[:, 9] = 2.0  # forward at 2 m/s
    states[:20, 1] = -0.1  # the root low enough for the back foot alone to touch
    states[20:, 1] = -0.2  # lower: both feet
    got = one_leg(Episode("HalfCheetah-v5", states, np.zeros((30, 6)), np.zeros(30), 0.05))
    assert got["speed"] == pytest.approx(2.0)
    assert got["back_leg_share"] == 1.0
    assert got["front_leg_share"] == got["other_leg_share"] == pytest.approx(1 / 3)


@pytest.mark.slow
def test_rlhp_evaluate_scores_a_run_by_a_measure(tmp_path, capsys):
    from rlhp.cli import main

    run = tmp_path / "run"
    args = ["train", "--env", "Hopper-v5", "--reward", "true", "--steps", "2048",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "2", "--json",
                 "--measure", "rlhp.examples.behaviours:backflips"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert result["measure"]["name"] == "rlhp.examples.behaviours:backflips"
    assert [set(ep["measure"]) for ep in result["episodes"]] == [
        {"landed_backflips", "air_turns", "largest_air_turn_degrees", "airborne_share"}
    ] * 2
    assert result["measure"]["mean"]["landed_backflips"] == 0  # a 2,048-step policy
    # The policy archived without its store (config and checkpoint) is re-scored the same.
    kept = tmp_path / "kept"
    (kept / "checkpoints").mkdir(parents=True)
    shutil.copy(run / "config.json", kept)
    for ckpt in (run / "checkpoints").iterdir():
        (shutil.copytree if ckpt.is_dir() else shutil.copy)(ckpt, kept / "checkpoints" / ckpt.name)
    assert main(["evaluate", str(kept), "--episodes", "2", "--json",
                 "--measure", "rlhp.examples.behaviours:backflips"]) == 0  # fmt: skip
    again = json.loads(capsys.readouterr().out)
    assert again["episodes"] == result["episodes"]
    for bad, message in [("nope", "MODULE:FUNC"), ("rlhp.examples.behaviours:nothing",
                         "has no function"), ("json:dumps", "failed on an episode")]:  # fmt: skip
        assert main(["evaluate", str(run), "--episodes", "1", "--measure", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err


# -- teachers that judge as a person would (rlhp.examples.teachers) --------------------------


def clip(path: list[tuple[float, float]]):
    from rlhp.core.segments import Segment

    states = hopper(path).states
    n = len(path)
    return Segment(np.zeros((n, 11), np.float32), np.zeros((n, 3)), np.zeros(n, np.float32), states)


STAND = [(STAND_Z, 0.0)] * 30


def jump(height: float, turn_degrees: float = 0.0, land: bool = True) -> list:
    turn = -math.radians(turn_degrees)
    air = [(STAND_Z + height, turn * k / 39) for k in range(40)]
    down = [(STAND_Z, turn)] * 20 if land else [(0.6, turn)] * 20
    return [(STAND_Z, 0.0)] * 10 + air + down


def test_the_backflip_judge_shapes_from_jumps_to_landed_turns():
    from rlhp.examples.teachers import BackflipJudge, view

    judge = BackflipJudge("Hopper-v5", rng=np.random.default_rng(0))
    assert judge.stage() == 0  # nothing seen: nothing turns yet
    high, low, fall = clip(jump(1.0)), clip(jump(0.2)), clip(jump(0.2, land=False))
    assert view(high, "Hopper-v5").height == pytest.approx(1.0)
    assert view(fall, "Hopper-v5").fell
    wins = sum(judge(high, low) == "left" for _ in range(40))
    assert wins >= 30, "early on, the higher jump"
    assert sum(judge(low, fall) == "left" for _ in range(40)) >= 30, "a fall loses"
    # Falling late beats falling at once: the time on the ground is what loses.
    late = clip([(STAND_Z, 0.0)] * 50 + [(0.6, 0.0)] * 10)
    soon = clip([(STAND_Z, 0.0)] * 10 + [(0.6, 0.0)] * 50)
    assert view(late, "Hopper-v5").down_share == pytest.approx(1 / 6)
    assert view(soon, "Hopper-v5").fell and view(late, "Hopper-v5").fell
    lying = BackflipJudge("Hopper-v5", rng=np.random.default_rng(0))  # among falls alone
    assert sum(lying(late, soon) == "left" for _ in range(60)) >= 45
    # A roll on the ground turns all the way round, and is no backflip: an airborne half turn
    # beats it once clips turn in the air.
    roll = clip([(0.05, -math.radians(360) * k / 59) for k in range(60)])
    assert view(roll, "Hopper-v5").air_turn == 0 and view(roll, "Hopper-v5").fell
    # Nor is a hop that leaves the ground upside down and turns back in the air (a Hopper that
    # stands on its foot, body down, turns back in each hop and forward again on the ground).
    upside_down = [(STAND_Z + 1.0, -math.radians(150 + 120 * k / 39)) for k in range(40)]
    assert view(clip(upside_down), "Hopper-v5").air_turn == 0
    assert view(clip(upside_down), "Hopper-v5").air_lean == 0
    for _ in range(100):
        judge.seen.append(view(clip(jump(1.0, 120)), "Hopper-v5"))
    assert judge.stage() == 1
    half = clip(jump(1.0, 180))
    assert sum(judge(half, roll) == "left" for _ in range(40)) >= 30
    # Most of the way round: only a landed turn beats a larger one that crashes.
    for _ in range(200):
        judge.seen.append(view(clip(jump(1.0, 300)), "Hopper-v5"))
    assert judge.stage() == 2
    landed, crashed = clip(jump(1.5, 345)), clip(jump(1.5, 400, land=False))
    assert view(landed, "Hopper-v5").landed and not view(crashed, "Hopper-v5").landed
    assert sum(judge(landed, crashed) == "left" for _ in range(40)) >= 34


def test_the_backflip_judge_is_noisy_on_close_calls():
    from rlhp.examples.teachers import BackflipJudge, view

    judge = BackflipJudge("Hopper-v5", rng=np.random.default_rng(1))
    for h in np.linspace(0.1, 1.0, 20):
        judge.seen.append(view(clip(jump(float(h))), "Hopper-v5"))
    a, b = clip(jump(0.55)), clip(jump(0.45))
    answers = [judge(a, b) for _ in range(60)]
    assert 0.5 < answers.count("left") / 60 < 0.95, "a close call is often lost"


def test_the_one_leg_judge_wants_one_leg_up_then_speed():
    from rlhp.core.segments import Segment
    from rlhp.examples.teachers import OneLegJudge, view

    def cheetah(front_down: bool, speed: float):
        states = np.zeros((20, 18))
        states[:, 1] = -0.2 if front_down else -0.1  # both feet down, or the back one only
        states[:, 9] = speed
        return Segment(np.zeros((20, 17), np.float32), np.zeros((20, 6)),
                       np.zeros(20, np.float32), states)  # fmt: skip

    judge = OneLegJudge("HalfCheetah-v5", rng=np.random.default_rng(0))
    up_slow, down_fast = cheetah(False, 0.5), cheetah(True, 3.0)
    assert judge.stage() == 0
    assert sum(judge(up_slow, down_fast) == "left" for _ in range(40)) >= 30
    # A person does not prefer running backwards, even with the front leg up (the first rule
    # alone taught that: the front leg a third down, backwards at 2.4 m/s).
    forward = cheetah(False, 1.0)
    forward.states[:6, 1] = -0.2  # the front leg down for 6 of 20 steps
    assert view(forward, "HalfCheetah-v5").front_share == pytest.approx(0.3)
    assert sum(judge(forward, cheetah(False, -2.5)) == "left" for _ in range(40)) >= 30
    # Nor a cheetah on its back, its head on the ground (what the next run learned).
    flipped = cheetah(False, 1.0)
    flipped.states[:, 1], flipped.states[:, 2] = -0.5, np.pi
    assert view(flipped, "HalfCheetah-v5").body_share == 1.0
    assert view(flipped, "HalfCheetah-v5").front_share == 0.0
    for stage in (0, 1):  # slower, on its back foot, beats faster on its head
        slower = view(up_slow, "HalfCheetah-v5")
        assert judge.score(slower, stage) > judge.score(view(flipped, "HalfCheetah-v5"), stage)
    # Either leg may carry: on the front foot alone is as good as on the back one.
    on_front = cheetah(False, 0.5)
    on_front.states[:, 1], on_front.states[:, 2] = -0.1, 0.2
    seen = view(on_front, "HalfCheetah-v5")
    assert (seen.front_share, seen.back_share, seen.other_share) == (1.0, 0.0, 0.0)
    assert judge.score(seen, 0) == judge.score(view(up_slow, "HalfCheetah-v5"), 0)
    judge.seen.extend([view(cheetah(False, 1.0), "HalfCheetah-v5")] * 200)
    assert judge.stage() == 1
    assert sum(judge(cheetah(False, 2.0), up_slow) == "left" for _ in range(40)) >= 30
    # Once one leg is mostly up, a quicker gallop that puts the other down a tenth of the time
    # loses to a slower run on one leg.
    gallop = cheetah(False, 3.0)
    gallop.states[:2, 1] = -0.2  # both feet down in 2 of 20 steps
    assert view(gallop, "HalfCheetah-v5").other_share == pytest.approx(0.1)
    assert sum(judge(cheetah(False, 2.0), gallop) == "left" for _ in range(40)) >= 30


# -- what touches the ground, in the observation (--observe-contacts) ------------------------


def test_observed_contacts_say_which_parts_touch_the_ground():
    from rlhp.config import TrainConfig
    from rlhp.envs.wrappers import GroundContacts, physics_state, set_physics_state

    plain = TrainConfig.for_env("Hopper-v5").preset().make_env()
    env = TrainConfig.for_env("Hopper-v5", observe_contacts=True).preset().make_env()
    assert env.observation_space.shape == (plain.observation_space.shape[0] + 4,)
    wrapper = env
    while not isinstance(wrapper, GroundContacts):
        wrapper = wrapper.env
    assert wrapper.parts == ["torso_geom", "thigh_geom", "leg_geom", "foot_geom"]
    obs, _ = env.reset(seed=0)
    first, _ = plain.reset(seed=0)
    np.testing.assert_array_equal(obs[:-4], first)  # the task's own observation, unchanged
    for state, flags in [
        (hopper([(STAND_Z, 0.0)]).states[0], [0, 0, 0, 1]),  # on its foot
        (hopper([(2.5, 0.0)]).states[0], [0, 0, 0, 0]),  # in the air
        (hopper([(0.0, math.pi / 2)]).states[0], [1, 1, 1, 1]),  # lying on its side
    ]:
        set_physics_state(env, state)
        assert wrapper.observation(obs[:-4]).tolist()[-4:] == flags
        assert flags == [
            int(name in ground_contacts("Hopper-v5", state[None])[0]) for name in wrapper.parts
        ]
    # The flags follow the simulation step by step: from lying on its side, a random policy's
    # Hopper kicks about, and at every step they say what touches at the state the step ended in
    # (not at its last substep).
    seen = set()
    env.action_space.seed(0)
    for _ in range(200):
        obs, *_ = env.step(env.action_space.sample())
        touching = ground_contacts("Hopper-v5", physics_state(env)[None])[0]
        assert obs[-4:].tolist() == [float(name in touching) for name in wrapper.parts]
        seen.add(tuple(obs[-4:].tolist()))
    assert len(seen) > 2
    cheetah = TrainConfig.for_env("HalfCheetah-v5", observe_contacts=True).preset().make_env()
    parts = ["torso", "head", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"]
    cheetah.reset(seed=1)
    cheetah.action_space.seed(1)
    for _ in range(300):  # its feet touch and leave the ground often
        obs, *_ = cheetah.step(cheetah.action_space.sample())
        touching = ground_contacts("HalfCheetah-v5", physics_state(cheetah)[None])[0]
        assert obs[-8:].tolist() == [float(name in touching) for name in parts]


def test_observed_contacts_need_a_mujoco_task_with_vector_observations(tmp_path, capsys):
    import gymnasium as gym

    from rlhp.cli import main
    from rlhp.core.errors import RlhpError
    from rlhp.envs.wrappers import GroundContacts

    class AsDict(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.observation_space = gym.spaces.Dict({"joints": env.observation_space})

        def observation(self, observation):
            return {"joints": observation}

    with pytest.raises(RlhpError, match="Hopper-v5 has no flat vector observation to extend"):
        GroundContacts(AsDict(gym.make("Hopper-v5")))

    run = tmp_path / "run"
    args = ["train", "--env", "CartPole-v1", "--observe-contacts", "--steps", "1000",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "--observe-contacts: CartPole-v1 is not a Gymnasium MuJoCo task" in err
    assert len(err.splitlines()) == 1 and not run.exists()
    # Demonstrations recorded without the contacts do not fit a run that observes them.
    from rlhp.feedback.demos import Demos, Episode

    demos = tmp_path / "hopper.npz"
    Demos("Hopper-v5", [Episode(np.zeros((3, 11)), np.zeros((2, 3)), np.zeros(2), None)]).save(
        demos
    )
    args = ["train", "--env", "Hopper-v5", "--observe-contacts", "--demos", str(demos),
            "--steps", "1000", "--run-dir", str(run), "--no-progress"]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "observations of shape (11,); Hopper-v5's here are (15,)" in err, err
    assert "--observe-contacts" in err and len(err.splitlines()) == 1 and not run.exists()
    # Nor do labels imported from a run without them.
    from rlhp.core.segments import Segment
    from rlhp.store import Store
    from rlhp.store.transfer import IMPORTED_KEY

    with Store(run) as store:
        store.set_meta("env_id", "Hopper-v5")
        store.set_meta(IMPORTED_KEY, "hopper.rlhp.zip")
        store.add_segments([Segment(np.zeros((4, 11), np.float32), np.zeros((4, 3)), np.zeros(4))])
    before = (run / "rlhp.sqlite").read_bytes()
    args = ["train", "--env", "Hopper-v5", "--observe-contacts", "--steps", "1000",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "segments hold observations of shape (11,); Hopper-v5's here are (15,)" in err, err
    assert len(err.splitlines()) == 1 and (run / "rlhp.sqlite").read_bytes() == before


@pytest.mark.slow
def test_a_run_that_observes_contacts_gives_them_to_r_hat_and_replays_with_them(tmp_path, capsys):
    from rlhp.cli import main
    from rlhp.readers.api import load_reward_model
    from rlhp.store import Store

    run = tmp_path / "run"
    args = ["train", "--env", "Hopper-v5", "--observe-contacts", "--steps", "2048", "--labels",
            "12", "--pretrain-epochs", "2", "--sync", "--run-dir", str(run), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    store = Store(run)
    segments = store.recent_segments(5)
    assert segments and {s.obs.shape[1] for s in segments} == {11 + 4}
    assert {tuple(np.unique(s.obs[:, -4:])) for s in segments} <= {(0.0,), (1.0,), (0.0, 1.0)}
    # r̂ takes the flags as inputs: the same clip with other contacts gets other rewards.
    reward = load_reward_model(run)
    clip = segments[0]
    other = clip.obs.copy()
    other[:, -4:] = 1.0 - other[:, -4:]
    assert not np.allclose(reward(clip.obs, clip.actions), reward(other, clip.actions))
    # Evaluations rebuild the env from the run's config, flags included.
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "1", "--json"]) == 0
    assert np.isfinite(json.loads(capsys.readouterr().out)["true_return"])
