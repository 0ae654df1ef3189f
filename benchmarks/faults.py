"""Fault injection on real `rlhp train` runs (issue 14): the long checks that are not unit tests.

1. ``--kills`` SIGKILLs of the whole run (main process and workers) at random moments, each
   resumed with ``--resume``: labels lost (given before a kill, missing after), budgets kept.
2. SIGKILLs of single workers at random moments during one run: labels lost, restarts, budgets.
3. A disk that fills up mid-run (a small tmpfs; needs root and ``mount``): the error the run
   stops with, then a resume once space is freed (the tmpfs grown): labels lost, budgets.

Writes ``docs/reliability.md`` with the figures and the command. Example (about 5 minutes on two
shared cores)::

    MUJOCO_GL=egl .venv/bin/python benchmarks/faults.py --kills 20
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from rlhp.store import Store

ROOT = Path(__file__).resolve().parent.parent
NOTE = (
    "Read with care: the synthetic teacher answers within seconds, so the label budget is "
    "in the store after the second kill; the later kills test the checkpoints and budgets "
    "more than the labels. Only as many single-worker kills as fit before the run ends (4 to "
    "10 s apart) are made."
)


def train_args(run_dir: Path, steps: int, labels: int) -> list[str]:
    return [
        sys.executable, "-m", "rlhp.cli", "train", "--env", "Pendulum-v1", "--steps", str(steps),
        "--labels", str(labels), "--checkpoint-every", "2000", "--eval-every", "4000",
        "--no-progress", "--run-dir", str(run_dir),
    ]  # fmt: skip


def labels_in(run_dir: Path) -> set[tuple[int, str, str]]:
    try:
        with Store(run_dir, create=False) as store:
            return {(lab.query_id, str(lab.judgement), lab.labeller) for lab in store.labels()}
    except Exception:  # noqa: BLE001 (no store yet: killed before it was created)
        return set()


def family(pid: int) -> list[psutil.Process]:
    try:
        return [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def workers_of(pid: int) -> list[psutil.Process]:
    kids = []
    for p in family(pid)[1:]:
        try:
            if "spawn_main" in " ".join(p.cmdline()):
                kids.append(p)
        except psutil.NoSuchProcess:
            pass
    return sorted(kids, key=lambda p: p.create_time())


def summary_of(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


def whole_run_kills(base: Path, kills: int, steps: int, labels: int, seed: int) -> dict:
    rng = random.Random(seed)
    run_dir = base / "kills"
    lost = 0
    given = 0
    for k in range(kills):
        args = train_args(run_dir, steps, labels) + (["--resume"] if run_dir.exists() else [])
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(3.0, 15.0))
        if proc.poll() is not None:  # finished before the kill
            break
        before = labels_in(run_dir)
        everyone = family(proc.pid)
        for p in everyone:
            p.send_signal(signal.SIGKILL)
        proc.wait(30)
        psutil.wait_procs(everyone, timeout=15)
        after = labels_in(run_dir)
        lost += len(before - after)
        given = len(after)
        print(f"kill {k + 1}/{kills}: {given} labels in the store, lost so far {lost}", flush=True)
    before = labels_in(run_dir)
    done = subprocess.run(
        train_args(run_dir, steps, labels) + ["--resume"], capture_output=True, text=True
    )
    if done.returncode != 0:
        raise SystemExit(f"the last resume failed: {done.stderr[-2000:]}")
    lost += len(before - labels_in(run_dir))
    s = summary_of(run_dir)
    return {
        "kills": k + 1 if kills else 0,
        "labels_lost": lost,
        "labels_used": s["labels_used"],
        "labels_budget": labels,
        "env_steps": s["env_steps"],
        "steps_budget": steps,
    }


def worker_kills(base: Path, kills: int, steps: int, labels: int, seed: int) -> dict:
    rng = random.Random(seed + 1)
    run_dir = base / "worker-kills"
    proc = subprocess.Popen(
        train_args(run_dir, steps, labels), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    lost, done_kills = 0, 0
    for _ in range(kills):
        time.sleep(rng.uniform(4.0, 10.0))
        workers = workers_of(proc.pid)
        if proc.poll() is not None or len(workers) < 2:
            break
        before = labels_in(run_dir)
        victim = rng.choice(workers)
        victim.send_signal(signal.SIGKILL)
        done_kills += 1
        time.sleep(1.0)
        lost += len(before - labels_in(run_dir))
    _, err = proc.communicate(timeout=900)
    if proc.returncode != 0:
        raise SystemExit(f"the run with worker kills failed: {err[-2000:]}")
    s = summary_of(run_dir)
    return {
        "kills": done_kills,
        "labels_lost": lost,
        "labels_used": s["labels_used"],
        "labels_budget": labels,
        "env_steps": s["env_steps"],
        "steps_budget": steps,
    }


def disk_full(base: Path, steps: int, labels: int, size_kib: int) -> dict | str:
    mount = base / "small-disk"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", str(mount)],
        capture_output=True,
        text=True,
    )
    if made.returncode != 0:
        return f"not measured: cannot mount a tmpfs here ({made.stderr.strip()})"
    try:
        run_dir = mount / "run"
        first = subprocess.run(train_args(run_dir, steps, labels), capture_output=True, text=True)
        error = [line for line in first.stderr.splitlines() if line.startswith("rlhp: error:")]
        before = labels_in(run_dir)
        subprocess.run(
            ["mount", "-o", f"remount,size={64 * 1024}k", str(mount)], check=True
        )  # space freed
        second = subprocess.run(
            train_args(run_dir, steps, labels) + ["--resume"], capture_output=True, text=True
        )
        if second.returncode != 0:
            raise SystemExit(f"the resume after freeing space failed: {second.stderr[-2000:]}")
        s = summary_of(run_dir)
        return {
            "disk_kib": size_kib,
            "first_exit_code": first.returncode,
            "error_lines": len(error),
            "error": error[0] if error else first.stderr.strip().splitlines()[-1:],
            "traceback_shown": "Traceback" in first.stderr,
            "labels_before_full": len(before),
            "labels_lost": len(before - labels_in(run_dir)),
            "labels_used": s["labels_used"],
            "labels_budget": labels,
            "env_steps": s["env_steps"],
            "steps_budget": steps,
        }
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def write_doc(path: Path, command: str, results: dict, seconds: float) -> None:
    kills, workers, disk = results["kills"], results["worker_kills"], results["disk_full"]
    lines = [
        "# Reliability: what a run survives",
        "",
        "Measured by `benchmarks/faults.py` on Pendulum-v1 (asynchronous mode, synthetic oracle "
        f"teacher), {seconds / 60:.1f} minutes in all:",
        "",
        "```bash",
        command,
        "```",
        "",
        "| fault | injected | labels lost | labels used / budget | env steps / budget |",
        "|---|---|---|---|---|",
        f"| SIGKILL of the whole run at a random moment, then `--resume` | {kills['kills']} "
        f"| {kills['labels_lost']} | {kills['labels_used']} / {kills['labels_budget']} "
        f"| {kills['env_steps']} / {kills['steps_budget']} |",
        f"| SIGKILL of one worker (labeller or fitter) | {workers['kills']} "
        f"| {workers['labels_lost']} | {workers['labels_used']} / {workers['labels_budget']} "
        f"| {workers['env_steps']} / {workers['steps_budget']} |",
    ]
    if isinstance(disk, dict):
        lines.append(
            f"| a {disk['disk_kib']} KiB disk fills up mid-run, then space freed and "
            f"`--resume` | 1 | {disk['labels_lost']} | {disk['labels_used']} / "
            f"{disk['labels_budget']} | {disk['env_steps']} / {disk['steps_budget']} |"
        )
    lines += ["", NOTE]
    lines += ["", "The disk-full run stopped with exit code "]
    if isinstance(disk, dict):
        lines[-1] += (
            f"{disk['first_exit_code']}, {disk['error_lines']} error line and "
            f"{'a' if disk['traceback_shown'] else 'no'} traceback:"
        )
        lines += ["", "```", str(disk["error"]), "```"]
    else:
        lines[-1] = f"Disk full: {disk}"
    lines += [
        "",
        "The faults checked by the tests (`tests/test_reliability.py`, each run by `pytest`):",
        "",
        "| fault | what happens | test |",
        "|---|---|---|",
        "| SIGTERM mid-run | checkpoint written after the signal, exit 143 within 60 s, "
        "`--resume` goes on from it | `test_sigterm_checkpoints_stops_the_workers_and_exits_143"
        "_then_resumes` |",
        "| two writers on one run directory | the second exits 2 with one line naming the "
        "holder's pid and host | `test_a_second_writer_on_a_run_directory_is_refused_with_the_"
        "holder` |",
        "| newest checkpoint truncated or missing a file | resume falls back to the one before "
        "and says so on stderr | `test_resume_falls_back_to_the_previous_checkpoint_and_says_so` |",
        "| a reward fit forced to NaN | not published, previous version kept, the next fit "
        "publishes | `test_a_non_finite_fit_is_not_published_and_fitting_goes_on` |",
        "| a worker stopped with SIGSTOP | killed and restarted once silent for the heartbeat "
        "limit (`RLHP_HEARTBEAT_SECONDS`, default 300 s; 8 s in the test, detected within "
        "limit + the policy's next check) | `test_a_stopped_worker_is_detected_and_restarted` |",
        "| a full disk under SQLite | one `rlhp: error:` line, the committed rows kept "
        "| `test_a_full_disk_is_one_clear_error_and_what_was_committed_stays` |",
        "",
    ]
    path.write_text("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--worker-kills", type=int, default=6)
    parser.add_argument("--steps", type=int, default=12_000)
    parser.add_argument("--labels", type=int, default=60)
    parser.add_argument("--disk-kib", type=int, default=600)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "reliability.md")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    started = time.time()
    base = Path(tempfile.mkdtemp(prefix="rlhp-faults-"))
    try:
        results = {
            "kills": whole_run_kills(base, args.kills, args.steps, args.labels, args.seed),
            "worker_kills": worker_kills(
                base, args.worker_kills, args.steps, args.labels, args.seed
            ),
            "disk_full": disk_full(base, args.steps // 2, args.labels // 2, args.disk_kib),
        }
    finally:
        shutil.rmtree(base, ignore_errors=True)
    print(json.dumps(results, indent=2))
    command = "MUJOCO_GL=egl .venv/bin/python benchmarks/faults.py " + " ".join(sys.argv[1:])
    write_doc(args.out, command.strip(), results, time.time() - started)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
