"""The labelling API fuzzed from its own OpenAPI description (schemathesis), with the run's
token and without: every generated request must get an answer other than 5xx.

A run directory with real segments and pending pairs is served in this process on loopback;
schemathesis (``st``, from the test extras) reads ``/openapi.json`` and generates requests from
it: the documented examples, the boundaries of every parameter (coverage) and random ones
(fuzzing). Prints and writes ``--out/fuzz_api.json``: the test cases generated, and the result
of the ``not_a_server_error`` check, for each of the two runs.

    cd benchmarks && python fuzz_api.py --max-examples 1000
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from common import machine, write_result

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from rlhp.web.server import LabelServer  # noqa: E402
from test_web_api import TOKEN, make_run  # noqa: E402  (the tests' run of real segments)


def fuzz(base_url: str, token: str | None, max_examples: int, cwd: Path) -> dict:
    st = shutil.which("st") or str(Path(sys.executable).with_name("st"))
    # The description itself needs the token: it is read once, with it, into a file.
    request = urllib.request.Request(f"{base_url}/openapi.json", headers={"X-Rlhp-Token": TOKEN})
    with urllib.request.urlopen(request, timeout=30) as response:
        (cwd / "openapi.json").write_bytes(response.read())
    command = [st, "run", str(cwd / "openapi.json"), "--url", base_url,
               "--checks", "not_a_server_error",
               "--max-examples", str(max_examples), "--seed", "1", "--workers", "1",
               "--phases", "examples,coverage,fuzzing", "--no-color"]  # fmt: skip
    if token is not None:
        command[3:3] = ["--header", f"X-Rlhp-Token: {token}"]
    started = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, cwd=cwd, timeout=1800,
                          env={**os.environ, "SCHEMATHESIS_TELEMETRY": "false"})  # fmt: skip
    counts = re.search(r"(\d+) generated, (\d+) passed(?:, (\d+) failed)?", done.stdout)
    return {
        "token": token is not None,
        "generated": int(counts.group(1)) if counts else None,
        "passed": int(counts.group(2)) if counts else None,
        "failed": int(counts.group(3) or 0) if counts else None,
        "exit_code": done.returncode,
        "seconds": round(time.monotonic() - started, 1),
        "tail": done.stdout[-1500:] if done.returncode else "",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-examples", type=int, default=1000)
    ap.add_argument("--out", default="../runs/fuzz-api")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="rlhp-fuzz-"))
    make_run(work / "run", n_queries=20)
    server = LabelServer(work / "run", token=TOKEN, clip_size=64).start()
    try:
        runs = [fuzz(server.base_url, t, args.max_examples, work) for t in (TOKEN, None)]
    finally:
        server.stop()
    result = {"machine": machine(), "date": time.strftime("%Y-%m-%d"),
              "max_examples": args.max_examples, "runs": runs}  # fmt: skip
    print(json.dumps(result, indent=2))
    write_result(Path(args.out) / "fuzz_api.json", result)


if __name__ == "__main__":
    main()
