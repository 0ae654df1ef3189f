import math

import numpy as np
import pytest

from rlhp.core.errors import RlhpError
from rlhp.core.judgements import Judgement
from rlhp.core.segments import Segment
from rlhp.feedback.teachers import CallableTeacher, SimulatedTeacher, TeacherError, make_teacher


def seg(rewards):
    r = np.asarray(rewards, dtype=np.float32)
    return Segment(np.zeros((len(r), 1), np.float32), np.zeros((len(r), 1), np.float32), r)


def answer(teacher, left, right):
    """The two-clip name of a teacher's judgement of ``left`` and ``right``."""
    judgement = teacher.judge([left, right])
    assert isinstance(judgement, Judgement) and judgement.n == 2
    return judgement.answer


def test_oracle_prefers_the_higher_true_return():
    t = make_teacher("oracle", np.random.default_rng(0))
    assert answer(t, seg([1, 1]), seg([0, 1])) == "left"
    assert answer(t, seg([0, 0]), seg([0, 1])) == "right"
    assert answer(t, seg([1, 0]), seg([0, 1])) == "equal"


def test_myopic_teacher_weighs_the_end_of_the_segment():
    t = make_teacher("myopic", np.random.default_rng(0))
    # Same total, but the right segment earns its reward later, which a myopic teacher favours.
    assert answer(t, seg([5, 0, 0, 0]), seg([0, 0, 0, 5])) == "right"


def test_mistake_teacher_flips_about_a_tenth():
    t = make_teacher("mistake", np.random.default_rng(0))
    answers = [answer(t, seg([1.0]), seg([0.0])) for _ in range(2000)]
    assert 0.07 < answers.count("right") / 2000 < 0.13


def test_stochastic_teacher_follows_bradley_terry():
    t = SimulatedTeacher(name="stoc", beta=1.0, rng=np.random.default_rng(0))
    answers = [answer(t, seg([1.0]), seg([0.0])) for _ in range(4000)]
    assert answers.count("left") / 4000 == pytest.approx(1 / (1 + np.exp(-1.0)), abs=0.03)


def test_noisy_two_clip_answers_draw_the_generator_as_before():
    # One draw for Bradley-Terry and one for the mistake, in that order (what a seeded run's
    # labels depend on): a teacher and a hand-written reference on the same seed must agree.
    teacher = SimulatedTeacher(name="noisy", beta=0.5, eps=0.2, rng=np.random.default_rng(7))
    reference = np.random.default_rng(7)
    rewards = np.random.default_rng(1).normal(size=(300, 2, 3))
    for left, right in rewards:
        r1, r2 = (x.astype(np.float32).astype(np.float64).sum() for x in (left, right))
        z = 0.5 * (r1 - r2)
        expected = "left" if reference.random() < 1 / (1 + math.exp(-z)) else "right"
        if reference.random() < 0.2:
            expected = "right" if expected == "left" else "left"
        assert answer(teacher, seg(left), seg(right)) == expected
    assert teacher.rng.random() == reference.random()


def test_oracle_ranks_more_segments_by_true_return_with_ties_in_one_tier():
    t = make_teacher("oracle", np.random.default_rng(0))
    judgement = t.judge([seg([1.0]), seg([3.0]), seg([-2.0]), seg([1.0])])
    assert judgement == Judgement.ranking([[1], [0, 3], [2]], n=4)
    assert judgement.answer is None
    myopic = make_teacher("myopic", np.random.default_rng(0))
    assert myopic.judge([seg([5, 0]), seg([0, 5]), seg([0, 0])]).tiers == ((1,), (0,), (2,))


def test_scripts_that_cannot_rank_more_segments_say_so():
    three = [seg([0.0]), seg([1.0]), seg([2.0])]
    for name in ("stoc", "mistake", "skip", "equal"):  # the noisy ones rank (test_ranking.py)
        assert make_teacher(name, np.random.default_rng(0)).judge(three).n == 3
    with pytest.raises(TeacherError, match="judges pairs; this query shows 3 segments"):
        CallableTeacher(lambda a, b: 1.0, "python:m:f").judge(three)
    with pytest.raises(ValueError, match="at least 2"):
        make_teacher("oracle", np.random.default_rng(0)).judge([seg([0.0])])


