"""What real machines do to a run: SIGTERM, two writers, torn checkpoints, NaNs, full disks,
hung workers and teachers, logs instead of terminals (issue 14)."""

from __future__ import annotations

import io
import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import psutil
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from rlhp.core.errors import RlhpError
from rlhp.core.segments import Segment
from rlhp.envs.presets import get_preset
from rlhp.envs.reward_wrapper import LearnedRewardVecEnv
from rlhp.feedback.asking import Asker
from rlhp.feedback.queries import QueryMaker
from rlhp.feedback.schedule import LabelSchedule
from rlhp.feedback.selection import make_selector
from rlhp.feedback.teachers import CallableTeacher, TeacherError, make_teacher
from rlhp.loop import checkpoints as ckpt_module
from rlhp.loop.checkpoints import Checkpoints, RunState
from rlhp.loop.progress_bar import ProgressBar
from rlhp.reward import make_reward_model
from rlhp.reward.config import RewardFitConfig
from rlhp.reward.fitting import RewardFitter
from rlhp.store import Store
from rlhp.store.notices import Notices
from rlhp.store.rundir import RunDir
from test_crash_safety import assert_all_gone, family, wait_for_workers

DATA = Path(__file__).parent / "data"
STEPS, LABELS = 6_000, 30
TRAIN = [
    "train", "--env", "Pendulum-v1", "--steps", str(STEPS), "--labels", str(LABELS),
    "--checkpoint-every", "2000", "--eval-every", "3000", "--no-progress",
]  # fmt: skip


def start(run_dir: Path, *extra: str, env: dict[str, str] | None = None, stderr=subprocess.PIPE):
    return subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", *TRAIN, "--run-dir", str(run_dir), *extra],
        stdout=subprocess.PIPE,
        stderr=stderr,
        text=True,
        env={**os.environ, **(env or {})},
    )


def resume(run_dir: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rlhp.cli", *TRAIN, "--run-dir", str(run_dir), "--resume"],
        capture_output=True,
        text=True,
        timeout=600,
    )


# -- SIGTERM ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_sigterm_checkpoints_stops_the_workers_and_exits_143_then_resumes(tmp_path):
    run_dir = tmp_path / "run"
    proc = start(run_dir)
    workers = wait_for_workers(proc)
    time.sleep(6.0)
    signalled = time.time()
    proc.send_signal(signal.SIGTERM)  # to the main process only, as `docker stop` does
    _, err = proc.communicate(timeout=60)
    assert time.time() - signalled < 60
    assert proc.returncode == 143, err[-2000:]
    assert "terminated by SIGTERM" in err.splitlines()[-1]
    assert_all_gone(workers)
    latest = Checkpoints(RunDir(run_dir)).latest()
    assert latest is not None and (latest / "state.json").stat().st_mtime >= signalled
    steps_at_term = Checkpoints(RunDir(run_dir)).state(latest).env_steps

    done = resume(run_dir)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"resuming from checkpoint {latest.name}" in done.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert steps_at_term <= summary["env_steps"] <= STEPS


# -- one writer per run directory ---------------------------------------------------------------


@pytest.mark.slow
def test_a_second_writer_on_a_run_directory_is_refused_with_the_holder(tmp_path):
    run_dir = tmp_path / "run"
    first = start(run_dir)
    workers = wait_for_workers(first)
    try:
        second = resume(run_dir)
        assert second.returncode == 2
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1, second.stderr
        assert lines[0].startswith("rlhp: error:") and "in use" in lines[0]
        assert f"pid {first.pid}" in lines[0] and f"host {os.uname().nodename}" in lines[0]
        assert first.poll() is None  # the first one goes on untouched
    finally:
        everyone = family(first)
        for p in everyone:
            p.send_signal(signal.SIGKILL)
        first.wait(30)
        assert_all_gone(everyone + workers)
    # The kernel dropped the dead holder's lock: the run resumes.
    lock = RunDir(run_dir)
    from rlhp.store.rundir import RunLock

    with RunLock(lock):
        pass


