"""SIGTERM while a run copies its store at a checkpoint, with another process writing to it.

A run on Pendulum-v1 checkpoints every ``--checkpoint-every`` steps, and each checkpoint copies
the store (``RUN_DIR/backups/``). The store is made large first (a ballast table of
``--ballast-mib`` MiB, copied with the rest), and a writer process writes to it every 10 ms the
whole time. Each trial waits until a backup is in progress (its ``.partial`` file exists), sends
SIGTERM to the run's main process, and measures how long it takes to exit, with what code, and
whether its newest checkpoint and backup read back. The next trial resumes the run.

    python benchmarks/sigterm_backup.py --trials 5 --out benchmarks/results/sigterm-backup.json

``--pythonpath DIR`` runs another checkout's rlhp (a before/after comparison).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from common import machine, write_result

LIMIT = 60.0  # seconds a run may take to exit after SIGTERM


def ballast(db: Path, mib: int) -> None:
    conn = sqlite3.connect(db, timeout=60)
    conn.execute("CREATE TABLE IF NOT EXISTS ballast(b BLOB)")
    block = os.urandom(1 << 20)
    for _ in range(mib):
        conn.execute("INSERT INTO ballast VALUES (?)", (block,))
    conn.commit()
    conn.close()


def writer(db: str, stop: mp.Event) -> None:
    """Writes one small row every 10 ms until told to stop (as a busy run's workers do)."""
    conn = sqlite3.connect(db, timeout=60)
    conn.execute("CREATE TABLE IF NOT EXISTS ticks(t REAL)")
    while not stop.is_set():
        conn.execute("INSERT INTO ticks VALUES (?)", (time.time(),))
        conn.commit()
        time.sleep(0.01)
    conn.close()


def train(run_dir: Path, steps: int, every: int, resume: bool, env: dict) -> subprocess.Popen:
    argv = [sys.executable, "-m", "rlhp.cli", "train", "--env", "Pendulum-v1",
            "--steps", str(steps), "--labels", "40", "--checkpoint-every", str(every),
            "--eval-every", str(steps), "--run-dir", str(run_dir), "--no-progress"]  # fmt: skip
    if resume:
        argv.append("--resume")
    return subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


def newest_checkpoint(run_dir: Path) -> int | None:
    steps = [int(p.name.split("-")[1]) for p in (run_dir / "checkpoints").glob("step-*")
             if p.suffix == ""]  # fmt: skip
    return max(steps) if steps else None


def backup_reads(run_dir: Path) -> bool:
    copies = sorted((run_dir / "backups").glob("rlhp-step-*.sqlite"))
    if not copies:
        return False
    conn = sqlite3.connect(f"file:{copies[-1]}?mode=ro", uri=True)
    try:
        return conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        conn.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--ballast-mib", type=int, default=60)
    ap.add_argument("--checkpoint-every", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--pythonpath", default=None, help="run this checkout's src instead")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    env = dict(os.environ)
    if args.pythonpath:
        env["PYTHONPATH"] = args.pythonpath

    trials = []
    with tempfile.TemporaryDirectory(prefix="rlhp-sigterm-") as tmp:
        run_dir = Path(tmp) / "run"
        proc = train(run_dir, args.steps, args.checkpoint_every, False, env)
        while newest_checkpoint(run_dir) is None:  # the first labels are in, the policy learns
            if proc.poll() is not None:
                raise SystemExit(f"the run stopped: {proc.stderr.read()[-2000:]}")
            time.sleep(0.2)
        ballast(run_dir / "rlhp.sqlite", args.ballast_mib)
        stop = mp.Event()
        write = mp.Process(target=writer, args=(str(run_dir / "rlhp.sqlite"), stop), daemon=True)
        write.start()
        try:
            for k in range(args.trials):
                if k:
                    proc = train(run_dir, args.steps, args.checkpoint_every, True, env)
                deadline = time.monotonic() + 300
                while not list((run_dir / "backups").glob("*.partial")):
                    if proc.poll() is not None or time.monotonic() > deadline:
                        raise SystemExit(f"no backup seen: {proc.stderr.read()[-2000:]}")
                    time.sleep(0.001)
                before = newest_checkpoint(run_dir)
                sent = time.monotonic()
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=LIMIT * 3)
                    took = time.monotonic() - sent
                except subprocess.TimeoutExpired:
                    took = None
                    for child in psutil.Process(proc.pid).children(recursive=True):
                        child.kill()
                    proc.kill()
                    proc.wait()
                err = proc.stderr.read() if proc.stderr else ""
                trial = {
                    "trial": k,
                    "exit_seconds": None if took is None else round(took, 2),
                    "exit_code": proc.returncode,
                    "checkpoint_before": before,
                    "checkpoint_after": newest_checkpoint(run_dir),
                    "backup_reads": backup_reads(run_dir),
                    "last_line": (err.strip().splitlines() or [""])[-1][:200],
                }
                print(trial, flush=True)
                trials.append(trial)
        finally:
            stop.set()
            write.join(timeout=10)
            if proc.poll() is None:
                proc.kill()
        store_mib = (run_dir / "rlhp.sqlite").stat().st_size / 2**20

    ok = [t for t in trials if t["exit_seconds"] is not None and t["exit_seconds"] < LIMIT
          and t["exit_code"] == 143 and t["backup_reads"]]  # fmt: skip
    result = {
        "benchmark": "sigterm_backup",
        "command": "python " + " ".join(sys.argv),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "store_mib": round(store_mib, 1),
        "trials": trials,
        "exited_within_limit_with_checkpoint": f"{len(ok)}/{len(trials)}",
        "max_exit_seconds": max((t["exit_seconds"] or float("inf")) for t in trials),
    }
    print(result)
    write_result(args.out, result)


if __name__ == "__main__":
    main()
