"""The labelling server: a small HTTP server that shows people pairs of clips and stores their answers.

It serves one run directory. Queries come from the store (the trainer puts them there); a query is
leased to one labeller at a time (or to ``k`` at once where ``k`` answers are wanted) and returns
to the pool when its lease expires. Every answer is committed to the store before the response
is sent, so the page never shows the next pair before the last answer is durable.

Endpoints (all need the run's token, as ``?token=``, an ``X-Rlhp-Token`` header, or the cookie
the page sets):

* ``GET /`` — the labelling page; ``GET /static/{app.js,style.css}`` — its script and style.
* ``GET /api/next?labeller=NAME`` — lease the next query for a labeller (``204`` when none).
* ``POST /api/label`` — ``{"query_id", "judgement", "labeller"}``; ``200`` with the stored label.
* ``GET /api/status`` — progress, reward-model accuracy, the policy clip and the instructions.
* ``GET /clips/NAME`` — a rendered clip (only files in ``RUN_DIR/clips/``).
* ``GET /openapi.json`` — the OpenAPI 3 description of the above.

The standard library's :class:`http.server.ThreadingHTTPServer` is enough here: the page is one
labeller's browser (or a few), and the work per request is one SQLite transaction.
"""

from __future__ import annotations

import hmac
import json
import logging
import math
import re
import secrets
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, quote, urlsplit

from rlhp.errors import RlhpError
from rlhp.feedback import TWO_CLIP_ANSWERS, Judgement
from rlhp.inspection import labeller_table
from rlhp.progress import Board
from rlhp.store import (
    AlreadyAnswered,
    InvalidJudgement,
    LabelRejected,
    NotLeased,
    Query,
    Store,
    TooLateToUndo,
    UnknownQuery,
)
from rlhp.web.clips import PRIORITY_AHEAD, PRIORITY_NOW, PRIORITY_POLICY, Clip, ClipRenderer
from rlhp.web.invitations import Invitations

log = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).parent / "static"
INSTRUCTIONS_FILE = "instructions.md"
DEFAULT_INSTRUCTIONS = "Look at the clips and select the one in which better things happen."
MAX_BODY_BYTES = 16 * 1024
MAX_INSTRUCTIONS_BYTES = 20_000
LABELLER_PATTERN = r"^[A-Za-z0-9_.@+ -]{1,64}$"
_LABELLER_RE = re.compile(LABELLER_PATTERN)
_CLIP_NAME_RE = re.compile(r"segment-[0-9]{1,19}(-[0-9a-f]{16})?\.(jpg|json)")
_MAX_SQLITE_INT = 2**63 - 1
TOKEN_HEADER = "X-Rlhp-Token"
# The page shows two clips side by side; queries over more segments wait for another client.
_PAGE_SEGMENTS = 2
# How each of the store's refusals reaches the page.
_REJECTED_STATUS: dict[type[LabelRejected], int] = {
    UnknownQuery: 404,
    InvalidJudgement: 422,
    AlreadyAnswered: 409,
    NotLeased: 409,
    TooLateToUndo: 409,
}
# How long after an answer the page may take it back.
UNDO_SECONDS = 30.0

_STATIC = {
    "app.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
}
# Methods allowed on each path; anything else is 405 (never 501, which is a server error).
_ROUTES: dict[str, tuple[str, ...]] = {
    "/": ("GET",),
    "/index.html": ("GET",),
    "/api/next": ("GET",),
    "/api/label": ("POST",),
    "/api/undo": ("POST",),
    "/api/status": ("GET",),
    "/openapi.json": ("GET",),
}
_SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    # The token travels in the page's URL: never send it on as a referrer.
    "Referrer-Policy": "no-referrer",
    "Content-Security-Policy": (
        "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; "
        "script-src 'self'; connect-src 'self'; frame-ancestors 'none'"
    ),
    "X-Frame-Options": "DENY",
}