# -- durable checkpoints --------------------------------------------------------------------


@pytest.fixture(scope="module")
def agent():
    env = DummyVecEnv([lambda: gym.make("Pendulum-v1")])
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu")
    yield model, env
    env.close()


def save_at(checkpoints: Checkpoints, agent, steps: int) -> Path:
    model, env = agent
    return checkpoints.save(RunState(env_steps=steps), model, env, None)


def test_checkpoints_keep_the_last_two_and_leave_nothing_half_written(tmp_path, agent):
    checkpoints = Checkpoints(RunDir(tmp_path))
    for steps in (100, 200, 300):
        save_at(checkpoints, agent, steps)
    names = sorted(p.name for p in checkpoints.root.iterdir())
    assert names == ["LATEST", "step-0000000200", "step-0000000300"]
    assert (checkpoints.root / "LATEST").read_text() == "step-0000000300"


@pytest.mark.parametrize("damage", ["truncate agent.pt", "delete state.json"])
def test_resume_falls_back_to_the_previous_checkpoint_and_says_so(tmp_path, agent, capsys, damage):
    checkpoints = Checkpoints(RunDir(tmp_path))
    save_at(checkpoints, agent, 100)
    newest = save_at(checkpoints, agent, 200)
    if damage == "truncate agent.pt":
        policy = newest / "agent.pt"
        policy.write_bytes(policy.read_bytes()[: policy.stat().st_size // 2])
    else:
        (newest / "state.json").unlink()
    capsys.readouterr()
    found = checkpoints.latest()
    err = capsys.readouterr().err
    assert found == tmp_path / "checkpoints" / "step-0000000100"
    assert "checkpoint step-0000000200 is unreadable" in err
    assert "resuming from checkpoint step-0000000100" in err
    assert checkpoints.state(found).env_steps == 100


def test_after_a_fallback_the_good_checkpoint_is_kept_not_the_unreadable_one(tmp_path, agent):
    """Resumed from the older of two checkpoints because the newest did not read back, the next
    save keeps the newest two that read back: the one resumed from stays, the unreadable one
    goes."""
    checkpoints = Checkpoints(RunDir(tmp_path))
    save_at(checkpoints, agent, 100)
    newest = save_at(checkpoints, agent, 200)
    (newest / "state.json").unlink()
    assert checkpoints.latest() == tmp_path / "checkpoints" / "step-0000000100"
    save_at(checkpoints, agent, 150)
    kept = sorted(p.name for p in (tmp_path / "checkpoints").iterdir() if p.is_dir())
    assert kept == ["step-0000000100", "step-0000000150"]
    assert checkpoints.latest() == tmp_path / "checkpoints" / "step-0000000150"


def test_a_version_1_checkpoint_without_a_manifest_still_reads(tmp_path):
    import shutil

    shutil.copytree(DATA / "v1-run-killed" / "checkpoints", tmp_path / "checkpoints")
    found = Checkpoints(RunDir(tmp_path)).latest()
    assert found is not None and found.name == "step-0000004000"


def test_a_same_step_checkpoint_is_moved_aside_not_deleted_before_the_replace(
    tmp_path, agent, monkeypatch
):
    checkpoints = Checkpoints(RunDir(tmp_path))
    final = save_at(checkpoints, agent, 100)
    removed_while_no_copy: list[str] = []
    real_rmtree = ckpt_module.shutil.rmtree

    def rmtree(path, *args, **kwargs):
        # Deleting the final checkpoint while its replacement is not yet in place opens a gap
        # in which a crash leaves neither.
        if Path(path) == final and (tmp_path / "checkpoints" / (final.name + ".tmp")).exists():
            removed_while_no_copy.append(str(path))
        return real_rmtree(path, *args, **kwargs)

    monkeypatch.setattr(ckpt_module.shutil, "rmtree", rmtree)
    save_at(checkpoints, agent, 100)
    assert not removed_while_no_copy
    assert sorted(p.name for p in checkpoints.root.iterdir()) == ["LATEST", final.name]


def fsynced_paths(monkeypatch) -> list[str]:
    paths: list[str] = []
    real = os.fsync

    def fsync(fd):
        paths.append(os.readlink(f"/proc/self/fd/{fd if isinstance(fd, int) else fd.fileno()}"))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return paths


def test_checkpoint_files_and_directories_are_fsynced(tmp_path, agent, monkeypatch):
    paths = fsynced_paths(monkeypatch)
    final = save_at(Checkpoints(RunDir(tmp_path)), agent, 100)
    tmp = str(final) + ".tmp"
    for name in ("agent.pt", "agent.json", "state.json", "MANIFEST.json"):
        assert f"{tmp}/{name}" in paths, name
    assert tmp in paths  # the new directory's entries
    assert str(tmp_path / "checkpoints") in paths  # the rename into place


def pendulum_model(seed: int = 0):
    env = gym.make("Pendulum-v1")
    try:
        return make_reward_model(
            env.observation_space, env.action_space, RewardFitConfig(), 1.0, seed
        )
    finally:
        env.close()


def test_a_reward_model_file_and_its_directory_are_fsynced(tmp_path, monkeypatch):
    paths = fsynced_paths(monkeypatch)
    pendulum_model().save(tmp_path / "models" / "reward-v00001.pt")
    assert str(tmp_path / "models") in paths


# -- guards against non-finite numbers ------------------------------------------------------


def labelled_store(tmp_path: Path, n_segments: int = 40, labels: int = 30) -> Store:
    store = Store(tmp_path)
    rng = np.random.default_rng(0)
    store.add_segments(
        Segment(
            rng.normal(size=(10, 3)).astype(np.float32),
            rng.uniform(-2, 2, size=(10, 1)).astype(np.float32),
            rng.normal(size=10).astype(np.float32),
        )
        for _ in range(n_segments)
    )
    maker = QueryMaker(store, make_selector("random"), 10, 100, np.random.default_rng(0))
    schedule = LabelSchedule(labels, 10_000, 1.0, 2e5)
    teacher = make_teacher("oracle", np.random.default_rng(1))
    Asker(store, maker, schedule, labels, 100, teacher).step(0, None, final=True)
    assert store.count_labels() == labels
    return store


def test_a_non_finite_fit_is_not_published_and_fitting_goes_on(tmp_path, monkeypatch, caplog):
    store = labelled_store(tmp_path)
    model = pendulum_model()
    fitter = RewardFitter(store, model, tmp_path / "models", 0.3)
    assert fitter.fit_and_publish(3)["version"] == 1
    before = {k: v.clone() for k, v in model.net.state_dict().items()}
    real_fit = model.fit

    def diverging_fit(*args, **kwargs):
        result = real_fit(*args, **kwargs)
        with torch.no_grad():
            next(model.net.parameters()).fill_(float("nan"))
        result.train_loss = float("nan")
        return result

    monkeypatch.setattr(model, "fit", diverging_fit)
    with caplog.at_level("ERROR", logger="rlhp.reward.fitting"):
        assert fitter.fit_and_publish(3) is None
    assert "not finite" in caplog.text and "not published" in caplog.text
    assert store.latest_model()["version"] == 1 and fitter.rejected_fits == 1
    assert model.is_finite()  # put back as it was before the failed fit
    for key, value in model.net.state_dict().items():
        assert torch.equal(value, before[key]), key
    assert not (tmp_path / "models" / "reward-v00002.pt").exists()
    monkeypatch.setattr(model, "fit", real_fit)
    assert fitter.fit_and_publish(3)["version"] == 2  # the run goes on
    store.close()


def test_a_nan_in_a_labelled_segment_is_never_published(tmp_path):
    store = labelled_store(tmp_path)
    store._conn.execute("UPDATE segments SET obs = ? WHERE id = 1", (
        __import__("rlhp.store.records", fromlist=["_pack"])._pack(
            np.full((10, 3), np.nan, np.float32)
        ),
    ))  # fmt: skip
    store._cache.clear()
    fitter = RewardFitter(store, pendulum_model(), tmp_path / "models", 0.3)
    assert fitter.fit_and_publish(3) is None
    assert store.latest_model() is None
    store.close()


def test_a_non_finite_reward_never_reaches_the_agent():
    preset = get_preset("Pendulum-v1")
    venv = DummyVecEnv([preset.make_env, preset.make_env])

    def reward_fn(obs, actions):
        return np.array([np.nan, np.inf])[: len(obs)]

    env = LearnedRewardVecEnv(venv, reward_fn, preset.segment_steps)
    env.reset()
    _, rewards, _, _ = env.step(np.zeros((2, 1), np.float32))
    assert np.array_equal(rewards, [0.0, 0.0])
    assert env.nonfinite_rewards == 2
    env.close()


@pytest.mark.parametrize("answer", [float("nan"), float("inf"), np.float32("-inf"), True, [1]])
def test_a_teacher_answer_that_is_not_finite_or_of_the_wrong_type_is_an_error(answer):
    seg = Segment(np.zeros((2, 3), np.float32), np.zeros((2, 1)), np.zeros(2, np.float32))
    teacher = CallableTeacher(lambda left, right: answer, name="python:user:judge")
    with pytest.raises(TeacherError, match="python:user:judge"):
        teacher.judge([seg, seg])


def test_a_user_teacher_that_never_answers_times_out():
    seg = Segment(np.zeros((2, 3), np.float32), np.zeros((2, 1)), np.zeros(2, np.float32))
    release = threading.Event()
    teacher = CallableTeacher(lambda left, right: release.wait(), name="slow", time_limit=0.3)
    started = time.monotonic()
    with pytest.raises(TeacherError, match="no answer in 0.3 s"):
        teacher.judge([seg, seg])
    assert time.monotonic() - started < 5
    release.set()
    fast = CallableTeacher(lambda left, right: 1.0, name="fast", time_limit=5)
    assert fast.judge([seg, seg]).answer == "left"


# -- the store on a sick disk ------------------------------------------------------------------


def some_segments(n: int, rng: np.random.Generator) -> list[Segment]:
    return [
        Segment(
            rng.normal(size=(50, 30)).astype(np.float32),
            rng.normal(size=(50, 1)),
            rng.normal(size=50).astype(np.float32),
        )
        for _ in range(n)
    ]


def test_a_full_disk_is_one_clear_error_and_what_was_committed_stays(tmp_path):
    store = Store(tmp_path)
    rng = np.random.default_rng(0)
    kept = store.add_segments(some_segments(2, rng))
    pages = store._conn.execute("PRAGMA page_count").fetchone()[0]
    store._conn.execute(f"PRAGMA max_page_count={pages + 2}")  # a disk with 2 pages free
    with pytest.raises(RlhpError, match="disk is full") as info:
        for _ in range(20):
            store.add_segments(some_segments(5, rng))
    assert "\n" not in str(info.value) and "rollback" not in str(info.value).lower()
    assert not store._conn.in_transaction
    store._conn.execute("PRAGMA max_page_count=1073741823")  # space freed
    store.add_segments(some_segments(1, rng))
    store._cache.clear()
    assert [s.id for s in store.get_segments(kept)] == kept
    store.close()


class FailingConnection:
    """A connection whose COMMIT fails (as on an I/O error), everything else passed through."""

    def __init__(self, conn: sqlite3.Connection, fail_on: str) -> None:
        self.conn, self.fail_on = conn, fail_on

    def execute(self, sql, *args):
        if sql.strip().upper().startswith(self.fail_on):
            error = sqlite3.OperationalError("disk I/O error")
            error.sqlite_errorcode = sqlite3.SQLITE_IOERR  # type: ignore[attr-defined]
            raise error
        return self.conn.execute(sql, *args)

    def __getattr__(self, name):
        return getattr(self.conn, name)


def test_a_failed_commit_is_rolled_back_and_reported_in_one_line(tmp_path):
    store = Store(tmp_path)
    real = store._conn
    store._conn = FailingConnection(real, "COMMIT")  # type: ignore[assignment]
    with pytest.raises(RlhpError, match="disk error") as info:
        store.set_meta("x", 1)
    assert "\n" not in str(info.value)
    assert not real.in_transaction  # not left open for the next write to trip over
    store._conn = real
    store.set_meta("y", 2)
    assert store.get_meta("x") is None and store.get_meta("y") == 2
    store.close()


def test_a_file_system_without_wal_is_refused_with_why(tmp_path, monkeypatch):
    from rlhp.store import base

    real_connect = sqlite3.connect

    class NoWal(FailingConnection):
        def execute(self, sql, *args):
            if "journal_mode" in sql.lower():
                return self.conn.execute("PRAGMA journal_mode=DELETE")
            return self.conn.execute(sql, *args)

    monkeypatch.setattr(base.sqlite3, "connect", lambda *a, **k: NoWal(real_connect(*a, **k), ""))
    with pytest.raises(RlhpError, match="WAL") as info:
        Store(tmp_path)
    assert "network file system" in str(info.value)


def test_reward_models_load_without_running_pickled_code(tmp_path):
    model = pendulum_model()
    model.load(DATA / "v1-run-killed" / "models" / "reward-v00001.pt")  # written by torch.save
    assert model.fits >= 1
    model.save(tmp_path / "again.pt")
    pendulum_model().load(tmp_path / "again.pt")  # today's files load the same way

    state = model.state()
    state["payload"] = Exploit()
    torch.save(state, tmp_path / "evil.pt")
    with pytest.raises(RlhpError, match="safely"):
        pendulum_model().load(tmp_path / "evil.pt")
    assert not (tmp_path / "pwned").exists()


class Exploit:
    def __reduce__(self):
        return (Path.touch, (Path(os.environ.get("RLHP_TEST_PWNED", "/tmp/rlhp-pwned")),))


@pytest.fixture(autouse=True)
def _pwned_path(tmp_path, monkeypatch):
    monkeypatch.setenv("RLHP_TEST_PWNED", str(tmp_path / "pwned"))


def test_the_segment_cache_is_safe_to_share_between_threads(tmp_path):
    store = Store(tmp_path)
    ids = store.add_segments(some_segments(60, np.random.default_rng(0)))
    store._cache_limit = 8
    errors: list[BaseException] = []

    def reader(seed: int) -> None:
        rng = np.random.default_rng(seed)
        try:
            for _ in range(300):
                pick = [int(i) for i in rng.choice(ids, 6, replace=False)]
                assert [s.id for s in store.get_segments(pick)] == pick
        except BaseException as exc:  # noqa: BLE001 (reported below)
            errors.append(exc)

    threads = [threading.Thread(target=reader, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    store.close()
    assert not errors, errors[0]


# -- progress in a log ---------------------------------------------------------------------


def test_progress_is_a_line_now_and_then_when_stderr_is_not_a_terminal():
    out = io.StringIO()
    status = ProgressBar(10_000, "Pendulum-v1 learned", True, log_every=0.05, stream=out)
    status.open(0)
    for step in range(0, 10_000, 1000):
        status.steps(step)
        status.update(labels=step // 100, reward_v=step // 1000, true_return=-1200.5)
        time.sleep(0.06)
    status.close()
    lines = out.getvalue().splitlines()
    assert len(lines) >= 5 and all(line.startswith("progress: ") for line in lines)
    assert "\r" not in out.getvalue()  # no bar redrawn in place
    last = lines[-1]
    for part in ("9000/10000 steps", "steps/s", "labels 90", "reward v 9", "true return -1200.5"):
        assert part in last, (part, last)


@pytest.mark.slow
def test_a_run_logged_to_a_file_shows_progress_lines(tmp_path):
    log = tmp_path / "stderr.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen(
            [sys.executable, "-m", "rlhp.cli", *TRAIN[:-1], "--run-dir", str(tmp_path / "run")],
            stdout=subprocess.PIPE,
            stderr=fh,
            text=True,
            env={**os.environ, "RLHP_PROGRESS_SECONDS": "2"},
        )
        proc.communicate(timeout=600)
    text = log.read_text()
    assert proc.returncode == 0, text[-2000:]
    lines = [line for line in text.splitlines() if line.startswith("progress: ")]
    assert len(lines) >= 3, text[-2000:]
    assert "steps/s" in lines[-1] and "labels" in lines[-1]


# -- hung workers ---------------------------------------------------------------------------


def beating(run_dir: Path, worker: str) -> bool:
    try:
        with Store(run_dir, create=False) as store:
            return Notices(store).heartbeat(worker) is not None
    except RlhpError:
        return False


@pytest.mark.slow
def test_a_worker_busy_in_a_long_batch_keeps_beating(tmp_path):
    """The labeller answers the first labels in one go: with a teacher that takes 0.5 s an
    answer, 24 answers keep its loop busy for 12 s, three times the heartbeat limit (4 s: the
    workers run at a lower priority, and with 2 s a loaded machine once starved a beat). It
    beats from a thread of its own meanwhile, so it is not taken for hung. (Two labels after
    those 24: each later one costs 0.5 s more of the test.)"""
    (tmp_path / "slow_teacher.py").write_text(
        "import time\n\n"
        "def judge(left, right):\n"
        "    time.sleep(0.5)\n"
        "    return float(left.true_rewards.sum() - right.true_rewards.sum())\n"
    )
    proc = subprocess.run(
        [sys.executable, "-m", "rlhp.cli", "train", "--env", "Pendulum-v1", "--steps", "3000",
         "--labels", "26", "--initial-labels", "24", "--eval-every", "3000", "--no-progress",
         "--teacher", f"python:{tmp_path / 'slow_teacher.py'}:judge",
         "--run-dir", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=600,
        env={**os.environ, "RLHP_HEARTBEAT_SECONDS": "4"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "sent no heartbeat" not in proc.stderr, proc.stderr[-2000:]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["labels_used"] == 26


def test_the_page_is_alive_only_while_it_answers_http(tmp_path):
    """The server worker's heartbeat asks the page over HTTP, not only whether it runs."""
    from rlhp.loop.workers import answers_http
    from rlhp.web.server import LabelServer

    Store(tmp_path).close()
    server = LabelServer(tmp_path, token="t" * 24).start()
    try:
        assert answers_http(server.host, server.port, server.token)
        assert not answers_http(server.host, server.port, "wrong" * 5)
    finally:
        server.stop()
    assert not answers_http(server.host, server.port, server.token, timeout=2)


@pytest.mark.slow
def test_a_stopped_worker_is_detected_and_restarted(tmp_path):
    limit = 15  # long enough that a busy machine (CI, or sweeps beside) does not trip it
    run_dir = tmp_path / "run"
    proc = start(run_dir, env={"RLHP_HEARTBEAT_SECONDS": str(limit)})
    workers = wait_for_workers(proc)
    fitter = sorted(workers, key=lambda p: p.create_time())[1]  # spawned labeller, fitter
    deadline = time.time() + 120
    while not beating(run_dir, "fitter"):  # past its start-up: it has beaten once
        assert time.time() < deadline, "the fitter never wrote a heartbeat"
        time.sleep(0.5)
    fitter.send_signal(signal.SIGSTOP)
    stopped = time.time()
    try:
        fitter.wait(timeout=limit + 60)  # killed by the main process
    except psutil.TimeoutExpired:
        fitter.kill()
        raise AssertionError("the stopped fitter was not detected") from None
    detected = time.time() - stopped
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-2000:]
    assert f"the fitter worker (pid {fitter.pid}) sent no heartbeat" in err
    assert detected < limit + 60
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["labels_used"] == LABELS
    with Store(run_dir, create=False) as store:
        # The restarted fitter went on publishing versions after the stop.
        assert store.latest_model()["created"] > stopped + limit
