"""Each bad input gets a one-line error, a non-zero exit, and leaves run directories alone."""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from rlhp.store import SCHEMA_VERSION, Store


def rlhp(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "rlhp.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def digest(run_dir: Path) -> dict[str, str]:
    return {
        str(p.relative_to(run_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(run_dir.rglob("*"))
        if p.is_file()
    }


def assert_one_line_error(proc, pattern):
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("rlhp: error:")]
    assert len(lines) == 1, proc.stderr
    assert pattern in lines[0]
    assert "Traceback" not in proc.stderr


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("runs") / "pendulum"
    proc = rlhp(
        "train",
        "--env",
        "Pendulum-v1",
        "--steps",
        "2000",
        "--labels",
        "20",
        "--run-dir",
        str(run_dir),
        "--sync",
        "--no-progress",
        "--eval-every",
        "1000",
    )
    assert proc.returncode == 0, proc.stderr
    return run_dir


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env", "NoSuchEnv-v0"], "unknown environment 'NoSuchEnv-v0'"),
        (["--env", "Pendulum-v1", "--steps", "0"], "--steps must be positive"),
        (["--env", "Pendulum-v1", "--steps", "-5"], "--steps must be positive"),
        (["--env", "Pendulum-v1", "--labels", "0"], "--labels must be positive"),
        (["--env", "CartPole-v1", "--algo", "sac"], "sac cannot act in the Discrete action space"),
        (["--env", "Pendulum-v1", "--algo", "dqn9"], "unknown --algo"),
        (["--env", "Pendulum-v1", "--teacher", "wizard"], "unknown --teacher"),
        (
            ["--env", "Pendulum-v1", "--teacher", "python:nope_mod:f"],
            "cannot import teacher module",
        ),
        (["--env", "Pendulum-v1", "--ablation", "everything"], "unknown --ablation"),
    ],
)
@pytest.mark.slow
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, message):
    run_dir = tmp_path / "run"
    proc = rlhp("train", *args, "--run-dir", str(run_dir), "--no-progress")
    assert_one_line_error(proc, message)
    assert not run_dir.exists()


@pytest.mark.slow
def test_existing_run_is_not_overwritten(finished_run):
    before = digest(finished_run)
    proc = rlhp("train", "--env", "Pendulum-v1", "--run-dir", str(finished_run), "--no-progress")
    assert_one_line_error(proc, "already holds a run")
    assert digest(finished_run) == before


@pytest.mark.slow
def test_resume_from_another_env_is_refused(finished_run):
    before = digest(finished_run)
    proc = rlhp("train", "--env", "HalfCheetah-v5", "--resume", "--run-dir", str(finished_run))
    assert_one_line_error(proc, "is a run on Pendulum-v1, not HalfCheetah-v5")
    assert digest(finished_run) == before


@pytest.mark.slow
def test_resume_of_a_newer_schema_is_refused(finished_run, tmp_path):
    import shutil

    copy = tmp_path / "newer"
    shutil.copytree(finished_run, copy)
    store = Store(copy)
    store.set_meta("schema_version", SCHEMA_VERSION + 1)
    store.close()
    before = digest(copy)
    proc = rlhp("train", "--env", "Pendulum-v1", "--resume", "--run-dir", str(copy))
    assert_one_line_error(proc, "newer than this rlhp understands")
    assert digest(copy) == before


@pytest.mark.slow
def test_resume_of_a_missing_run_is_refused(tmp_path):
    proc = rlhp("train", "--env", "Pendulum-v1", "--resume", "--run-dir", str(tmp_path / "nothing"))
    assert_one_line_error(proc, "not an rlhp run directory")


@pytest.mark.slow
def test_teacher_callable_that_raises(tmp_path):
    (tmp_path / "my_teacher.py").write_text(
        "def judge(left, right):\n    raise RuntimeError('the teacher fell asleep')\n"
    )
    run_dir = tmp_path / "run"
    proc = rlhp(
        "train",
        "--env",
        "Pendulum-v1",
        "--steps",
        "2000",
        "--labels",
        "10",
        "--teacher",
        f"python:{tmp_path / 'my_teacher.py'}:judge",
        "--run-dir",
        str(run_dir),
        "--sync",
        "--no-progress",
    )
    assert_one_line_error(proc, "raised RuntimeError: the teacher fell asleep")
    # The store the run had opened is intact and readable; no summary pretends it finished.
    assert not (run_dir / "summary.json").exists()
    Store(run_dir, create=False).close()


def test_summary_has_the_contract_fields(finished_run):
    summary = json.loads((finished_run / "summary.json").read_text())
    for key in [
        "env",
        "algo",
        "reward",
        "env_steps",
        "labels_used",
        "true_return",
        "random_return",
        "wall_seconds",
        "env_steps_per_second",
        "reward_val_accuracy",
        "reward_true_correlation",
    ]:
        assert key in summary
    assert summary["env_steps"] <= 2000 and summary["labels_used"] <= 20
    # Where it ran, since a seed's run is the same only on one machine and software stack.
    import torch

    machine = summary["machine"]
    assert machine["torch"] == torch.__version__ and machine["cpu"]
    assert machine["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
