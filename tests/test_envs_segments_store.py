import numpy as np
import pytest

from rlhp.core.errors import RlhpError
from rlhp.core.judgements import Judgement
from rlhp.core.segments import Segment, SegmentCutter
from rlhp.envs.presets import PRESETS, get_preset
from rlhp.envs.wrappers import physics_state, set_physics_state
from rlhp.store import (
    SCHEMA_VERSION,
    AlreadyAnswered,
    InvalidJudgement,
    LabelRejected,
    NotLeased,
    Store,
    UnknownQuery,
)


@pytest.mark.parametrize("env_id", ["Hopper-v5", "InvertedPendulum-v5", "CartPole-v1"])
def test_fixed_horizon_never_ends_early(env_id):
    preset = PRESETS[env_id]
    env = preset.make_env()
    env.reset(seed=0)
    terminated_inside = False
    for t in range(1, preset.horizon + 1):
        # Random actions make the Hopper fall and the poles tip over early in the episode.
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated
        # Hopper's own "unhealthy" end is switched off in the preset; it shows in its reward.
        terminated_inside |= bool(info.get("task_terminated")) or info.get("reward_survive") == 0
        assert truncated == (t == preset.horizon)
    assert terminated_inside, "the task should have hit its own termination under random actions"


def test_hopper_true_reward_has_no_control_cost_and_no_alive_bonus_when_fallen():
    env = PRESETS["Hopper-v5"].make_env()
    env.reset(seed=0)
    rewards = [env.step(env.action_space.sample())[4] for _ in range(400)]
    ctrl = [info["reward_ctrl"] for info in rewards]
    assert max(abs(c) for c in ctrl) == 0.0
    survive = [info["reward_survive"] for info in rewards]
    assert survive[0] == 1.0 and survive[-1] == 0.0


def test_action_penalty_is_added_back():
    env = PRESETS["Pendulum-v1"].make_env()
    env.reset(seed=0)
    _, r, *_, info = env.step(np.array([2.0], dtype=np.float32))
    assert info["true_reward"] == pytest.approx(r)
    # Pendulum-v1's own reward charges 0.001·u² = 0.004 more than the true reward here.
    unwrapped = PRESETS["Pendulum-v1"].make_env()
    unwrapped.reset(seed=0)
    import gymnasium as gym

    raw = gym.make("Pendulum-v1")
    raw.reset(seed=0)
    _, r_raw, *_ = raw.step(np.array([2.0], dtype=np.float32))
    assert r - r_raw == pytest.approx(0.004, abs=1e-6)


def test_render_state_round_trips_the_simulator():
    env = PRESETS["HalfCheetah-v5"].make_env()
    env.reset(seed=0)
    env.step(env.action_space.sample())
    state = physics_state(env)
    obs_a, *_ = env.step(np.zeros(6, dtype=np.float32))
    for _ in range(5):
        env.step(env.action_space.sample())
    set_physics_state(env, state)
    obs_b, *_ = env.step(np.zeros(6, dtype=np.float32))
    np.testing.assert_allclose(obs_a, obs_b, atol=1e-8)


def test_segment_lengths_follow_the_paper():
    for preset in PRESETS.values():
        assert 15 <= preset.segment_steps <= 60 or preset.env_id == "Reacher-v5"
        assert preset.segment_steps <= preset.horizon
    assert PRESETS["HalfCheetah-v5"].segment_steps == 30  # 1.5 s at dt = 0.05


def test_unknown_env_is_a_clear_error():
    with pytest.raises(RlhpError, match="unknown environment 'Nope-v0'"):
        get_preset("Nope-v0")


def test_generic_preset_from_spaces():
    p = get_preset("Acrobot-v1")
    assert p.horizon == 500 and 1 <= p.segment_steps <= p.horizon


def test_cutter_never_crosses_an_episode_boundary_and_copies():
    cutter = SegmentCutter(n_envs=2, length=3)
    obs = np.zeros((2, 4), dtype=np.float32)
    got = []
    for t in range(7):
        obs[:] = t
        dones = np.array([t == 1, False])
        got += cutter.add(obs, np.zeros((2, 1)), np.ones(2), dones, env_step=2 * t)
    # env 0 ended its episode at t=1: its first two steps are dropped, then [2,3,4], then 5,6 pending
    # env 1: [0,1,2], [3,4,5]
    starts = sorted(int(s.obs[0, 0]) for s in got)
    assert starts == [0, 2, 3]
    obs[:] = -1
    assert all((s.obs >= 0).all() for s in got)  # segments own their arrays


def _segment(value=0.0, length=4):
    return Segment(
        obs=np.full((length, 3), value, dtype=np.float32),
        actions=np.zeros((length, 2), dtype=np.float32),
        true_rewards=np.full(length, value, dtype=np.float32),
        states=np.zeros((length, 5)),
    )