class _HttpError(Exception):
    def __init__(self, status: int, message: str, headers: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.headers = headers or {}


class _Response:
    def __init__(
        self,
        status: int,
        body: bytes = b"",
        content_type: str | None = None,
        headers: dict[str, str] | None = None,
    ) -> None:
        self.status = status
        self.body = body
        self.content_type = content_type
        self.headers = headers or {}

    @classmethod
    def json(cls, status: int, payload: Any, headers: dict[str, str] | None = None) -> _Response:
        body = json.dumps(payload, allow_nan=False).encode()
        return cls(
            status, body, "application/json", {"Cache-Control": "no-store", **(headers or {})}
        )


class _HTTPServer(ThreadingHTTPServer):
    daemon_threads = True
    app: LabelServer


class _HTTPServer6(_HTTPServer):
    address_family = socket.AF_INET6


def server_url(host: str, port: int) -> str:
    """``http://HOST:PORT``, an IPv6 host in brackets."""
    bracketed = f"[{host}]" if ":" in host else host
    return f"http://{bracketed}:{port}"


def page_url(host: str, port: int, token: str) -> str:
    """The labelling page's address, token included."""
    return f"{server_url(host, port)}/?token={quote(token)}"


class LabelServer:
    """Serve the labelling page and API of one run directory, in a background thread.

    Args:
        run_dir: the run directory (its store must exist).
        host: address to bind; ``127.0.0.1`` (this machine only) by default. Remote labellers
            need ``0.0.0.0`` (or a public address) and the token.
        port: port to bind; ``0`` picks a free one (see :attr:`port` after construction).
        token: the access token; a random one is generated if not given.
        lease_seconds: how long a query stays with a labeller before it returns to the pool.
        render_ahead: how many pending queries beyond those shown to render ahead of time.
        clip_size: width and height of rendered frames in pixels.
        max_frames: at most this many frames per clip.
        policy_clip_seconds: how often the clip of the current policy is refreshed.

    Example::

        server = LabelServer("runs/Hopper-v5-s0").start()
        print("label at", server.url)
        ...
        server.stop()
    """

    def __init__(
        self,
        run_dir: str | Path,
        host: str = "127.0.0.1",
        port: int = 0,
        token: str | None = None,
        lease_seconds: float = 120.0,
        render_ahead: int = 2,
        clip_size: int = 256,
        max_frames: int = 60,
        policy_clip_seconds: float = 30.0,
    ) -> None:
        if lease_seconds <= 0:
            raise RlhpError(f"lease seconds must be positive, got {lease_seconds}")
        if render_ahead < 0:
            raise RlhpError(f"render-ahead must be at least 0, got {render_ahead}")
        if token is not None and not re.fullmatch(r"[A-Za-z0-9_\-.~]{8,256}", token):
            raise RlhpError("the token must be 8–256 characters of A–Z, a–z, 0–9, _ - . ~")
        self.run_dir = Path(run_dir)
        self.store = Store(self.run_dir, create=False)
        self.board = Board(self.store)
        self.token = token or secrets.token_urlsafe(24)
        self.lease_seconds = float(lease_seconds)
        self.render_ahead = int(render_ahead)
        self.policy_clip_seconds = float(policy_clip_seconds)
        self.renderer = ClipRenderer(
            self.run_dir, self._env_id(), size=clip_size, max_frames=max_frames
        )
        server_class = _HTTPServer6 if ":" in host else _HTTPServer
        try:
            self._httpd = server_class((host, port), _Handler)
        except OSError as exc:
            self.renderer.close()
            self.store.close()
            raise RlhpError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
        self._httpd.app = self
        self.host = host
        self.port = int(self._httpd.server_address[1])
        self._serve_thread: threading.Thread | None = None
        self._ahead_thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self._wake = threading.Event()
        self._policy_clip: Clip | None = None
        self.invitations = Invitations(self.run_dir)
        # Queries whose clips could not be rendered: never leased again by this server.
        self._unshowable: set[int] = set()
        self._policy_asked = 0.0

    # -- lifecycle ----------------------------------------------------------------------------

    @property
    def base_url(self) -> str:
        return server_url(self.host, self.port)

    @property
    def url(self) -> str:
        """The page's address, token included: what a labeller opens."""
        return page_url(self.host, self.port, self.token)

    def start(self) -> LabelServer:
        """Serve in background threads; returns ``self``."""
        if self._serve_thread is not None:
            return self
        self._serve_thread = threading.Thread(
            target=self._httpd.serve_forever, name="rlhp-label-server", daemon=True
        )
        self._serve_thread.start()
        self._ahead_thread = threading.Thread(
            target=self._render_ahead_loop, name="rlhp-render-ahead", daemon=True
        )
        self._ahead_thread.start()
        log.info("labelling page at %s", self.url)
        return self

    def stop(self) -> None:
        """Stop serving, finish the render in hand and close the store."""
        self._stopping.set()
        self._wake.set()
        if self._serve_thread is not None:
            self._httpd.shutdown()
            self._serve_thread.join(timeout=30)
        self._httpd.server_close()
        if self._ahead_thread is not None:
            self._ahead_thread.join(timeout=30)
        self.renderer.close()
        self.store.close()

    def serve_forever(self) -> None:
        """Serve until interrupted (Ctrl-C), then stop."""
        self.start()
        try:
            while not self._stopping.wait(1.0):
                pass
        finally:
            self.stop()

    def __enter__(self) -> LabelServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- clips --------------------------------------------------------------------------------

    def _env_id(self) -> str | None:
        info = self.board.info()
        return info.env_id if info else None

    def _refresh_env_id(self) -> None:
        # The trainer may write env_id after the server started (``rlhp label`` before training).
        if self.renderer.env_id is None:
            self.renderer.env_id = self._env_id()

    def query_clips(self, query: Query) -> list[Clip]:
        """The clips of a query's segments in the order shown, rendering any not ready yet."""
        self._refresh_env_id()
        jobs = [
            self.renderer.submit(segment, PRIORITY_NOW)
            for segment in self.store.get_segments(query.segment_ids)
        ]
        return [job.result(timeout=300) for job in jobs]

    def _render_ahead_loop(self) -> None:
        """Keep the clips of the next pending queries (and of the current policy) rendered."""
        while not self._stopping.is_set():
            try:
                self._render_ahead_once()
            except Exception:
                log.exception("render-ahead failed; trying again")
            self._wake.wait(0.5)
            self._wake.clear()

    def _render_ahead_once(self) -> None:
        self._refresh_env_id()
        wanted = self.render_ahead + self.store.count_live_leases()
        shown = [q for q in self.store.pending_queries() if len(q.segment_ids) == _PAGE_SEGMENTS]
        pending = shown[:wanted]
        if pending:
            ids = [i for q in pending for i in q.segment_ids]
            missing = [i for i in dict.fromkeys(ids) if self.renderer.cached(i) is None]
            for segment in self.store.get_segments(missing):
                self.renderer.submit(segment, PRIORITY_AHEAD)
        now = time.monotonic()
        if now - self._policy_asked >= self.policy_clip_seconds:
            recent = self.store.recent_segments(1)
            if recent:
                self._policy_asked = now
                job = self.renderer.submit(recent[0], PRIORITY_POLICY)
                job.add_done_callback(self._set_policy_clip)

    def _set_policy_clip(self, job: Any) -> None:
        if not job.cancelled() and job.exception() is None:
            clip = job.result()
            if self._policy_clip is None or clip.segment_id >= self._policy_clip.segment_id:
                self._policy_clip = clip

    # -- what the API answers -----------------------------------------------------------------

    def instructions(self) -> str:
        """The labeller's instructions: ``RUN_DIR/instructions.md`` if present, else the preset's."""
        return page_instructions(self.run_dir, self._env_id())

    def status(self, labeller: str | None = None) -> dict[str, Any]:
        """Progress of the run as the page shows it."""
        model = self.store.latest_model()
        reward_model = None
        if model is not None:
            accuracy = model["metrics"].get("val_accuracy")
            # NaN (too few held-out labels, or all of them "equal") is no number to JSON.
            finite = accuracy is not None and math.isfinite(float(accuracy))
            reward_model = {
                "version": model["version"],
                "n_labels": model["n_labels"],
                "val_accuracy": float(accuracy) if finite else None,
            }
        clip = self._policy_clip
        info = self.board.info()
        return {
            "env_id": info.env_id if info else None,
            "labels": self.store.count_labels(),
            "your_labels": None if labeller is None else self.store.count_labels_by(labeller),
            "labels_due": self.board.labels_due(),
            "labels_budget": info.labels_budget if info else None,
            "env_steps": self.board.policy().env_steps,
            "pending_queries": self.store.count_queries("pending"),
            "active_leases": self.store.count_live_leases(),
            "reward_model": reward_model,
            "policy_clip": None if clip is None else clip.to_json(),
            "instructions": self.instructions(),
            "lease_seconds": self.lease_seconds,
            "labellers": labeller_table(self.store, model),
        }

    def next_query(self, labeller: str) -> dict[str, Any] | None:
        """Lease the next query for ``labeller`` with its two clips, or ``None`` if there is none.

        A query whose clips cannot be rendered is given back and left out from then on (logged
        once), and the next one is tried: the page never waits on a query it cannot show.
        """
        while True:
            query = self.store.lease_query(
                labeller, self.lease_seconds, n_segments=_PAGE_SEGMENTS, exclude=self._unshowable
            )
            self._wake.set()
            if query is None:
                return None
            try:
                left, right = self.query_clips(query)
                break
            except Exception:
                log.exception("cannot render the clips of query %d; leaving it out", query.id)
                self._unshowable.add(query.id)
                self.store.release_lease(query.id, labeller)
        # The lease runs from when the clips are ready, not from before they were rendered.
        self.store.renew_lease(query.id, labeller, self.lease_seconds)
        return {
            "query_id": query.id,
            "left": left.to_json(),
            "right": right.to_json(),
            "answers_wanted": query.answers_wanted,
            "lease_seconds": self.lease_seconds,
        }


def page_instructions(run_dir: Path, env_id: str | None) -> str:
    """``RUN_DIR/instructions.md`` if present, else the task preset's, else the default."""
    custom = run_dir / INSTRUCTIONS_FILE
    if custom.is_file():
        with open(custom, encoding="utf-8", errors="replace") as f:
            return f.read(MAX_INSTRUCTIONS_BYTES).strip()
    if env_id:
        from rlhp.presets import get_preset

        try:
            return get_preset(env_id).instructions
        except RlhpError:
            pass
    return DEFAULT_INSTRUCTIONS


def _check_labeller(value: Any) -> str:
    if not isinstance(value, str) or not _LABELLER_RE.fullmatch(value):
        raise _HttpError(
            422, "labeller must be 1–64 characters of letters, digits, space and _ . @ + -"
        )
    return value


def _parse_label(body: bytes) -> tuple[int, Judgement, str]:
    try:
        data = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise _HttpError(400, "the body must be JSON") from None
    if not isinstance(data, dict):
        raise _HttpError(422, "the body must be a JSON object")
    unknown = set(data) - {"query_id", "judgement", "labeller"}
    if unknown:
        raise _HttpError(422, f"unknown fields: {', '.join(sorted(unknown))}")
    query_id = data.get("query_id")
    if type(query_id) is not int or not 1 <= query_id <= _MAX_SQLITE_INT:
        raise _HttpError(422, "query_id must be a positive integer")
    answer = data.get("judgement")
    if not isinstance(answer, str) or answer not in TWO_CLIP_ANSWERS:
        raise _HttpError(422, f"judgement must be one of {', '.join(TWO_CLIP_ANSWERS)}")
    return query_id, Judgement.from_answer(answer), _check_labeller(data.get("labeller"))


def _rejected_status(exc: LabelRejected) -> int:
    for kind, status in _REJECTED_STATUS.items():
        if isinstance(exc, kind):
            return status
    return 409


class _Handler(BaseHTTPRequestHandler):
    server: _HTTPServer
    server_version = "rlhp"
    sys_version = ""
    protocol_version = "HTTP/1.1"
    # A client that sends nothing for this long loses its connection (and thread).
    timeout = 30

    @property
    def app(self) -> LabelServer:
        return self.server.app

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s %s", self.address_string(), format % args)

    # -- dispatch -----------------------------------------------------------------------------

    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def __getattr__(self, name: str) -> Any:
        # Any other method (PUT, DELETE, even made-up ones) is routed too, to get a 405 or a
        # 404 instead of the base class's 501, which would be a server error.
        if name.startswith("do_"):
            return lambda: self._dispatch(self.command)
        raise AttributeError(name)

    def _dispatch(self, method: str) -> None:
        self._body_read = False
        try:
            response = self._route(method)
        except _HttpError as exc:
            response = _Response.json(exc.status, {"error": str(exc)}, exc.headers)
        except Exception:
            log.exception("error answering %s %s", method, self.path)
            response = _Response.json(500, {"error": "internal error (see the server's log)"})
        self._send(response, method)

    def _send(self, response: _Response, method: str) -> None:
        self.send_response(response.status)
        for name, value in {**_SECURITY_HEADERS, **response.headers}.items():
            self.send_header(name, value)
        if response.content_type is not None:
            self.send_header("Content-Type", response.content_type)
        self.send_header("Content-Length", str(len(response.body)))
        if self.headers.get("Content-Length", "0").strip() not in ("", "0") and not getattr(
            self, "_body_read", False
        ):
            # An unread request body would be taken for the next request: close instead.
            self.close_connection = True
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        if method != "HEAD" and response.body:
            self.wfile.write(response.body)

    def _route(self, method: str) -> _Response:
        parts = urlsplit(self.path)
        path = parts.path
        query = parse_qs(parts.query, keep_blank_values=True)
        # None: the run's token (the page asks for a name); a name: an invitation's labeller.
        self._invited = self._authorise(query)
        if path.startswith("/clips/"):
            allowed: tuple[str, ...] = ("GET",)
        elif path.startswith("/static/"):
            allowed = ("GET",)
        elif path in _ROUTES:
            allowed = _ROUTES[path]
        else:
            raise _HttpError(404, f"no such page: {path}")
        if method not in allowed:
            raise _HttpError(405, f"{method} is not allowed here", {"Allow": ", ".join(allowed)})
        if path in ("/", "/index.html"):
            return self._page(query)
        if path.startswith("/static/"):
            return self._static(path.removeprefix("/static/"))
        if path.startswith("/clips/"):
            return self._clip(path.removeprefix("/clips/"))
        if path == "/openapi.json":
            from rlhp.web.openapi import openapi_spec

            return _Response.json(200, openapi_spec())
        if path == "/api/status":
            labeller = self._invited or self._one(query, "labeller")
            if labeller is not None:
                _check_labeller(labeller)
            return _Response.json(200, {**self.app.status(labeller), "you": self._invited})
        if path == "/api/next":
            # An invitation decides who labels, whatever name the page sends.
            labeller = self._invited or _check_labeller(self._one(query, "labeller"))
            found = self.app.next_query(labeller)
            if found is None:
                return _Response(204, headers={"Cache-Control": "no-store"})
            return _Response.json(200, found)
        if path == "/api/undo":
            return self._undo()
        return self._label()

    @staticmethod
    def _one(query: dict[str, list[str]], name: str) -> str | None:
        values = query.get(name)
        return values[-1] if values else None

    # -- access -------------------------------------------------------------------------------

    def _cookie_name(self) -> str:
        # Cookies are shared between the ports of a host: one name per server.
        return f"rlhp_token_{self.app.port}"

    def _authorise(self, query: dict[str, list[str]]) -> str | None:
        """Check the request's token: ``None`` for the run's own, the labeller's name for an
        invitation's (:mod:`rlhp.web.invitations`); 401 for anything else."""
        offered = [self.headers.get(TOKEN_HEADER)]
        offered.extend(query.get("token", []))
        cookie = self.headers.get("Cookie", "")
        for part in cookie.split(";"):
            name, _, value = part.strip().partition("=")
            if name == self._cookie_name():
                offered.append(value)
        expected = self.app.token.encode()
        for candidate in offered:
            if candidate and hmac.compare_digest(candidate.encode("utf-8", "replace"), expected):
                return None
        for candidate in offered:
            invited = self.app.invitations.labeller(candidate) if candidate else None
            if invited is not None:
                return invited
        raise _HttpError(401, "a valid access token is needed (open the URL the run printed)")

    # -- pages and files ----------------------------------------------------------------------

    def _page(self, query: dict[str, list[str]]) -> _Response:
        body = (STATIC_DIR / "index.html").read_bytes()
        headers = {"Cache-Control": "no-store"}
        if self._one(query, "token"):
            headers["Set-Cookie"] = (
                f"{self._cookie_name()}={self.app.token}; Path=/; HttpOnly; SameSite=Strict"
            )
        return _Response(200, body, "text/html; charset=utf-8", headers)

    def _static(self, name: str) -> _Response:
        # Only the files named in _STATIC exist; no other path can reach the disk.
        if name not in _STATIC:
            raise _HttpError(404, "no such file")
        return _Response(200, (STATIC_DIR / name).read_bytes(), _STATIC[name])

    def _clip(self, name: str) -> _Response:
        if not _CLIP_NAME_RE.fullmatch(name):
            raise _HttpError(404, "no such clip")
        clips_dir = self.app.renderer.clips_dir.resolve()
        path = (clips_dir / name).resolve()
        if path.parent != clips_dir or not path.is_file():
            raise _HttpError(404, "no such clip")
        kind = "image/jpeg" if name.endswith(".jpg") else "application/json"
        # A sprite's name is its segment's id and content digest: what it names never changes.
        headers = {"Cache-Control": "private, max-age=86400, immutable"}
        return _Response(200, path.read_bytes(), kind, headers)

    # -- answers ------------------------------------------------------------------------------

    def _read_body(self) -> bytes:
        if self.headers.get("Transfer-Encoding"):
            raise _HttpError(411, "send the body with a Content-Length, not chunked")
        length_text = self.headers.get("Content-Length")
        if length_text is None:
            raise _HttpError(411, "a Content-Length is needed")
        try:
            length = int(length_text)
        except ValueError:
            raise _HttpError(400, "bad Content-Length") from None
        if length < 0:
            raise _HttpError(400, "bad Content-Length")
        if length > MAX_BODY_BYTES:
            raise _HttpError(413, f"the body is larger than {MAX_BODY_BYTES} bytes")
        self._body_read = True
        return self.rfile.read(length)

    def _undo(self) -> _Response:
        body = self._read_body()
        if self.headers.get("Content-Type", "").split(";")[0].strip().lower() != "application/json":
            raise _HttpError(415, "send the request as application/json")
        try:
            data = json.loads(body.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            raise _HttpError(400, "the body must be JSON") from None
        if not isinstance(data, dict) or set(data) - {"label_id", "labeller"}:
            raise _HttpError(422, "send {label_id, labeller}")
        label_id = data.get("label_id")
        if type(label_id) is not int or not 1 <= label_id <= _MAX_SQLITE_INT:
            raise _HttpError(422, "label_id must be a positive integer")
        labeller = self._invited or _check_labeller(data.get("labeller"))
        try:
            query_id = self.app.store.undo_label(
                label_id, labeller, UNDO_SECONDS, self.app.lease_seconds
            )
        except LabelRejected as exc:
            raise _HttpError(_rejected_status(exc), str(exc)) from None
        self.app._wake.set()
        return _Response.json(200, {"label_id": label_id, "query_id": query_id})

    def _label(self) -> _Response:
        body = self._read_body()
        content_type = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if content_type != "application/json":
            # Also what keeps other sites' forms from posting answers with the cookie.
            raise _HttpError(415, "send the answer as application/json")
        query_id, judgement, labeller = _parse_label(body)
        labeller = self._invited or labeller
        try:
            label = self.app.store.add_label(query_id, judgement, labeller, require_lease=True)
        except LabelRejected as exc:
            raise _HttpError(_rejected_status(exc), str(exc)) from None
        self.app._wake.set()
        return _Response.json(
            200,
            {
                "label_id": label.id,
                "query_id": label.query_id,
                "judgement": label.judgement.answer,
                "labeller": label.labeller,
                "created": label.created,
            },
        )


def serve(run_dir: str | Path, **kwargs: Any) -> None:
    """Serve ``run_dir`` until Ctrl-C, printing the page's address (what ``rlhp label`` does)."""
    server = LabelServer(run_dir, **kwargs)
    print(f"labelling page: {server.url}", flush=True)
    if server.host not in ("127.0.0.1", "localhost", "::1"):
        print("anyone who can reach this address and has the token can label", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("labelling page stopped", flush=True)
