"""The labelling server beside connections that ask nothing: idle and slow ones held open.

A run directory with a few pending pairs is served by ``rlhp label`` in its own process. This
process opens ``--idle`` connections that send nothing and ``--slow`` ones that send half a
request header, a byte a second, from ``--addresses`` loopback addresses (127.0.0.2 and up; one
address may hold at most 64 connections, so an attack from one address is capped by that
alone). With them open, a client on 127.0.0.1 sends ``--requests`` valid requests
(``GET /api/status``, each on a new connection, as a browser's first request is) and
measures each one's latency and status. Loopback only; bounded in count and time.

    python benchmarks/slow_clients.py --idle 800 --slow 200 --requests 500
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import json
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from common import machine, serve_label, write_result
from rlhp.store import Store

TOKEN = "slow-clients-benchmark-token"


def _serve(run_dir: Path) -> tuple[subprocess.Popen, int]:
    return serve_label(run_dir, TOKEN)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--idle", type=int, default=800)
    ap.add_argument("--slow", type=int, default=200)
    ap.add_argument("--addresses", type=int, default=20)
    ap.add_argument("--requests", type=int, default=500)
    ap.add_argument("--out", default="runs/slow-clients")
    args = ap.parse_args()
    run_dir = Path(tempfile.mkdtemp(prefix="rlhp-slow-clients-"))
    Store(run_dir).close()
    proc, port = _serve(run_dir)
    held: list[socket.socket] = []
    stop = threading.Event()
    refused = 0
    try:
        for k in range(args.idle + args.slow):
            source = f"127.0.0.{2 + k % args.addresses}"
            try:
                s = socket.create_connection(("127.0.0.1", port), 10, (source, 0))
            except OSError:
                refused += 1
                continue
            if k >= args.idle:
                s.sendall(b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            held.append(s)

        def drip() -> None:  # the slow ones: a byte a second each
            while not stop.wait(1.0):
                for s in held[args.idle :]:
                    with contextlib.suppress(OSError):
                        s.send(b"x")

        threading.Thread(target=drip, daemon=True).start()
        time.sleep(1.0)
        latencies, statuses = [], []
        for _ in range(args.requests):
            started = time.perf_counter()
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
            try:
                conn.request("GET", "/api/status", headers={"X-Rlhp-Token": TOKEN})
                response = conn.getresponse()
                response.read()
                statuses.append(response.status)
            except OSError as exc:
                statuses.append(type(exc).__name__)
            finally:
                conn.close()
            latencies.append(time.perf_counter() - started)
        ms = np.array(latencies) * 1000
        result = {
            "machine": machine(),
            "date": time.strftime("%Y-%m-%d"),
            "idle": args.idle,
            "slow": args.slow,
            "addresses": args.addresses,
            "connections_refused_at_connect": refused,
            "requests": args.requests,
            "ok": sum(1 for s in statuses if s == 200),
            "errors": sum(1 for s in statuses if s != 200),
            "p50_ms": round(float(np.percentile(ms, 50)), 2),
            "p99_ms": round(float(np.percentile(ms, 99)), 2),
            "max_ms": round(float(ms.max()), 2),
            "statuses": sorted({str(s) for s in statuses}),
        }
    finally:
        stop.set()
        for s in held:
            s.close()
        proc.terminate()
        proc.wait(30)
    print(json.dumps(result, indent=2))
    write_result(Path(args.out) / "slow_clients.json", result)


if __name__ == "__main__":
    main()