def test_store_survives_a_reopen(tmp_path):
    store = Store(tmp_path)
    ids = store.add_segments([_segment(1.0), _segment(2.0)])
    (q,) = store.add_queries([(ids[0], ids[1])], [0.5], "disagreement", env_step=10)
    store.add_label(q, Judgement.from_answer("right"), "alice")
    store.set_meta("env_id", "HalfCheetah-v5")
    store.close()

    again = Store(tmp_path, create=False)
    assert again.schema_version == SCHEMA_VERSION
    assert again.get_meta("env_id") == "HalfCheetah-v5"
    (label,) = again.labels()
    assert (label.judgement.answer, label.labeller, label.left_id, label.right_id) == (
        "right",
        "alice",
        *ids,
    )
    assert label.segment_ids == tuple(ids) and again.get_query(q).segment_ids == tuple(ids)
    left, right = again.get_segments([label.left_id, label.right_id])
    assert left.true_return == pytest.approx(4.0) and right.true_return == pytest.approx(8.0)
    assert again.get_query(q).status == "answered"


def test_store_refuses_a_newer_schema(tmp_path):
    store = Store(tmp_path)
    store.set_meta("schema_version", SCHEMA_VERSION + 1)
    store.close()
    with pytest.raises(RlhpError, match="newer"):
        Store(tmp_path)


def test_labels_are_validated(tmp_path):
    store = Store(tmp_path)
    ids = store.add_segments([_segment(), _segment()])
    (q,) = store.add_queries([(ids[0], ids[1])], None, "random", 0)
    left, right = Judgement.from_answer("left"), Judgement.from_answer("right")
    with pytest.raises(UnknownQuery, match="unknown query 999"):
        store.add_label(999, left, "a")
    with pytest.raises(InvalidJudgement, match="shows 2 segments"):
        store.add_label(q, Judgement.ranking([[0], [1], [2]], n=3), "a")
    with pytest.raises(TypeError, match="from_answer"):
        store.add_label(q, "left", "a")  # type: ignore[arg-type]
    with pytest.raises(NotLeased):
        store.add_label(q, left, "a", require_lease=True)
    first = store.add_label(q, left, "a")
    assert store.add_label(q, left, "a").id == first.id  # the same answer twice is harmless
    with pytest.raises(AlreadyAnswered, match="already answered 'left' by a"):
        store.add_label(q, right, "a")
    with pytest.raises(AlreadyAnswered, match="is already answered"):
        store.add_label(q, right, "b")
    assert store.count_labels() == 1
    for kind in (UnknownQuery, InvalidJudgement, AlreadyAnswered, NotLeased):
        assert issubclass(kind, LabelRejected) and issubclass(kind, RlhpError)
        assert not hasattr(kind("x"), "status")  # the store speaks in domain errors, not HTTP


def test_queries_over_more_segments_keep_their_order_and_rankings(tmp_path):
    store = Store(tmp_path)
    ids = store.add_segments([_segment(float(i)) for i in range(5)])
    four = [ids[3], ids[0], ids[4], ids[1]]
    pair, ranked = store.add_queries([ids[:2], four], [0.1, 0.2], "random", 7, answers_wanted=2)
    assert store.get_query(ranked).segment_ids == tuple(four)
    with pytest.raises(ValueError, match="two-clip"):
        _ = store.get_query(ranked).left_id
    with pytest.raises(ValueError, match="at least 2"):
        store.add_queries([[ids[0]]], None, "random", 0)
    ranking = Judgement.ranking([[2], [0, 3], [1]], n=4)
    store.add_label(ranked, ranking, "ann")
    assert (
        store.add_label(ranked, Judgement.ranking([[2], [3, 0], [1]], n=4), "ann").judgement
        == ranking
    )
    store.add_label(pair, Judgement.cannot_tell(), "ann")
    store.close()
    again = Store(tmp_path, create=False)
    labels = again.labels()
    assert [(b.query_id, b.segment_ids, b.judgement) for b in labels] == [
        (ranked, tuple(four), ranking),
        (pair, tuple(ids[:2]), Judgement.cannot_tell()),
    ]
    assert [b.query_id for b in again.labels(after_id=labels[0].id)] == [pair]
    assert [q.id for q in again.pending_queries()] == [pair, ranked]  # each wants 2 answers
    # Each wants two answers and has ann's: one more labeller each, the oldest first, of any size.
    assert again.lease_query("bob", 60, exclude=[pair]).id == ranked
    assert again.lease_query("cat", 60).id == pair
    assert again.lease_query("dan", 60) is None


def test_prune_keeps_recent_and_queried_segments(tmp_path):
    store = Store(tmp_path)
    ids = store.add_segments([_segment(float(i)) for i in range(10)])
    store.add_queries([(ids[0], ids[1]), (ids[2], ids[5], ids[3])], None, "random", 0)
    assert store.prune_segments(keep_recent=3) == 2  # ids[4] and ids[6]
    kept = {s.id for s in store.recent_segments(100)}
    assert kept == {ids[0], ids[1], ids[2], ids[3], ids[5], *ids[-3:]}


def test_mujoco_deprecation_warning_is_shown_once_per_process_and_others_pass():
    import subprocess
    import sys

    code = (
        "from rlhp.envs.presets import get_preset\n"
        "from rlhp.envs.wrappers import _mujoco_warning\n"
        "for _ in range(3): get_preset('HalfCheetah-v5').make_env().close()\n"
        "get_preset('Hopper-v5').make_env().close()\n"
        "_mujoco_warning('some other warning')\n"
    )
    err = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stderr  # fmt: skip
    assert err.count("'settotalmass' is deprecated") == 1
    assert "WARNING: some other warning" in err
