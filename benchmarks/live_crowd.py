"""A crowd against a live run: many labellers on the page of ``rlhp train --teacher human``.

Unlike ``web_load.py`` (clips rendered before the clock starts), nothing is prepared: a real run
(Pendulum-v1 by default) asks for labels as it trains and its page renders their clips as they
are asked for (the clock starts when it first asks), with ``--beside`` another training run on the same cores. ``--labellers`` people
answer as fast as the page lets them, each after ``--think`` seconds with the pair in front of
them (0: at once). Measured, per labeller and request: the *next pair* time, from asking for a
pair to having both clips (waits included: a labeller told "no pair yet" asks again after a
second, as the page does), its p50/p99/max, and the same of the requests that found a pair
waiting (the page's own latency, without the run's); answers per second; how often a labeller
had to wait.

    python benchmarks/live_crowd.py --labellers 16 --seconds 60 --beside --clip-processes 2

writes ``live_crowd-p{processes}-think{think}.json`` in ``--out`` (``-ahead{K}`` added where
``--ask-ahead`` is given: the run's unanswered pairs kept per person labelling).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import numpy as np

from common import machine, write_result
from web_load import Labeller, percentiles

RETRY_SECONDS = 1.0  # the page asks again this long after "no pair yet"


class Person(Labeller):
    """A labeller who waits when there is no pair yet and thinks before answering."""

    def __init__(self, name: str, port: int, token: str, stop_at: float, seed: int, think: float):
        super().__init__(name, port, stop_at, seed, token)
        self.think = think
        self.next_pair: list[float] = []
        # The next-pair times of the requests that found a pair waiting (no "no pair yet").
        self.served: list[float] = []
        self.waits = 0

    def run(self) -> None:
        try:
            while time.perf_counter() < self.stop_at:
                asked = time.perf_counter()
                waited = False
                while True:
                    status, body = self._request(
                        "next", "GET", f"/api/next?labeller={self.labeller}"
                    )
                    if status != 204 or time.perf_counter() >= self.stop_at:
                        break
                    self.waits += 1
                    waited = True
                    time.sleep(RETRY_SECONDS)
                if status != 200:
                    if status != 204:
                        self.errors.append(f"next: {status} {body[:200]!r}")
                    return
                query = json.loads(body)
                for clip in query["clips"]:
                    self._request("clip", "GET", clip["url"])
                self.next_pair.append(time.perf_counter() - asked)
                if not waited:
                    self.served.append(self.next_pair[-1])
                time.sleep(self.think)
                answer = str(self.rng.choice(["left", "right"]))
                status, body = self._request(
                    "label", "POST", "/api/label",
                    {"query_id": query["query_id"], "judgement": answer, "labeller": self.labeller},
                )  # fmt: skip
                if status == 200:
                    self.acknowledged.append(
                        (json.loads(body)["label_id"], query["query_id"], answer)
                    )
        except Exception as exc:  # noqa: BLE001 - reported
            self.errors.append(f"{type(exc).__name__}: {exc}")


def page_of(run_dir: Path, timeout: float = 300) -> tuple[int, str]:
    """The port and token of a run's page, from ``RUN_DIR/page.url``."""
    deadline = time.time() + timeout
    path = run_dir / "page.url"
    while not path.exists():
        if time.time() > deadline:
            raise SystemExit(f"{run_dir}: the page did not start in {timeout:.0f} s")
        time.sleep(0.2)
    url = urlparse(path.read_text().strip())
    return int(url.port or 80), parse_qs(url.query)["token"][0]


def wait_for_queries(port: int, token: str, timeout: float = 600) -> None:
    """Until the run has asked its first queries (``/api/status``'s pending_queries)."""
    import http.client

    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
            conn.request("GET", "/api/status", headers={"X-Rlhp-Token": token})
            status = json.loads(conn.getresponse().read())
            conn.close()
            if status.get("pending_queries", 0) > 0:
                return
        except (OSError, ValueError):
            pass
        time.sleep(0.5)
    raise SystemExit(f"the run asked no query in {timeout:.0f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="Pendulum-v1")
    ap.add_argument("--labellers", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--think", type=float, default=0.0, help="seconds before each answer")
    ap.add_argument("--beside", action="store_true", help="another training run beside it")
    ap.add_argument("--clip-processes", type=int, default=2, help="the page's drawing processes")
    ap.add_argument("--ask-ahead", type=int, default=None,
                    help="the run's --ask-ahead (default: the run's own)")  # fmt: skip
    ap.add_argument("--out", default="benchmarks/results")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="rlhp-live-crowd-"))
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = []
    try:
        run = subprocess.Popen(
            [sys.executable, "-m", "rlhp.cli", "train", "--env", args.env, "--teacher", "human",
             "--steps", "1000000", "--run-dir", str(work / "run"), "--no-progress",
             "--clip-processes", str(args.clip_processes),
             *([] if args.ask_ahead is None else ["--ask-ahead", str(args.ask_ahead)])],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
        )  # fmt: skip
        procs.append(run)
        if args.beside:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "rlhp.cli", "train", "--env", "HalfCheetah-v5",
                 "--reward", "true", "--steps", "10000000", "--run-dir", str(work / "beside"),
                 "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
            ))  # fmt: skip
        port, token = page_of(work / "run")
        wait_for_queries(port, token)  # the clock starts when the run first asks
        started = time.perf_counter()
        stop_at = started + args.seconds
        people = [
            Person(f"person{k}", port, token, stop_at, k, args.think) for k in range(args.labellers)
        ]
        for p in people:
            p.start()
        for p in people:
            p.join()
        elapsed = time.perf_counter() - started
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=120)
            except subprocess.TimeoutExpired:
                p.kill()
    times = [t for p in people for t in p.next_pair]
    served = [t for p in people for t in p.served]
    later = [t for p in people for t in p.next_pair[1:]]
    answers = sum(len(p.acknowledged) for p in people)
    errors = [e for p in people for e in p.errors]
    result = {
        "benchmark": "live_crowd",
        "command": "python benchmarks/"
        + " ".join(Path(a).name if k == 0 else a for k, a in enumerate(sys.argv)),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "env": args.env,
        "labellers": args.labellers,
        "seconds": round(elapsed, 1),
        "think_seconds": args.think,
        "beside": args.beside,
        "clip_processes": args.clip_processes,
        "ask_ahead": args.ask_ahead,
        "next_pair": percentiles(times) if times else None,
        "next_pair_under_1s": float(np.mean(np.asarray(times) < 1.0)) if times else None,
        # The same, of the requests that found a pair waiting: the page's own latency, without
        # the time the run took to ask for more.
        "next_pair_served": percentiles(served) if served else None,
        "next_pair_served_under_1s": float(np.mean(np.asarray(served) < 1.0)) if served else None,
        # Each labeller's pairs after their first (the first waits for the page's first clips).
        "next_pair_after_first": percentiles(later) if later else None,
        "answers": answers,
        "answers_per_second": round(answers / elapsed, 2),
        "waits": sum(p.waits for p in people),
        "errors": errors[:10],
    }
    name = f"live_crowd-p{args.clip_processes}-think{args.think:g}"
    name += ("" if args.ask_ahead is None else f"-ahead{args.ask_ahead}") + ".json"
    write_result(Path(args.out) / name, result)
    print(json.dumps(result, indent=1))
    return 1 if errors else 0


if __name__ == "__main__":
    raise SystemExit(main())
