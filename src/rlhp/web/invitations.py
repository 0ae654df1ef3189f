"""Invitations: a link per labeller whose token says who they are (``rlhp invite``).

The run's own token opens the page for whoever has it, and they type their name. An invitation
token opens it for one named labeller: the server, not the client, then decides whose answer a
label is, so nobody with a link can label as someone else. Invitations live in
``RUN_DIR/invitations.json`` as SHA-256 hashes of their tokens (the tokens themselves are only
printed once); a running server picks up new ones at its next request.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import hmac
import json
import logging
import re
import secrets
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from rlhp.core.durable import atomic_write_text
from rlhp.core.errors import RlhpError

FILE = "invitations.json"
# Held while the file is read and rewritten (rlhp invite, rlhp invite --revoke).
LOCK_FILE = "invitations.lock"
VERSION = 1
# A labeller's name as the page accepts it (rlhp.web.server.LABELLER_PATTERN).
NAME = re.compile(r"^[A-Za-z0-9_.@+ -]{1,64}$")


# A stored token hash: SHA-256 in hex.
DIGEST = re.compile(r"^[0-9a-f]{64}$")
log = logging.getLogger(__name__)
_UNREAD = object()


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "replace")).hexdigest()


@contextlib.contextmanager
def _locked(run_dir: Path) -> Iterator[None]:
    """The invitations' read-modify-write, one at a time (two ``rlhp invite`` at once both keep
    their invitation). A lock of its own: a training run holds the run's lock meanwhile."""
    with open(run_dir / LOCK_FILE, "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _run_dir(run_dir: str | Path) -> Path:
    root = Path(run_dir)
    if not root.is_dir():
        raise RlhpError(f"no such run directory: {run_dir}")
    return root


def _valid_name(name: str) -> str:
    name = name.strip()
    if not NAME.match(name):
        raise RlhpError(
            f"invalid labeller name {name!r}: 1-64 letters, digits, space and _ . @ + -"
        )
    return name


def invite(run_dir: str | Path, name: str) -> str:
    """A new invitation token for ``name`` (printed once; only its hash is kept)."""
    name = _valid_name(name)
    root = _run_dir(run_dir)
    with _locked(root):
        data = _read(root / FILE)
        token = secrets.token_urlsafe(24)
        entry = {"name": name, "token_sha256": _digest(token), "created": time.time()}
        data["labellers"].append(entry)
        atomic_write_text(root / FILE, json.dumps(data, indent=2))
    return token


def revoke(run_dir: str | Path, name: str) -> int:
    """Take back every invitation of ``name``; returns how many there were (a running server
    refuses their tokens from its next request on)."""
    name = _valid_name(name)
    root = _run_dir(run_dir)
    with _locked(root):
        data = _read(root / FILE)
        kept = [e for e in data["labellers"] if e["name"] != name]
        gone = len(data["labellers"]) - len(kept)
        if gone:
            data["labellers"] = kept
            atomic_write_text(root / FILE, json.dumps(data, indent=2))
    if not gone:
        raise RlhpError(f"{name!r} has no invitation to {root}")
    return gone


def invited(run_dir: str | Path) -> list[tuple[str, float]]:
    """Each invitation: the labeller's name and when it was made (the tokens are not kept)."""
    data = _read(_run_dir(run_dir) / FILE)
    return [(e["name"], float(e.get("created", 0.0))) for e in data["labellers"]]


def _read(path: Path) -> dict:
    """The invitations file, checked entry by entry; :class:`RlhpError` if any is not as
    ``rlhp invite`` writes it."""
    if not path.exists():
        return {"version": VERSION, "labellers": []}
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or not isinstance(data.get("labellers"), list):
            raise ValueError("no labellers list")
        for k, entry in enumerate(data["labellers"]):
            if not isinstance(entry, dict):
                raise ValueError(f"entry {k} is not an object")
            name, digest = entry.get("name"), entry.get("token_sha256")
            if not isinstance(name, str) or not NAME.match(name):
                raise ValueError(f"entry {k} has no valid name")
            if not isinstance(digest, str) or not DIGEST.match(digest):
                raise ValueError(f"entry {k} ({name}) has no valid token_sha256")
            created = entry.get("created", 0.0)
            if isinstance(created, bool) or not isinstance(created, int | float):
                raise ValueError(f"entry {k} ({name}) has no valid created time")
    except (OSError, ValueError) as exc:
        raise RlhpError(f"{path}: unreadable invitations ({exc})") from None
    return data


class Invitations:
    """Token → labeller lookups for the server, re-read when the file changes.

    Fail-closed: while the file cannot be read (a syntax error from a hand edit, say), no
    invitation admits anyone, and every request tries the file again; the run's own token
    still works."""

    def __init__(self, run_dir: str | Path) -> None:
        self.path = Path(run_dir) / FILE
        self._lock = threading.Lock()
        # What the file was when last read (inode, mtime, size); never read or unreadable: _UNREAD.
        self._seen: object = _UNREAD
        self._by_digest: dict[str, str] = {}

    def labeller(self, token: str) -> str | None:
        """The invited labeller this token belongs to, or ``None``."""
        self._refresh()
        digest = _digest(token)
        for known, name in self._by_digest.items():
            if hmac.compare_digest(known, digest):
                return name
        return None

    def names(self) -> set[str]:
        """The names that invitations speak for (the run's token may not label as them)."""
        self._refresh()
        return set(self._by_digest.values())

    def _refresh(self) -> None:
        try:
            st = self.path.stat()
            seen: tuple[int, int, int] | None = (st.st_ino, st.st_mtime_ns, st.st_size)
        except FileNotFoundError:
            seen = None
        with self._lock:
            if seen == self._seen:
                return
            try:
                data = _read(self.path) if seen is not None else {"labellers": []}
            except RlhpError as exc:
                log.error("%s; no invitation admits anyone until it is mended", exc)
                self._by_digest, self._seen = {}, _UNREAD
                return
            self._by_digest = {e["token_sha256"]: e["name"] for e in data["labellers"]}
            self._seen = seen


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
