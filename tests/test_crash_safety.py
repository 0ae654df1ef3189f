"""Asynchronous runs killed at random moments lose no label and still finish within budget."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from rlhp.store import Store

STEPS, LABELS = 6_000, 30
TRAIN = [
    "train", "--env", "Pendulum-v1", "--steps", str(STEPS), "--labels", str(LABELS),
    "--checkpoint-every", "2000", "--eval-every", "3000", "--no-progress",
]  # fmt: skip


def default_sigint() -> None:
    """In a child: Ctrl-C as a terminal gives it, even where the tests were started in the
    background (a shell without job control starts those with SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(run_dir: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", *TRAIN, "--run-dir", str(run_dir), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )


def family(proc: subprocess.Popen) -> list[psutil.Process]:
    try:
        return [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def wait_for_workers(proc: subprocess.Popen, timeout: float = 60) -> list[psutil.Process]:
    deadline = time.time() + timeout
    while time.time() < deadline:
        kids = [p for p in family(proc)[1:] if "spawn_main" in " ".join(p.cmdline())]
        if len(kids) >= 2:
            return kids
        time.sleep(0.2)
    raise AssertionError("the workers did not start")


def labels_in(run_dir: Path) -> set[tuple[int, str, str]]:
    with Store(run_dir, create=False) as store:
        return {(lab.query_id, lab.judgement, lab.labeller) for lab in store.labels()}


def assert_all_gone(procs: list[psutil.Process], timeout: float = 15) -> None:
    _, alive = psutil.wait_procs(procs, timeout=timeout)
    # A zombie has exited: it waits only for whoever adopted it to read its exit status.
    alive = [p for p in alive if not _exited(p)]
    assert not alive, f"processes left behind: {alive}"


def _exited(proc: psutil.Process) -> bool:
    try:
        return proc.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def finish(run_dir: Path) -> dict:
    proc = subprocess.run(
        [sys.executable, "-m", "rlhp.cli", *TRAIN, "--run-dir", str(run_dir), "--resume"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads((run_dir / "summary.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_sigkill_of_the_whole_run_at_a_random_moment_then_resume(tmp_path, seed):
    run_dir = tmp_path / "run"
    proc = start(run_dir)
    workers = wait_for_workers(proc)
    time.sleep(random.Random(seed).uniform(2.0, 10.0))
    before = labels_in(run_dir)
    everyone = family(proc)
    for p in everyone:
        p.send_signal(signal.SIGKILL)
    proc.wait(30)
    assert_all_gone(everyone + workers)

    summary = finish(run_dir)
    after = labels_in(run_dir)
    assert before <= after, "a label given before the kill is missing"
    assert summary["env_steps"] <= STEPS
    assert summary["labels_used"] <= LABELS and len(after) <= LABELS


@pytest.mark.slow
def test_killing_the_main_process_leaves_no_orphan_worker(tmp_path):
    run_dir = tmp_path / "run"
    proc = start(run_dir)
    workers = wait_for_workers(proc)
    time.sleep(2.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    # The workers notice that their parent is gone and exit by themselves.
    assert_all_gone(workers, timeout=20)
    summary = finish(run_dir)
    assert summary["env_steps"] <= STEPS


@pytest.mark.slow
def test_killing_a_run_with_a_page_leaves_neither_the_page_nor_its_painters(tmp_path):
    """The page's worker draws clips in processes of its own (it is the one worker that is not
    daemonic): with the run killed, the page goes, and its painters with it."""
    run_dir = tmp_path / "run"
    proc = start(run_dir, "--teacher", "human", "--clip-processes", "2")
    deadline = time.time() + 120
    while time.time() < deadline:
        everyone = family(proc)
        painters = []
        for p in everyone[1:]:  # the workers' own children: the page's painters
            with contextlib.suppress(psutil.NoSuchProcess):
                if p.ppid() != proc.pid and "spawn_main" in " ".join(p.cmdline()):
                    painters.append(p)
        if len(painters) >= 2:
            break
        time.sleep(0.3)
    else:
        raise AssertionError("the page's painters did not start")
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    # A painter started just before the kill may still be starting its interpreter, seconds on
    # a loaded 2-core machine, before it can see that its page is gone.
    assert_all_gone(everyone[1:], timeout=60)


@pytest.mark.slow
@pytest.mark.parametrize("worker", ["fitter", "labeller"])
def test_a_worker_killed_by_a_signal_is_restarted(tmp_path, worker):
    run_dir = tmp_path / "run"
    proc = start(run_dir)
    workers = wait_for_workers(proc)
    time.sleep(1.5)
    before = labels_in(run_dir)
    # Spawned in the order labeller, fitter.
    victim = sorted(workers, key=lambda p: p.create_time())[0 if worker == "labeller" else 1]
    victim.send_signal(signal.SIGKILL)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["labels_used"] == LABELS
    assert before <= labels_in(run_dir)


@pytest.mark.slow
def test_a_worker_that_raises_stops_the_run_with_its_message(tmp_path):
    teacher = tmp_path / "flaky_teacher.py"
    teacher.write_text(
        "calls = 0\n"
        "def judge(left, right):\n"
        "    global calls\n"
        "    calls += 1\n"
        "    if calls > 20:\n"
        "        raise ValueError('out of patience')\n"
        "    return 'left' if left.true_return > right.true_return else 'right'\n"
    )
    run_dir = tmp_path / "run"
    proc = start(run_dir, "--teacher", f"python:{teacher}:judge")
    workers = wait_for_workers(proc)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 2
    errors = [line for line in err.splitlines() if line.startswith("rlhp: error:")]
    assert len(errors) == 1 and "labeller worker died" in errors[0]
    assert "out of patience" in errors[0]
    assert_all_gone(workers)
    # The labels given before the failure are in the store; the run can be resumed later.
    assert len(labels_in(run_dir)) == 20
    log = (run_dir / "logs" / "labeller.log").read_text()
    assert log.startswith("Traceback") and "out of patience" in log


@pytest.mark.slow
def test_ctrl_c_checkpoints_and_exits(tmp_path):
    run_dir = tmp_path / "run"
    proc = start(run_dir)
    workers = wait_for_workers(proc)
    time.sleep(4.0)
    os.kill(proc.pid, signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert (run_dir / "checkpoints" / "LATEST").exists()
    assert_all_gone(workers)
    summary = finish(run_dir)
    assert summary["env_steps"] <= STEPS


@pytest.mark.slow
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two CPUs")
def test_workers_keep_off_the_policys_cpu_even_after_a_restart(tmp_path):
    from rlhp.config import TrainConfig
    from rlhp.envs.presets import get_preset
    from rlhp.loop.workers import Workers

    Store(tmp_path).close()  # an empty run: the workers wait for the policy's first segments
    cfg = TrainConfig(env_id="Pendulum-v1", steps=STEPS, labels=LABELS, run_dir=str(tmp_path))
    workers = Workers(tmp_path, cfg, get_preset("Pendulum-v1"))
    mine = set(os.sched_getaffinity(0))
    assert workers.cpus and len(mine - workers.cpus) == 1  # one CPU left to the policy

    def settled(name: str, timeout: float = 120) -> psutil.Process:
        """The worker once its entry point has moved it (it starts on all its parent's CPUs)."""
        proc = psutil.Process(workers._procs[name].pid)
        deadline = time.time() + timeout
        while set(proc.cpu_affinity()) != workers.cpus:
            assert time.time() < deadline, f"{name} is on CPUs {proc.cpu_affinity()}"
            time.sleep(0.1)
        return proc

    workers.start()
    try:
        for name in ("labeller", "fitter"):
            settled(name)
        old = settled("fitter")
        old.send_signal(signal.SIGKILL)
        workers._procs["fitter"].join(30)  # (reaped by multiprocessing, which wants its code)
        workers.check()  # restarts the worker killed by a signal
        assert workers.restarts["fitter"] == 1
        new = settled("fitter")
        assert new.pid != old.pid
        assert set(psutil.Process().cpu_affinity()) == mine  # the caller is never pinned
    finally:
        workers.stop()
