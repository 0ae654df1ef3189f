"""``rlhp import`` fed broken, hostile and random exports: no traceback, nothing left behind,
memory bounded.

Starting from a valid export of a real run's store (Pendulum-v1 segments, rankings and pairs),
each case is one file under 10 MB: a byte flipped, cut short, a member replaced by random
bytes, a judgement's field replaced by a random JSON value (hypothesis' strategies, seeded), a
ZIP member that expands a thousandfold, or an ``.npz`` of another shape. Each is imported into a
new directory in this process. An import must either succeed or raise ``RlhpError`` (the one
line the CLI prints); anything else is a traceback. After a refused import the directory must
not exist. Peak memory is this process's resident maximum. Prints and writes
``--out/fuzz_import.json``:

    cd benchmarks && python fuzz_import.py --cases 600
"""

from __future__ import annotations

import argparse
import io
import json
import random
import resource
import shutil
import sys
import tempfile
import time
import traceback
import zipfile
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from common import machine, write_result

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from rlhp.core.errors import RlhpError  # noqa: E402
from rlhp.core.judgements import Judgement  # noqa: E402
from rlhp.store import Store  # noqa: E402
from rlhp.store.transfer import export_labels, import_labels  # noqa: E402
from test_web_api import make_run  # noqa: E402  (the tests' run of real segments)

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=20),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


def _valid_export(work: Path) -> Path:
    run = work / "source"
    make_run(run, n_segments=6, n_queries=5)
    with Store(run, create=False) as store:
        for k, query in enumerate(store.pending_queries()):
            answer = ("left", "right", "equal", "incomparable")[k % 4]
            store.add_label(query.id, Judgement.from_answer(answer), f"p{k % 2}")
    return Path(export_labels(run, work / "valid.zip") and work / "valid.zip")


def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def _write(path: Path, members: dict[str, bytes | int]) -> Path:
    """A ZIP of ``members``; a member given as a number is that many spaces, written a MiB at a
    time (so that the fuzzer's own memory does not stand in for the import's)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            if isinstance(data, int):
                with zf.open(name, "w", force_zip64=True) as f:
                    for _ in range(data // (1024 * 1024)):
                        f.write(b" " * (1024 * 1024))
            else:
                zf.writestr(name, data)
    return path


def _case(k: int, valid: Path, out: Path, rng: random.Random) -> tuple[str, Path]:
    raw = valid.read_bytes()
    members: dict[str, bytes | int] = dict(_members(valid))
    kind = k % 7
    if kind == 0:  # one byte flipped anywhere in the file
        data = bytearray(raw)
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        out.write_bytes(bytes(data))
        return "byte flipped", out
    if kind == 1:  # cut short
        out.write_bytes(raw[: rng.randrange(len(raw))])
        return "truncated", out
    if kind == 2:  # a member replaced by random bytes
        name = rng.choice(sorted(members))
        members[name] = rng.randbytes(rng.randrange(1, 4096))
        return f"random {name.split('/')[0]}", _write(out, members)
    if kind == 3:  # a field of one judgement (or of the manifest) replaced by a random value
        lines = members["judgements.jsonl"].splitlines()
        value = _draw(rng)
        if rng.random() < 0.3:
            manifest = json.loads(members["manifest.json"])
            manifest[rng.choice(sorted(manifest))] = value
            members["manifest.json"] = json.dumps(manifest, allow_nan=True).encode()
        else:
            i = rng.randrange(len(lines))
            j = json.loads(lines[i])
            field = rng.choice(sorted(j))
            if field == "query" and rng.random() < 0.5:
                j["query"][rng.choice(sorted(j["query"]))] = value
            else:
                j[field] = value
            lines[i] = json.dumps(j, allow_nan=True).encode()
            members["judgements.jsonl"] = b"\n".join(lines) + b"\n"
        return "random field", _write(out, members)
    if kind == 4:  # a member that expands a thousandfold
        name = rng.choice(
            ["judgements.jsonl", "manifest.json", next(n for n in members if n.endswith(".npz"))]
        )
        members[name] = rng.choice([40, 200, 400]) * 1024 * 1024
        return f"bomb {name.split('/')[0]}", _write(out, members)
    if kind == 5:  # a segment of another shape or type
        name = rng.choice([n for n in members if n.endswith(".npz")])
        buf = io.BytesIO()
        length = rng.randrange(1, 6)
        arrays = {"obs": np.zeros((length, 3)), "actions": np.zeros((rng.randrange(0, 7), 1)),
                  "true_rewards": np.full(length, rng.choice([0.0, np.nan, np.inf])),
                  "env_step": np.array(rng.choice([0, -1, 2**40]))}  # fmt: skip
        if rng.random() < 0.3:
            arrays["obs"] = np.array(["x"] * length)
        np.savez(buf, **arrays)
        members[name] = buf.getvalue()
        return "segment shape", _write(out, members)
    # A judgement line of random JSON altogether.
    lines = members["judgements.jsonl"].splitlines()
    lines[rng.randrange(len(lines))] = json.dumps(_draw(rng), allow_nan=True).encode()
    members["judgements.jsonl"] = b"\n".join(lines) + b"\n"
    return "random line", _write(out, members)


def _draw(rng: random.Random):
    return JSON.example()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=600)
    ap.add_argument("--out", default="../runs/fuzz-import")
    args = ap.parse_args()
    rng = random.Random(7)
    work = Path(tempfile.mkdtemp(prefix="rlhp-fuzz-import-"))
    valid = _valid_export(work)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    outcomes: dict[str, dict[str, int]] = {}
    tracebacks, left_behind, largest = [], 0, 0
    for k in range(args.cases):
        kind, path = _case(k, valid, work / f"case-{k}.zip", rng)
        largest = max(largest, path.stat().st_size)
        target = work / f"run-{k}"
        tally = outcomes.setdefault(kind, {"imported": 0, "refused": 0, "traceback": 0})
        try:
            import_labels(path, target)
            tally["imported"] += 1
        except RlhpError:
            tally["refused"] += 1
            left_behind += target.exists()
        except Exception:  # noqa: BLE001 (what the fuzzing is for)
            tally["traceback"] += 1
            tracebacks.append(f"{kind}: {traceback.format_exc(limit=3)[-600:]}")
        shutil.rmtree(target, ignore_errors=True)
        path.unlink()
    result = {
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "cases": args.cases,
        "largest_input_bytes": largest,
        "tracebacks": len(tracebacks),
        "directories_left_behind": left_behind,
        "rss_mb_before": round(rss_before, 1),
        "rss_mb_peak": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "outcomes": outcomes,
        "first_tracebacks": tracebacks[:5],
    }
    shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(result, indent=2))
    write_result(Path(args.out) / "fuzz_import.json", result)


if __name__ == "__main__":
    main()
