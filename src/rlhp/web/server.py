"""The labelling server: shows people clips of the agent's behaviour and stores their answers.

It serves one run directory. Queries come from the store (the trainer puts them there); a query is
leased to one labeller at a time (or to ``k`` at once where ``k`` answers are wanted) and returns
to the pool when its lease expires. Every answer is committed to the store before the response
is sent, so the page never shows the next query before the last answer is durable.

Endpoints (all need the run's token, as ``?token=``, an ``X-Rlhp-Token`` header, or the cookie
the page sets; an invitation's token stands for its labeller):

* ``GET /`` — the labelling page; ``GET /static/{app.js,style.css}`` — its script and style.
* ``GET /api/next?labeller=NAME`` — lease the next query (two clips or more; ``204`` when none).
* ``POST /api/label`` — ``{"query_id", "labeller", "judgement" | "ranking"}``; the stored label.
* ``POST /api/undo`` — ``{"label_id", "labeller"}``: take back your answer within 30 s.
* ``GET /api/status`` — progress, reward-model accuracy, labellers, the policy clip, instructions.
* ``GET /clips/NAME`` — a rendered clip (only files in ``RUN_DIR/clips/``).
* ``GET /openapi.json`` — the OpenAPI 3 description, generated from the API's models.

The HTTP layer is FastAPI (:mod:`rlhp.web.app`) on uvicorn: one event loop holds the
connections, so slow or idle clients cost no thread; handlers run in a bounded thread pool;
uvicorn caps concurrent connections (``503`` beyond :data:`MAX_CONNECTIONS`) and closes idle
keep-alive connections after :data:`KEEP_ALIVE_SECONDS`.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import re
import resource
import secrets
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any
from urllib.parse import quote

import gymnasium as gym
import numpy as np
import uvicorn

from rlhp.config import run_preset
from rlhp.core.durable import atomic_write_text
from rlhp.core.errors import RlhpError
from rlhp.envs.presets import get_preset
from rlhp.reward.reliability import labeller_table
from rlhp.store import Query, Store
from rlhp.store.labels import LABELLING_SECONDS
from rlhp.store.notices import Notices
from rlhp.store.rundir import RunDir
from rlhp.web.app import MAX_BODY_BYTES, build_app
from rlhp.web.clips import (
    PRIORITY_AHEAD,
    PRIORITY_NOW,
    PRIORITY_POLICY,
    Clip,
    ClipRenderer,
    check_processes,
)
from rlhp.web.guard import GuardedProtocol
from rlhp.web.invitations import Invitations

log = logging.getLogger(__name__)

# A labeller who asked for a pair this recently is labelling now (render ahead for them).
ACTIVE_SECONDS = LABELLING_SECONDS
# Pending pairs kept drawn before anyone asks: a group who open the page together each find a
# pair (16 people arriving at once on a Pendulum run waited up to 3.6 s for the first clips
# with 2 drawn ahead; benchmarks/live_crowd.py). A run waits for its first labels anyway.
RENDER_AHEAD = 16

STATIC_DIR = Path(__file__).parent / "static"
INSTRUCTIONS_FILE = "instructions.md"
DEFAULT_INSTRUCTIONS = "Look at the clips and select the one in which better things happen."
MAX_INSTRUCTIONS_BYTES = 20_000
# Connections the server holds at once; beyond, uvicorn answers 503 at once. One client address
# holds at most rlhp.web.guard.MAX_PER_CLIENT of them, and an idle one lasts HEADER_SECONDS.
MAX_CONNECTIONS = 4096
# An idle keep-alive connection is closed after this long.
KEEP_ALIVE_SECONDS = 15
__all__ = ["MAX_BODY_BYTES", "LabelServer", "page_url", "serve", "server_url"]


def server_url(host: str, port: int) -> str:
    """``http://HOST:PORT``, an IPv6 host in brackets."""
    bracketed = f"[{host}]" if ":" in host else host
    return f"http://{bracketed}:{port}"


