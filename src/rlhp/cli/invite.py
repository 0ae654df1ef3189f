"""``rlhp invite``: a labelling link for one named person; ``--list`` and ``--revoke`` too."""

from __future__ import annotations

import argparse
import time

from rlhp.core.errors import RlhpError
from rlhp.web.invitations import invite, invited, revoke


def _invite_command(args: argparse.Namespace) -> int:
    if args.list:
        if args.name is not None or args.revoke:
            raise RlhpError("--list takes no NAME and no --revoke")
        for name, created in invited(args.run_dir):
            print(f"{name}\tinvited {time.strftime('%Y-%m-%d %H:%M', time.localtime(created))}")
        return 0
    if args.name is None:
        raise RlhpError("give the labeller's NAME (or --list)")
    if args.revoke:
        n = revoke(args.run_dir, args.name)
        print(f"revoked {n} invitation{'s' if n > 1 else ''} of {args.name.strip()}")
        return 0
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
            "page with it labels as NAME, whatever name the page is sent; the run's own token "
            "cannot label as NAME. --revoke takes NAME's invitations back (a running page "
            "refuses them from its next request on); --list shows who is invited."
        ),
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run directory")
    p.add_argument("name", metavar="NAME", nargs="?", default=None, help="the labeller's name")
    p.add_argument("--revoke", action="store_true", help="take NAME's invitations back")
    p.add_argument("--list", action="store_true", help="list the invited labellers")
    p.add_argument("--host", default="127.0.0.1", help="the page's host, for the printed link")
    p.add_argument("--port", type=int, default=0, help="the page's port (0: print the token only)")
    p.set_defaults(func=_invite_command)
