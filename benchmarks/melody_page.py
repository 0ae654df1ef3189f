"""How fast the labelling page serves melody clips, and how big a clip is.

A run directory with ``--pairs`` queries over clips of the random policy's melodies is served by
``rlhp label``; a client asks for each pair in turn (``/api/next``: the server renders both
clips, piano roll and sound, unless it rendered them ahead) and fetches both WAVs and sprites,
as the page does, answering each pair so that the next one comes. Timed per pair; then every
clip file is fetched again, now cached.

    python benchmarks/melody_page.py --pairs 60 --out benchmarks/results/melody-page.json
"""

from __future__ import annotations

import argparse
import http.client
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import machine, serve_label, write_result

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
from rlhp.envs.melody import ENV_ID, PHRASE  # noqa: E402
from rlhp.envs.presets import get_preset  # noqa: E402
from rlhp.store import Store  # noqa: E402
from segment_helpers import step_segment  # noqa: E402

TOKEN = "melody-page-benchmark-token"


def prepare(run_dir: Path, pairs: int) -> None:
    env = get_preset(ENV_ID).make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    segments = []
    for k in range(2 * pairs):
        if k % 2 == 0:
            env.reset(seed=k)
        segments.append(step_segment(env, PHRASE, env_step=k * PHRASE))
    env.close()
    with Store(run_dir) as store:
        store.set_meta("env_id", ENV_ID)
        ids = store.add_segments(segments)
        store.add_queries([(ids[2 * q], ids[2 * q + 1]) for q in range(pairs)], None, "random",
                          2 * pairs * PHRASE, 1)  # fmt: skip


def get(conn: http.client.HTTPConnection, path: str) -> tuple[int, bytes]:
    conn.request("GET", path, headers={"X-Rlhp-Token": TOKEN})
    response = conn.getresponse()
    return response.status, response.read()


def percentiles(values: list[float]) -> dict[str, float]:
    ms = np.array(values) * 1000
    return {"p50_ms": round(float(np.percentile(ms, 50)), 1),
            "p99_ms": round(float(np.percentile(ms, 99)), 1),
            "max_ms": round(float(ms.max()), 1)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=60)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="rlhp-melody-page-") as tmp:
        run_dir = Path(tmp) / "run"
        prepare(run_dir, args.pairs)
        server, port = serve_label(run_dir, TOKEN)
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=600)
            pair_seconds, sizes, files = [], {"wav": [], "jpg": []}, []
            for _ in range(args.pairs):
                started = time.perf_counter()
                status, body = get(conn, "/api/next?labeller=bench")
                assert status == 200, status
                query = json.loads(body)
                for clip in query["clips"]:
                    for url, kind in ((clip["sound_url"], "wav"), (clip["url"], "jpg")):
                        status, data = get(conn, url)
                        assert status == 200, (status, url)
                        sizes[kind].append(len(data))
                        files.append(url)
                pair_seconds.append(time.perf_counter() - started)
                answer = json.dumps({"query_id": query["query_id"], "judgement": "left",
                                     "labeller": "bench"}).encode()  # fmt: skip
                conn.request(
                    "POST",
                    "/api/label",
                    answer,
                    {"X-Rlhp-Token": TOKEN, "Content-Type": "application/json"},
                )
                conn.getresponse().read()
            cached = []
            for url in files:
                started = time.perf_counter()
                status, _ = get(conn, url)
                cached.append(time.perf_counter() - started)
            conn.close()
        finally:
            server.terminate()
            server.wait(timeout=30)
    result = {
        "benchmark": "melody_page",
        "command": "python " + " ".join(sys.argv),
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "pairs": args.pairs,
        "next_pair_with_both_clips": percentiles(pair_seconds),
        "cached_clip_file": percentiles(cached),
        "wav_bytes": int(np.median(sizes["wav"])),
        "sprite_bytes": int(np.median(sizes["jpg"])),
    }
    print(json.dumps(result, indent=2))
    write_result(args.out, result)


if __name__ == "__main__":
    main()
