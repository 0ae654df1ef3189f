"""Invitations: a link per labeller whose token says who they are (``rlhp invite``).

The run's own token opens the page for whoever has it, and they type their name. An invitation
token opens it for one named labeller: the server, not the client, then decides whose answer a
label is, so nobody with a link can label as someone else. Invitations live in
``RUN_DIR/invitations.json`` as SHA-256 hashes of their tokens (the tokens themselves are only
printed once); a running server picks up new ones at its next request.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import re
import secrets
import threading
import time
from pathlib import Path

from rlhp.core.durable import atomic_write_text
from rlhp.core.errors import RlhpError

FILE = "invitations.json"
VERSION = 1
# A labeller's name as the page accepts it (rlhp.web.server.LABELLER_PATTERN).
NAME = re.compile(r"^[A-Za-z0-9_.@+ -]{1,64}$")


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "replace")).hexdigest()


def invite(run_dir: str | Path, name: str) -> str:
    """A new invitation token for ``name`` (printed once; only its hash is kept)."""
    name = name.strip()
    if not NAME.match(name):
        raise RlhpError(
            f"invalid labeller name {name!r}: 1-64 letters, digits, space and _ . @ + -"
        )
    path = Path(run_dir) / FILE
    if not Path(run_dir).is_dir():
        raise RlhpError(f"no such run directory: {run_dir}")
    data = _read(path)
    token = secrets.token_urlsafe(24)
    data["labellers"].append({"name": name, "token_sha256": _digest(token), "created": time.time()})
    atomic_write_text(path, json.dumps(data, indent=2))
    return token


def _read(path: Path) -> dict:
    if not path.exists():
        return {"version": VERSION, "labellers": []}
    try:
        data = json.loads(path.read_text())
        if not isinstance(data.get("labellers"), list):
            raise ValueError("no labellers list")
    except (OSError, ValueError) as exc:
        raise RlhpError(f"{path}: unreadable invitations ({exc})") from None
    return data


class Invitations:
    """Token → labeller lookups for the server, re-read when the file changes."""

    def __init__(self, run_dir: str | Path) -> None:
        self.path = Path(run_dir) / FILE
        self._lock = threading.Lock()
        self._mtime: float | None = None
        self._by_digest: dict[str, str] = {}

    def labeller(self, token: str) -> str | None:
        """The invited labeller this token belongs to, or ``None``."""
        self._refresh()
        digest = _digest(token)
        for known, name in self._by_digest.items():
            if hmac.compare_digest(known, digest):
                return name
        return None

    def _refresh(self) -> None:
        try:
            mtime = self.path.stat().st_mtime
        except FileNotFoundError:
            mtime = None
        with self._lock:
            if mtime == self._mtime:
                return
            self._mtime = mtime
            data = _read(self.path) if mtime is not None else {"labellers": []}
            self._by_digest = {str(e["token_sha256"]): str(e["name"]) for e in data["labellers"]}


def admitted(offered: list[str], run_token: str, invitations: Invitations) -> str | None | bool:
    """Who the offered tokens (header, then query, then cookie) let in: ``None`` for the run's
    own token (the page asks for a name), an invitation's labeller name, ``False`` for none.
    The first valid token decides, so a page opened with an invitation link is that labeller's
    whatever cookie the browser still has."""
    expected = run_token.encode()
    for candidate in offered:
        if hmac.compare_digest(candidate.encode("utf-8", "replace"), expected):
            return None
        invited = invitations.labeller(candidate)
        if invited is not None:
            return invited
    return False