def page_url(host: str, port: int, token: str) -> str:
    """The labelling page's address, token included."""
    return f"{server_url(host, port)}/?token={quote(token)}"


def announce_page(run_dir: str | Path, host: str, port: int, token: str, terminal: bool) -> str:
    """Write the page's address, token included, to ``RUN_DIR/page.url`` (readable by its owner
    only) and return the line to print: the whole address on a ``terminal``; elsewhere (a log
    file, a scheduler's output) the address without the token and where to find it, so that the
    token stays out of logs that others may read."""
    path = RunDir(run_dir).page_url
    url = page_url(host, port, token)
    atomic_write_text(path, url + "\n", mode=0o600)
    if terminal:
        return f"labelling page: {url}"
    return f"labelling page: {server_url(host, port)}/ (the address with its token is in {path})"


class LabelServer:
    """Serve the labelling page and API of one run directory, in a background thread.

    Args:
        run_dir: the run directory (its store must exist).
        host: address to bind; ``127.0.0.1`` (this machine only) by default. Remote labellers
            need ``0.0.0.0`` (or a public address) and the token.
        port: port to bind; ``0`` picks a free one (see :attr:`port` after construction).
        token: the access token; a random one is generated if not given.
        lease_seconds: how long a query stays with a labeller before it returns to the pool.
        render_ahead: how many pending queries beyond those shown to render ahead of time, at
            least; as many more as people are labelling now (each asked for a pair in the last
            :data:`ACTIVE_SECONDS`), so that each finds the next pair drawn.
        clip_size: width and height of rendered frames in pixels.
        max_frames: at most this many frames per clip.
        policy_clip_seconds: how often the clip of the current policy is refreshed.
        clip_processes: how many worker processes draw clips, each one at a time (0: one
            thread of this process draws them all; see :class:`~rlhp.web.clips.ClipRenderer`).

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
        render_ahead: int = RENDER_AHEAD,
        clip_size: int = 256,
        max_frames: int = 60,
        policy_clip_seconds: float = 30.0,
        clip_processes: int = 0,
    ) -> None:
        if lease_seconds <= 0:
            raise RlhpError(f"lease seconds must be positive, got {lease_seconds}")
        if render_ahead < 0:
            raise RlhpError(f"render-ahead must be at least 0, got {render_ahead}")
        check_processes(clip_processes)
        if token is not None and not re.fullmatch(r"[A-Za-z0-9_\-.~]{8,256}", token):
            raise RlhpError("the token must be 8–256 characters of A–Z, a–z, 0–9, _ - . ~")
        self.run_dir = Path(run_dir)
        self.store = Store(self.run_dir, create=False)
        self.notices = Notices(self.store)
        self.token = token or secrets.token_urlsafe(24)
        self.lease_seconds = float(lease_seconds)
        self.render_ahead = int(render_ahead)
        self.policy_clip_seconds = float(policy_clip_seconds)
        self.renderer = ClipRenderer(
            self.run_dir,
            self._env_id(),
            size=clip_size,
            max_frames=max_frames,
            presets=functools.partial(run_preset, self.run_dir),
            processes=clip_processes,
        )
        try:
            self._http = HttpService(host, port)
        except RlhpError:
            self.renderer.close()
            self.store.close()
            raise
        self.host = host
        self.port = self._http.port
        self.static_dir = STATIC_DIR
        self._ahead_thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self._wake = threading.Event()
        self._policy_clip: Clip | None = None
        self.invitations = Invitations(self.run_dir)
        # Queries whose clips could not be rendered: never leased again by this server.
        self._unshowable: set[int] = set()
        self._action_choices: dict[str, Any] | None = None  # action_choices(), made once
        self._policy_asked = 0.0
        # When each labeller last asked for a pair (monotonic seconds).
        self._seen: dict[str, float] = {}
        self._seen_lock = threading.Lock()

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
        if self._ahead_thread is not None:
            return self
        self._http.start(build_app(self))
        self._ahead_thread = threading.Thread(
            target=self._render_ahead_loop, name="rlhp-render-ahead", daemon=True
        )
        self._ahead_thread.start()
        log.info("labelling page at %s", server_url(self.host, self.port))  # no token in logs
        return self

    def stop(self) -> None:
        """Stop serving, finish the render in hand and close the store."""
        self._stopping.set()
        self._wake.set()
        self._http.stop()
        if self._ahead_thread is not None:
            self._ahead_thread.join(timeout=30)
        self.renderer.close()
        self.store.close()

    def serve_forever(self) -> None:
        """Serve until interrupted (Ctrl-C), then stop; :class:`RlhpError` if the run's store
        or clip folder vanishes meanwhile (nothing could be served or stored any more)."""
        self.start()
        try:
            while not self._stopping.wait(1.0):
                self.check()
        finally:
            self.stop()

    def check(self) -> None:
        """Raise :class:`RlhpError` if the run's store or its clip folder is gone."""
        for path, what in ((self.store.path, "store"), (self.renderer.clips_dir, "clip folder")):
            if not path.exists():
                raise RlhpError(f"the run's {what} {path} is gone; the labelling page stopped")

    def __enter__(self) -> LabelServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- access -------------------------------------------------------------------------------

    @property
    def cookie_name(self) -> str:
        # Cookies are shared between the ports of a host: one name per server.
        return f"rlhp_token_{self.port}"

    def wake(self) -> None:
        """Something changed (an answer, an undo): render ahead now."""
        self._wake.set()

    # -- clips --------------------------------------------------------------------------------

    def _env_id(self) -> str | None:
        info = self.notices.info()
        return info.env_id if info else None

    def action_choices(self) -> dict[str, Any] | None:
        """What a correction may name in this run: ``{"kind": "discrete", "names": [...]}``
        (an Atari game's action meanings, else ``action 0`` …) or ``{"kind": "continuous",
        "names": [...]}`` (a MuJoCo robot's actuators, else ``dimension 0`` …); ``None`` where
        the run's env is not known yet. Made once from the run's env."""
        if self._action_choices is None:
            env_id = self._env_id()
            if env_id is None:
                return None
            env = run_preset(self.run_dir, env_id).make_env()
            try:
                self._action_choices = action_choices(env)
            finally:
                env.close()
        return self._action_choices

    def _refresh_env_id(self) -> None:
        # The trainer may write env_id after the server started (``rlhp label`` before training).
        if self.renderer.env_id is None:
            self.renderer.env_id = self._env_id()

    def query_clips(self, query: Query) -> list[Clip]:
        """The clips of a query's segments in the order shown, rendering any not ready yet."""
        clips: dict[int, Clip | None] = {i: self.renderer.known(i) for i in query.segment_ids}
        missing = [i for i, clip in clips.items() if clip is None]
        if missing:  # read from the store only the segments still to render (or to find)
            self._refresh_env_id()
            jobs = [
                self.renderer.submit(segment, PRIORITY_NOW)
                for segment in self.store.get_segments(missing)
            ]
            for job in jobs:
                done = job.result(timeout=300)
                clips[done.segment_id] = done
        return [shown for i in query.segment_ids if (shown := clips[i]) is not None]

    def _render_ahead_loop(self) -> None:
        """Keep the clips of the next pending queries (and of the current policy) rendered."""
        while not self._stopping.is_set():
            try:
                self._render_ahead_once()
            except Exception:
                log.exception("render-ahead failed; trying again")
            self._wake.wait(0.5)
            self._wake.clear()

    def active_labellers(self) -> int:
        """How many people asked for a pair in the last :data:`ACTIVE_SECONDS`."""
        now = time.monotonic()
        with self._seen_lock:
            for name in [n for n, t in self._seen.items() if now - t > ACTIVE_SECONDS]:
                del self._seen[name]
            return len(self._seen)

    def _render_ahead_once(self) -> None:
        self._refresh_env_id()
        leased = self.store.count_live_leases()
        wanted = max(self.render_ahead, self.active_labellers()) + leased
        pending = self.store.pending_queries(limit=wanted)
        if pending:
            ids = [i for q in pending for i in q.segment_ids]
            missing = [i for i in dict.fromkeys(ids) if self.renderer.known(i) is None]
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
        clip = self._policy_clip
        info = self.notices.info()
        return {
            "env_id": info.env_id if info else None,
            "labels": self.store.count_labels(),
            "your_labels": None if labeller is None else self.store.count_labels_by(labeller),
            "labels_due": self.notices.labels_due(),
            "labels_budget": info.labels_budget if info else None,
            "env_steps": self.notices.policy().env_steps,
            "pending_queries": self.store.count_queries("pending"),
            "active_leases": self.store.count_live_leases(),
            "active_labellers": self.active_labellers(),
            "reward_model": _model_status(model),
            "policy_clip": None if clip is None else clip.to_json(),
            "instructions": self.instructions(),
            "lease_seconds": self.lease_seconds,
            "labellers": labeller_table(self.store, model),
        }

    def next_query(self, labeller: str, render: bool = True) -> dict[str, Any] | None | bool:
        """Lease the next query for ``labeller`` with its clips, or ``None`` if there is none.

        A query whose clips cannot be rendered is given back and left out from then on (logged
        once), and the next one is tried: the page never waits on a query it cannot show. With
        ``render=False`` nothing waits: a query whose clips are not all rendered yet stays
        leased and ``False`` is returned (call again with ``render=True``, off the event loop,
        to render them: the same labeller gets the same query back).
        """
        with self._seen_lock:
            self._seen[labeller] = time.monotonic()
        while True:
            unshowable = self._unshowable | self.store.unshowable_queries()
            query = self.store.lease_query(labeller, self.lease_seconds, exclude=unshowable)
            self._wake.set()
            if query is None:
                self.store.note_waiting(labeller)  # the run asks ahead for people waiting
                return None
            rendered = any(self.renderer.known(i) is None for i in query.segment_ids)
            if rendered and not render:
                return False
            try:
                clips = self.query_clips(query)
                break
            except Exception:
                log.exception("cannot render the clips of query %d; asking another", query.id)
                self._unshowable.add(query.id)
                self.store.mark_unshowable(query.id)
                self.store.release_lease(query.id, labeller)
        if rendered:  # the lease runs from when the clips are ready, not from before the render
            self.store.renew_lease(query.id, labeller, self.lease_seconds)
        return {
            "query_id": query.id,
            "clips": [clip.to_json() for clip in clips],
            "answers_wanted": query.answers_wanted,
            "lease_seconds": self.lease_seconds,
            "asks": list(query.asks),
            "actions": self.action_choices() if "corrections" in query.asks else None,
        }


