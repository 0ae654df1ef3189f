"""The labelling server under load (issue 12): many labellers answering as fast as they can.

A run directory gets real segments (a MuJoCo task stepped at random) and many pending pairs; their
clips are rendered before the clock starts (the server renders ahead in normal use, so that a
person never waits for MuJoCo). Then ``rlhp label`` serves it in its own process, and
``--labellers`` client threads in this process each loop as a page does, on one keep-alive
connection:

    GET /api/next  →  GET both clips (sprite sheets)  →  POST /api/label

until ``--seconds`` have passed or no pairs are left. Measured: each request's latency
(p50/p99/max, by endpoint), answers/s, every status code (any 5xx is a failure), and at the end
that every label the server acknowledged is in the store with the answer and the name sent
(nothing acknowledged is lost). Prints a table and writes ``--out/web_load.json``:

    python benchmarks/web_load.py --labellers 16 --seconds 60
"""

from __future__ import annotations

import argparse
import http.client
import json
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from common import machine
from rlhp.presets import get_preset
from rlhp.segments import Segment
from rlhp.store import Store
from rlhp.web.clips import PRIORITY_NOW, ClipRenderer

TOKEN = "load-test-token-0123456789"
ANSWERS = ("left", "right", "equal")


def random_segments(env_id: str, n: int, steps: int) -> list[Segment]:
    env = get_preset(env_id).make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    out = []
    for k in range(n):
        obs, actions, rewards, states = [], [], [], []
        for _ in range(steps):
            action = env.action_space.sample()
            o, r, terminated, truncated, info = env.step(action)
            obs.append(o)
            actions.append(action)
            rewards.append(r)
            states.append(info.get("render_state"))
            if terminated or truncated:
                env.reset()
        out.append(
            Segment(
                obs=np.asarray(obs, dtype=np.float32),
                actions=np.asarray(actions, dtype=np.float32),
                true_rewards=np.asarray(rewards, dtype=np.float32),
                states=None if states[0] is None else np.asarray(states),
                env_step=k * steps,
            )
        )
    env.close()
    return out


def prepare(run_dir: Path, env_id: str, segments: int, queries: int, steps: int) -> None:
    """A run directory with ``queries`` pending pairs over ``segments`` rendered segments."""
    segs = random_segments(env_id, segments, steps)
    rng = np.random.default_rng(0)
    with Store(run_dir) as store:
        store.set_meta("env_id", env_id)
        store.set_meta("labels_budget", queries)
        ids = store.add_segments(segs)
        pairs = [tuple(int(i) for i in rng.choice(ids, 2, replace=False)) for _ in range(queries)]
        store.add_queries(pairs, None, "random", 0)
        stored = store.get_segments(ids)
    renderer = ClipRenderer(run_dir, env_id, size=128, max_frames=60)
    try:
        for job in [renderer.submit(s, PRIORITY_NOW) for s in stored]:
            job.result(timeout=600)
    finally:
        renderer.close()


class Labeller(threading.Thread):
    """One person answering as fast as the server lets them, as the page does."""

    def __init__(self, name: str, port: int, stop_at: float, seed: int) -> None:
        super().__init__(name=name, daemon=True)
        self.labeller = name
        self.port = port
        self.stop_at = stop_at
        self.rng = np.random.default_rng(seed)
        self.latency: dict[str, list[float]] = defaultdict(list)
        self.statuses: Counter[tuple[str, int]] = Counter()
        self.acknowledged: list[tuple[int, int, str]] = []  # (label id, query id, answer)
        self.errors: list[str] = []
        self._conn: http.client.HTTPConnection | None = None

    def _request(self, kind: str, method: str, path: str, body: dict | None = None):
        headers = {"X-Rlhp-Token": TOKEN}
        data = None
        if body is not None:
            data = json.dumps(body).encode()
            headers["Content-Type"] = "application/json"
        for attempt in range(2):  # a keep-alive connection the server closed: open a new one
            if self._conn is None:
                self._conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
            start = time.perf_counter()
            try:
                self._conn.request(method, path, body=data, headers=headers)
                response = self._conn.getresponse()
                payload = response.read()
            except (ConnectionError, http.client.HTTPException):
                self._conn.close()
                self._conn = None
                if attempt:
                    raise
                continue
            self.latency[kind].append(time.perf_counter() - start)
            self.statuses[(kind, response.status)] += 1
            if response.getheader("Connection", "").lower() == "close":
                self._conn.close()
                self._conn = None
            return response.status, payload
        raise AssertionError("unreachable")

    def run(self) -> None:
        try:
            while time.perf_counter() < self.stop_at:
                status, body = self._request("next", "GET", f"/api/next?labeller={self.labeller}")
                if status == 204:
                    return
                if status != 200:
                    self.errors.append(f"next: {status} {body[:200]!r}")
                    return
                query = json.loads(body)
                for clip in query["clips"]:
                    status, _ = self._request("clip", "GET", clip["url"])
                    if status != 200:
                        self.errors.append(f"clip {clip['url']}: {status}")
                answer = str(self.rng.choice(ANSWERS))
                status, body = self._request(
                    "label",
                    "POST",
                    "/api/label",
                    {"query_id": query["query_id"], "judgement": answer, "labeller": self.labeller},
                )
                if status == 200:
                    label = json.loads(body)
                    self.acknowledged.append((label["label_id"], query["query_id"], answer))
                elif status != 409:  # 409: the lease ran out and someone else answered
                    self.errors.append(f"label: {status} {body[:200]!r}")
        except Exception as exc:  # noqa: BLE001 - reported, the benchmark fails
            self.errors.append(f"{type(exc).__name__}: {exc}")
        finally:
            if self._conn is not None:
                self._conn.close()