def test_skip_and_equal_thresholds():
    skip = make_teacher("skip", np.random.default_rng(0))
    for _ in range(20):
        answer(skip, seg([10.0]), seg([9.0]))  # typical returns are ~10
    assert answer(skip, seg([0.1]), seg([0.2])) == "incomparable"
    equal = make_teacher("equal", np.random.default_rng(0))
    for _ in range(20):
        answer(equal, seg([10.0]), seg([0.0]))
    assert answer(equal, seg([5.0]), seg([5.2])) == "equal"
    assert answer(equal, seg([5.0]), seg([9.0])) == "right"


def test_callable_teacher_answers_and_reports_errors():
    t = CallableTeacher(lambda a, b: float(a.obs.sum() - b.obs.sum()) - 1.0, "python:x:f")
    assert answer(t, seg([0]), seg([0])) == "right"
    # The user's function keeps its interface: fn(left, right) -> name, number or None.
    seen = []
    for returned, expected in [
        ("left", "left"), ("equal", "equal"), ("incomparable", "incomparable"),
        (2, "left"), (-0.5, "right"), (0.0, "equal"), (np.float32(3), "left"), (None, "incomparable"),
    ]:  # fmt: skip
        fn = CallableTeacher(lambda a, b, r=returned: seen.append((a, b)) or r, "python:x:g")
        left, right = seg([1.0]), seg([2.0])
        assert answer(fn, left, right) == expected
        # Left is given as left (the function gets copies, so compare what they hold).
        assert seen[-1][0].true_rewards[0] == 1.0 and seen[-1][1].true_rewards[0] == 2.0
    with pytest.raises(TeacherError, match="returned 'sideways'"):
        answer(CallableTeacher(lambda a, b: "sideways", "python:x:h"), seg([0]), seg([0]))

    def broken(a, b):
        raise ZeroDivisionError("boom")

    with pytest.raises(TeacherError, match="raised ZeroDivisionError: boom"):
        answer(CallableTeacher(broken, "python:m:broken"), seg([0]), seg([0]))


def test_bad_teacher_specs():
    with pytest.raises(RlhpError, match="cannot import"):
        make_teacher("python:no_such_module_xyz:f", np.random.default_rng(0))
    with pytest.raises(RlhpError, match="has no function"):
        make_teacher("python:math:no_such_function", np.random.default_rng(0))


def test_a_function_that_changes_its_segments_changes_no_stored_one(tmp_path):
    """The function gets copies: one that writes into the arrays it is given leaves the
    store's segments (kept in this process and shown again) as they were."""
    from rlhp.store import Store

    def vandal(a, b):
        a.obs[:] = 7.0
        b.true_rewards[:] = -1.0
        return "left"

    with Store(tmp_path) as store:
        ids = store.add_segments([seg([1.0, 2.0]), seg([3.0, 4.0])])
        left, right = store.get_segments(ids)
        before = (left.obs.copy(), right.true_rewards.copy())
        assert answer(CallableTeacher(vandal, "python:x:vandal"), left, right) == "left"
        again = store.get_segments(ids)
        np.testing.assert_array_equal(again[0].obs, before[0])
        np.testing.assert_array_equal(again[1].true_rewards, before[1])


@pytest.mark.slow
def test_a_teacher_file_is_kept_by_its_absolute_path_and_named_on_resume(tmp_path):
    """A run started with python:teacher.py:judge from one directory resumes from another
    (before, the relative path was looked for in the new directory), saying which code it runs."""
    import json
    import os
    import subprocess
    import sys

    here, elsewhere = tmp_path / "here", tmp_path / "elsewhere"
    here.mkdir()
    elsewhere.mkdir()
    (here / "teacher.py").write_text(
        "def judge(left, right):\n    return float(left.true_rewards.sum() - right.true_rewards.sum())\n"
    )
    run = tmp_path / "run"
    train = [sys.executable, "-m", "rlhp.cli", "train", "--env", "Pendulum-v1", "--steps", "1200",
             "--labels", "8", "--sync", "--no-progress", "--eval-every", "100000",
             "--teacher", "python:teacher.py:judge", "--run-dir", str(run)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    first = subprocess.run(train, cwd=here, capture_output=True, text=True, timeout=300, env=env)
    assert first.returncode == 0, first.stderr[-2000:]
    saved = json.loads((run / "config.json").read_text())["teacher"]
    assert saved == f"python:{here / 'teacher.py'}:judge"
    again = subprocess.run([*train, "--resume"], cwd=elsewhere, capture_output=True, text=True,
                           timeout=300, env=env)  # fmt: skip
    assert again.returncode == 0, again.stderr[-2000:]
    assert f"resuming with the run's teacher {saved}" in again.stderr
