import numpy as np
import pytest

from rlhp.errors import RlhpError
from rlhp.segments import Segment
from rlhp.teachers import CallableTeacher, SimulatedTeacher, TeacherError, make_teacher


def seg(rewards):
    r = np.asarray(rewards, dtype=np.float32)
    return Segment(np.zeros((len(r), 1), np.float32), np.zeros((len(r), 1), np.float32), r)


def test_oracle_prefers_the_higher_true_return():
    t = make_teacher("oracle", np.random.default_rng(0))
    assert t.judge(seg([1, 1]), seg([0, 1])) == "left"
    assert t.judge(seg([0, 0]), seg([0, 1])) == "right"
    assert t.judge(seg([1, 0]), seg([0, 1])) == "equal"


def test_myopic_teacher_weighs_the_end_of_the_segment():
    t = make_teacher("myopic", np.random.default_rng(0))
    # Same total, but the right segment earns its reward later, which a myopic teacher favours.
    assert t.judge(seg([5, 0, 0, 0]), seg([0, 0, 0, 5])) == "right"


def test_mistake_teacher_flips_about_a_tenth():
    t = make_teacher("mistake", np.random.default_rng(0))
    answers = [t.judge(seg([1.0]), seg([0.0])) for _ in range(2000)]
    assert 0.07 < answers.count("right") / 2000 < 0.13


def test_stochastic_teacher_follows_bradley_terry():
    t = SimulatedTeacher(name="stoc", beta=1.0, rng=np.random.default_rng(0))
    answers = [t.judge(seg([1.0]), seg([0.0])) for _ in range(4000)]
    assert answers.count("left") / 4000 == pytest.approx(1 / (1 + np.exp(-1.0)), abs=0.03)


def test_skip_and_equal_thresholds():
    skip = make_teacher("skip", np.random.default_rng(0))
    for _ in range(20):
        skip.judge(seg([10.0]), seg([9.0]))  # typical returns are ~10
    assert skip.judge(seg([0.1]), seg([0.2])) == "incomparable"
    equal = make_teacher("equal", np.random.default_rng(0))
    for _ in range(20):
        equal.judge(seg([10.0]), seg([0.0]))
    assert equal.judge(seg([5.0]), seg([5.2])) == "equal"
    assert equal.judge(seg([5.0]), seg([9.0])) == "right"


def test_callable_teacher_answers_and_reports_errors():
    t = CallableTeacher(lambda a, b: float(a.obs.sum() - b.obs.sum()) - 1.0, "python:x:f")
    assert t.judge(seg([0]), seg([0])) == "right"

    def broken(a, b):
        raise ZeroDivisionError("boom")

    with pytest.raises(TeacherError, match="raised ZeroDivisionError: boom"):
        CallableTeacher(broken, "python:m:broken").judge(seg([0]), seg([0]))


def test_bad_teacher_specs():
    with pytest.raises(RlhpError, match="cannot import"):
        make_teacher("python:no_such_module_xyz:f", np.random.default_rng(0))
    with pytest.raises(RlhpError, match="has no function"):
        make_teacher("python:math:no_such_function", np.random.default_rng(0))