def percentiles(values: list[float]) -> dict[str, float]:
    ms = np.asarray(values) * 1000
    return {
        "n": int(ms.size),
        "p50_ms": round(float(np.percentile(ms, 50)), 2),
        "p99_ms": round(float(np.percentile(ms, 99)), 2),
        "max_ms": round(float(ms.max()), 2),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--labellers", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--env", default="HalfCheetah-v5")
    ap.add_argument("--segments", type=int, default=60)
    ap.add_argument("--queries", type=int, default=20000)
    ap.add_argument("--steps", type=int, default=50, help="steps per segment (frames per clip)")
    ap.add_argument("--out", default="benchmarks/results")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="rlhp-web-load-") as tmp:
        run_dir = Path(tmp) / "run"
        t0 = time.perf_counter()
        prepare(run_dir, args.env, args.segments, args.queries, args.steps)
        print(f"prepared {args.queries} pairs over {args.segments} rendered clips "
              f"in {time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
        server = subprocess.Popen(
            [sys.executable, "-m", "rlhp.cli", "label", str(run_dir), "--port", "0",
             "--token", TOKEN],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            line = server.stdout.readline() if server.stdout else ""
            port = int(line.rsplit(":", 1)[1].split("/")[0])
            stop_at = time.perf_counter() + args.seconds
            people = [Labeller(f"l{k:02d}", port, stop_at, k) for k in range(args.labellers)]
            start = time.perf_counter()
            for p in people:
                p.start()
            for p in people:
                p.join()
            wall = time.perf_counter() - start
        finally:
            server.terminate()
            server.wait(timeout=60)
        acknowledged = {(lid, qid, ans, p.labeller) for p in people
                        for lid, qid, ans in p.acknowledged}  # fmt: skip
        with Store(run_dir, create=False) as store:
            stored = {(b.id, b.query_id, b.judgement.answer, b.labeller) for b in store.labels()}
    statuses: Counter[tuple[str, int]] = Counter()
    latency: dict[str, list[float]] = defaultdict(list)
    for p in people:
        statuses.update(p.statuses)
        for kind, values in p.latency.items():
            latency[kind].extend(values)
    errors = [e for p in people for e in p.errors]
    server_errors = sum(n for (_, status), n in statuses.items() if status >= 500)
    lost = sorted(acknowledged - stored)
    result = {
        "command": " ".join(["python", *sys.argv]),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "env": args.env,
        "labellers": args.labellers,
        "seconds": round(wall, 1),
        "answers": len(acknowledged),
        "answers_per_second": round(len(acknowledged) / wall, 1),
        "latency": {kind: percentiles(v) for kind, v in latency.items()},
        "statuses": {f"{kind} {status}": n for (kind, status), n in sorted(statuses.items())},
        "server_errors": server_errors,
        "acknowledged_lost": len(lost),
        "stored_labels": len(stored),
        "errors": errors[:20],
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "web_load.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    ok = not errors and not server_errors and not lost
    p99 = result["latency"].get("next", {}).get("p99_ms", float("inf"))
    print(f"next p99 {p99} ms (goal < 100); 5xx {server_errors}; acknowledged but lost "
          f"{len(lost)}; {'OK' if ok and p99 < 100 else 'GOAL NOT MET'}")  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