def action_choices(env: Any) -> dict[str, Any]:
    """The names of an env's actions (discrete) or action dimensions (continuous)."""
    space = env.action_space
    unwrapped = env.unwrapped
    if isinstance(space, gym.spaces.Discrete):
        meanings = getattr(unwrapped, "get_action_meanings", None)
        names = [str(m) for m in meanings()] if callable(meanings) else []
        if len(names) != int(space.n):
            names = [f"action {a}" for a in range(int(space.n))]
        return {"kind": "discrete", "names": names}
    dims = int(np.prod(space.shape))
    model = getattr(unwrapped, "model", None)
    names = []
    if model is not None and getattr(model, "nu", None) == dims:
        names = [str(model.actuator(i).name) or f"dimension {i}" for i in range(dims)]
    return {"kind": "continuous", "names": names or [f"dimension {i}" for i in range(dims)]}


def _model_status(model: dict[str, Any] | None) -> dict[str, Any] | None:
    """The newest reward model as the page shows it."""
    if model is None:
        return None
    accuracy = model["metrics"].get("val_accuracy")
    # NaN (too few held-out labels, or all of them "equal") is no number to JSON.
    finite = accuracy is not None and math.isfinite(float(accuracy))
    return {
        "version": model["version"],
        "n_labels": model["n_labels"],
        "val_accuracy": float(accuracy) if finite else None,
    }


