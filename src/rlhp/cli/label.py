"""``rlhp label RUN_DIR``: serve the labelling page of an existing run."""

from __future__ import annotations

import argparse

from rlhp.cli.args import add_clip_processes_argument
from rlhp.core.errors import RlhpError
from rlhp.core.options import environment
from rlhp.readers.api import open_run
from rlhp.readers.inspection import format_status, run_status
from rlhp.store import Store
from rlhp.web.clips import CLIP_PROCESSES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``label`` subcommand."""
    p = subparsers.add_parser(
        "label",
        help="serve the labelling page of a run (compare clips, give judgements)",
        description=(
            "Serve the web page on which people compare (or rank) clips of RUN_DIR's agent. "
            "Open the printed URL (it carries the access token) in a browser; where the output "
            "is not a terminal, the URL with its token is in RUN_DIR/page.url."
        ),
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run directory")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (0.0.0.0: all)")
    p.add_argument("--port", type=int, default=8000, help="port to bind (0: any free)")
    p.add_argument(
        "--token-file", default=None, metavar="FILE",
        help="read the access token from FILE (or set RLHP_TOKEN; default: a new random one). "
        "Not on the command line, which every user of the machine can read",
    )  # fmt: skip
    p.add_argument("--token", default=None, help=argparse.SUPPRESS)  # refused: see _token
    p.add_argument(
        "--lease-seconds", type=float, default=120.0,
        help="how long a pair stays with one labeller before it returns to the pool",
    )  # fmt: skip
    add_clip_processes_argument(p, CLIP_PROCESSES)
    p.add_argument(
        "--status", action="store_true",
        help="print the run's labelling status (labels, each labeller's count, agreement and "
        "estimated reliability) and exit, as `rlhp status RUN_DIR` does",
    )  # fmt: skip
    p.add_argument(
        "--gold", action="append", default=[], metavar="QUERY=ANSWER",
        help="mark query QUERY's answer as known (left or right; none unmarks it) and exit: "
        "each labeller's answers to it are checked against it (--status shows how many they "
        "got right) and the crowd model takes it as the truth. Repeat for several",
    )  # fmt: skip
    p.add_argument(
        "--gold-from", default=None, metavar="LABELLER",
        help="mark every two-clip query LABELLER answered left or right (you, labelling on the "
        "page under your name) as gold, with their answer, and exit",
    )  # fmt: skip
    p.set_defaults(func=_label)


def _label(args: argparse.Namespace) -> int:
    if args.gold or args.gold_from:
        _mark_gold(args.run_dir, args.gold, args.gold_from)
        if not args.status:
            return 0
    if args.status:
        print(format_status(run_status(args.run_dir)))
        return 0
    # Deferred: the web stack (FastAPI, uvicorn) is loaded only by the command that serves.
    from rlhp.web.server import serve

    serve(args.run_dir, host=args.host, port=args.port, token=_token(args),
          lease_seconds=args.lease_seconds, clip_processes=args.clip_processes)  # fmt: skip
    return 0


def _mark_gold(run_dir: str, marks: list[str], labeller: str | None = None) -> None:
    """Record ``QUERY=ANSWER`` marks (and ``labeller``'s answers) in the run's store, all or
    none (each checked first)."""
    parsed: list[tuple[int, str | None]] = []
    for mark in marks:
        key, sep, said = mark.partition("=")
        key, said = key.strip(), said.strip().lower()
        if not sep or not key.isascii() or not key.isdigit():
            raise RlhpError(f"--gold {mark}: give QUERY=ANSWER, e.g. --gold 12=left")
        if said not in ("left", "right", "none"):
            raise RlhpError(f"--gold {mark}: the answer is left, right or none")
        parsed.append((int(key), None if said == "none" else said))
    rundir, _ = open_run(run_dir)
    with Store(rundir.root, create=False) as store:
        if labeller is not None:
            theirs = [lab for lab in store.labels() if lab.labeller == labeller]
            if not theirs:
                raise RlhpError(f"--gold-from {labeller}: {run_dir} has no label by {labeller}")
            parsed += [
                (lab.query_id, lab.judgement.answer)
                for lab in theirs
                if lab.judgement.answer in ("left", "right")
            ]
        for query, _answer in parsed:  # checked before any is written
            found = store.get_query(query)
            if found is None:
                raise RlhpError(f"--gold {query}=…: {run_dir} has no query {query}")
            if len(found.segment_ids) != 2:
                raise RlhpError(
                    f"--gold {query}=…: query {query} shows {len(found.segment_ids)} clips; "
                    "a gold answer is for a query of two"
                )
        for query, answer in parsed:
            store.set_gold_answer(query, answer)
    print(f"{len(parsed)} gold answer(s) recorded in {run_dir}")


def _token(args: argparse.Namespace) -> str | None:
    """The token from ``--token-file`` or ``RLHP_TOKEN`` (``None``: the server makes one)."""
    if args.token is not None:
        raise RlhpError(
            "--token puts the token where every user of this machine can read it (ps); "
            "give it in RLHP_TOKEN or --token-file FILE"
        )
    if args.token_file is not None:
        try:
            with open(args.token_file, encoding="utf-8", errors="replace") as fh:
                token = fh.read(1024).strip()
        except OSError as exc:
            raise RlhpError(
                f"--token-file: cannot read {args.token_file}: {exc.strerror}"
            ) from None
        if not token:
            raise RlhpError(f"--token-file {args.token_file} is empty")
        return token
    return environment("RLHP_TOKEN") or None
