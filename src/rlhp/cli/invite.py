"""``rlhp invite``: the command line of :mod:`rlhp.web.invitations`."""

from __future__ import annotations

import argparse

from rlhp.web.invitations import invite


def _invite_command(args: argparse.Namespace) -> int:
    token = invite(args.run_dir, args.name)
    url = f"http://{args.host}:{args.port}/?token={token}" if args.port else f"?token={token}"
    print(f"invitation for {args.name.strip()}: {url}")
    print("(send it to them only; the token is not shown again)")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rlhp invite`` to the CLI."""
    p = subparsers.add_parser(
        "invite",
        help="a labelling link for one named person (their answers are theirs alone)",
        description=(
            "Make an invitation token for NAME on RUN_DIR's labelling page. Whoever opens the "
            "page with it labels as NAME, whatever name the page is sent."
        ),
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run directory")
    p.add_argument("name", metavar="NAME", help="the labeller's name")
    p.add_argument("--host", default="127.0.0.1", help="the page's host, for the printed link")
    p.add_argument("--port", type=int, default=0, help="the page's port (0: print the token only)")
    p.set_defaults(func=_invite_command)