def _enough_file_descriptors(want: int) -> None:
    """Raise this process's soft limit of open files to ``want`` where the hard one allows (a
    common soft limit, 1,024, is below the connections the server holds)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY:
        want = min(want, hard)
    if soft != resource.RLIM_INFINITY and soft < want:
        with contextlib.suppress(ValueError, OSError):
            resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))


class HttpService:
    """uvicorn serving an ASGI app from a socket bound at construction (so that the port is
    known, and taken, before :meth:`start`), in a background thread."""

    def __init__(self, host: str, port: int) -> None:
        _enough_file_descriptors(MAX_CONNECTIONS + 256)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._socket = socket.socket(family, socket.SOCK_STREAM)
        try:
            self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._socket.bind((host, port))
            self._socket.listen(MAX_CONNECTIONS)
        except OSError as exc:
            self._socket.close()
            raise RlhpError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
        self.port = int(self._socket.getsockname()[1])
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None

    def start(self, app: Any) -> None:
        """Serve ``app`` until :meth:`stop`; returns once uvicorn listens."""
        self._server = uvicorn.Server(
            uvicorn.Config(
                app,
                log_config=None,  # the process's logging is the caller's, not uvicorn's
                access_log=False,
                lifespan="off",
                # uvloop (an rlhp dependency, not on Windows), else the standard library's loop.
                loop="auto",
                # httptools' parser, with a deadline and a size for every request's header
                # and a cap on one client's connections (rlhp.web.guard).
                http=GuardedProtocol,
                ws="none",
                limit_concurrency=MAX_CONNECTIONS,
                timeout_keep_alive=KEEP_ALIVE_SECONDS,
                timeout_graceful_shutdown=5,
                server_header=False,
            )
        )
        server = self._server
        # Not in the main thread, so uvicorn installs no signal handlers: stop() stops it.
        self._thread = threading.Thread(
            target=lambda: server.run(sockets=[self._socket]), name="rlhp-label-server",
            daemon=True,
        )  # fmt: skip
        self._thread.start()
        deadline = time.monotonic() + 30
        while not server.started and self._thread.is_alive():
            if time.monotonic() > deadline:
                raise RlhpError("the labelling server did not start within 30 s")
            time.sleep(0.01)
        if not server.started:
            raise RlhpError("the labelling server stopped while starting (see the log)")

    def stop(self) -> None:
        if self._server is not None and self._thread is not None:
            self._server.should_exit = True
            self._thread.join(timeout=30)
        self._socket.close()


def page_instructions(run_dir: Path, env_id: str | None) -> str:
    """``RUN_DIR/instructions.md`` if present, else the task preset's, else the default."""
    custom = run_dir / INSTRUCTIONS_FILE
    if custom.is_file():
        with open(custom, encoding="utf-8", errors="replace") as f:
            return f.read(MAX_INSTRUCTIONS_BYTES).strip()
    if env_id:
        try:
            return get_preset(env_id).instructions
        except RlhpError:
            pass
    return DEFAULT_INSTRUCTIONS


def serve(run_dir: str | Path, **kwargs: Any) -> None:
    """Serve ``run_dir`` until Ctrl-C, printing the page's address (what ``rlhp label`` does)."""
    server = LabelServer(run_dir, **kwargs)
    terminal = sys.stdout.isatty()
    print(announce_page(run_dir, server.host, server.port, server.token, terminal), flush=True)
    if server.host not in ("127.0.0.1", "localhost", "::1"):
        print("anyone who can reach this address and has the token can label", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("labelling page stopped", flush=True)
