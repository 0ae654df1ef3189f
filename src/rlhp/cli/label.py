"""``rlhp label RUN_DIR``: serve the labelling page of an existing run."""

from __future__ import annotations

import argparse

from rlhp.core.errors import RlhpError
from rlhp.core.options import environment
from rlhp.readers.inspection import format_status, run_status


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
    p.add_argument(
        "--status", action="store_true",
        help="print the run's labelling status (labels, each labeller's count, agreement and "
        "estimated reliability) and exit, as `rlhp status RUN_DIR` does",
    )  # fmt: skip
    p.set_defaults(func=_label)


def _label(args: argparse.Namespace) -> int:
    if args.status:
        print(format_status(run_status(args.run_dir)))
        return 0
    # Deferred: the web stack (FastAPI, uvicorn) is loaded only by the command that serves.
    from rlhp.web.server import serve

    serve(args.run_dir, host=args.host, port=args.port, token=_token(args),
          lease_seconds=args.lease_seconds)  # fmt: skip
    return 0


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
