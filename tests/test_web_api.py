"""The labelling server's HTTP API, against a real server on 127.0.0.1 and a real store."""

from __future__ import annotations

import http.client
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import psutil
import pytest

from rlhp.cli import main
from rlhp.core.judgements import Judgement
from rlhp.envs.presets import get_preset
from rlhp.store import Store
from rlhp.web.server import MAX_BODY_BYTES, LabelServer
from segment_helpers import step_segment

ENV_ID = "InvertedPendulum-v5"
TOKEN = "test-token-0123456789"


def make_run(
    run_dir: Path,
    n_segments: int = 4,
    n_queries: int = 3,
    steps: int = 5,
    answers_wanted: int = 1,
    env_id: str = ENV_ID,
) -> list[int]:
    """A run directory with real segments (a real env stepped at random) and pending queries."""
    env = get_preset(env_id).make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    segments = [step_segment(env, steps, env_step=k * steps) for k in range(n_segments)]
    env.close()
    with Store(run_dir) as store:
        store.set_meta("env_id", env_id)
        store.set_meta("labels_due", 7)
        store.set_meta("labels_budget", 50)
        store.set_meta("env_steps", n_segments * steps)
        ids = store.add_segments(segments)
        pairs = [(ids[q % len(ids)], ids[(q + 1) % len(ids)]) for q in range(n_queries)]
        return store.add_queries(pairs, None, "random", n_segments * steps, answers_wanted)


class Client:
    """A tiny HTTP client with full control over what is sent (headers, lengths, bodies)."""

    def __init__(self, server: LabelServer) -> None:
        self.server = server

    def request(
        self,
        method: str,
        path: str,
        body: bytes | None = None,
        headers: dict[str, str] | None = None,
        token: bool = True,
        content_length: bool = True,
    ) -> tuple[int, http.client.HTTPMessage, bytes]:
        """Status, headers (names in any case) and body."""
        conn = http.client.HTTPConnection("127.0.0.1", self.server.port, timeout=60)
        try:
            own_host = any(k.lower() == "host" for k in headers or {})
            conn.putrequest(method, path, skip_host=own_host, skip_accept_encoding=True)
            all_headers = {"X-Rlhp-Token": TOKEN} if token else {}
            all_headers.update(headers or {})
            if body is not None and content_length:
                all_headers["Content-Length"] = str(len(body))
            for name, value in all_headers.items():
                conn.putheader(name, value)
            conn.endheaders()
            if body is not None:
                conn.send(body)
            response = conn.getresponse()
            return response.status, response.headers, response.read()
        finally:
            conn.close()

    def get(self, path: str, **kw) -> tuple[int, http.client.HTTPMessage, bytes]:
        return self.request("GET", path, **kw)

    def next(self, labeller: str) -> tuple[int, dict]:
        status, _, body = self.get(f"/api/next?labeller={labeller}")
        return status, (json.loads(body) if body else {})

    def label(self, query_id, judgement, labeller, raw: bytes | None = None, **kw):
        body = raw
        if body is None:
            body = json.dumps(
                {"query_id": query_id, "judgement": judgement, "labeller": labeller}
            ).encode()
        headers = {"Content-Type": "application/json", **kw.pop("headers", {})}
        status, _, reply = self.request("POST", "/api/label", body, headers=headers, **kw)
        return status, (json.loads(reply) if reply else {})


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    make_run(tmp_path)
    return tmp_path


def start_server(run_dir: Path, **kw) -> LabelServer:
    kw.setdefault("clip_size", 64)
    return LabelServer(run_dir, token=TOKEN, **kw).start()


@pytest.fixture
def server(run_dir: Path):
    srv = start_server(run_dir)
    yield srv
    srv.stop()


@pytest.fixture
def client(server: LabelServer) -> Client:
    return Client(server)


def store_of(server: LabelServer) -> Store:
    return Store(server.run_dir, create=False)


# -- access ---------------------------------------------------------------------------------

ENDPOINTS = [
    ("GET", "/"),
    ("GET", "/static/app.js"),
    ("GET", "/api/next?labeller=ann"),
    ("GET", "/api/status"),
    ("GET", "/openapi.json"),
    ("GET", "/clips/segment-1.jpg"),
    ("POST", "/api/label"),
    ("GET", "/no/such/page"),
]


@pytest.mark.parametrize(("method", "path"), ENDPOINTS)
def test_every_endpoint_needs_the_token(client: Client, method: str, path: str) -> None:
    body = b'{"query_id": 1, "judgement": "left", "labeller": "ann"}' if method == "POST" else None
    headers = {"Content-Type": "application/json"}
    assert client.request(method, path, body, headers=headers, token=False)[0] == 401
    wrong = {**headers, "X-Rlhp-Token": "not-the-token"}
    assert client.request(method, path, body, headers=wrong, token=False)[0] == 401
    sep = "&" if "?" in path else "?"
    status = client.request(method, f"{path}{sep}token=wrong", body, headers, token=False)[0]
    assert status == 401
    with store_of(client.server) as store:
        assert store.count_labels() == 0
        assert store.count_live_leases() == 0


def test_token_by_query_header_or_page_cookie(client: Client) -> None:
    status, headers, body = client.get(f"/?token={TOKEN}", token=False)
    assert status == 200 and b"Which clip is better?" in body
    cookie = headers["Set-Cookie"].split(";")[0]
    assert "httponly" in headers["Set-Cookie"].lower()
    assert "samesite=strict" in headers["Set-Cookie"].lower()
    assert headers["Referrer-Policy"] == "no-referrer"
    status, headers, body = client.get("/static/app.js", token=False, headers={"Cookie": cookie})
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    assert client.get("/api/status")[0] == 200
    assert client.get(f"/api/status?token={TOKEN}", token=False)[0] == 200


def test_generated_token_and_url(run_dir: Path) -> None:
    a = LabelServer(run_dir, clip_size=64)
    b = LabelServer(run_dir, clip_size=64)
    try:
        assert a.token != b.token and len(a.token) >= 24
        assert a.url == f"http://127.0.0.1:{a.port}/?token={a.token}"
        assert a.port != b.port
    finally:
        a.stop()
        b.stop()


def test_missing_run_dir_is_a_clear_error(tmp_path: Path, capsys) -> None:
    assert main(["label", str(tmp_path / "nothing-here"), "--port", "0"]) == 2
    assert "not an rlhp run directory" in capsys.readouterr().err


# -- static files and clips -----------------------------------------------------------------


def test_page_and_static_files(client: Client) -> None:
    status, headers, body = client.get("/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert "script-src 'self'" in headers["Content-Security-Policy"]
    status, headers, _ = client.get("/static/style.css")
    assert status == 200 and headers["Content-Type"].startswith("text/css")
    for path in ["/static/index.html.bak", "/static/../server.py", "/static/", "/favicon.ico"]:
        assert client.get(path)[0] == 404, path


def test_clips_are_served_only_from_the_clips_folder(client: Client, run_dir: Path) -> None:
    status, pair = client.next("ann")
    assert status == 200
    status, headers, body = client.get(pair["clips"][0]["url"])
    assert status == 200 and headers["Content-Type"] == "image/jpeg" and body[:2] == b"\xff\xd8"
    # The sprite's name carries a hash of the segment's content; its metadata is per segment.
    meta_url = re.sub(r"-[0-9a-f]{16}\.jpg", ".json", pair["clips"][0]["url"])
    assert meta_url != pair["clips"][0]["url"]
    status, _, body = client.get(meta_url)
    assert status == 200 and json.loads(body)["frames"] == 5
    (run_dir / "secret.txt").write_text("secret")
    (run_dir / "clips" / "segment-77.jpg").symlink_to(run_dir / "secret.txt")
    (run_dir / "clips" / "notes.txt").write_text("not a clip")
    for path in [
        "/clips/../rlhp.sqlite",
        "/clips/%2e%2e/rlhp.sqlite",
        "/clips/..%2frlhp.sqlite",
        "/clips/segment-1.jpg/../../rlhp.sqlite",
        "/clips//etc/passwd",
        "/clips/segment-77.jpg",
        "/clips/notes.txt",
        "/clips/segment-999.jpg",
        "/clips/",
        "/../rlhp.sqlite",
    ]:
        status, _, body = client.get(path)
        assert status == 404, path
        assert b"secret" not in body


def test_unsupported_methods_are_405(client: Client) -> None:
    for method, path in [("PUT", "/api/label"), ("GET", "/api/label"), ("DELETE", "/api/next"),
                         ("POST", "/api/status"), ("PATCH", "/clips/segment-1.jpg")]:  # fmt: skip
        status, headers, _ = client.request(method, path, b"{}" if method != "GET" else None)
        assert status == 405, (method, path)
        assert headers["Allow"]


# -- leasing and answering ------------------------------------------------------------------


def test_next_leases_answers_and_idempotent_repeats(client: Client, server: LabelServer) -> None:
    status, pair = client.next("ann")
    assert status == 200
    assert pair["clips"][0]["frames"] == 5 and pair["clips"][0]["kind"] == "render"
    assert client.next("ann")[1]["query_id"] == pair["query_id"], "a reload keeps the same pair"
    assert client.next("bob")[1]["query_id"] != pair["query_id"], "one labeller per lease"
    status, label = client.label(pair["query_id"], "left", "ann")
    assert status == 200 and label["judgement"] == "left" and label["labeller"] == "ann"
    with store_of(server) as store:
        assert [(b.query_id, b.judgement.answer, b.labeller) for b in store.labels()] == [
            (pair["query_id"], "left", "ann")
        ]
    again_status, again = client.label(pair["query_id"], "left", "ann")
    assert again_status == 200 and again["label_id"] == label["label_id"]
    assert client.label(pair["query_id"], "right", "ann")[0] == 409
    with store_of(server) as store:
        assert store.count_labels() == 1
        assert store.labels()[0].judgement == Judgement.from_answer("left")
    answered = {pair["query_id"]}
    while True:
        status, pair = client.next("ann")
        if status == 204:
            break
        assert pair["query_id"] not in answered
        assert client.label(pair["query_id"], "equal", "ann")[0] == 200
        answered.add(pair["query_id"])
    # bob still holds a lease on one of them; it was answered by ann only if not leased to bob.
    with store_of(server) as store:
        assert store.count_labels() == len(answered) == 2


def _store_snapshot(server: LabelServer) -> tuple:
    with store_of(server) as store:
        return (
            [(b.query_id, b.judgement.to_json(), b.labeller) for b in store.labels()],
            [(q.id, q.status) for q in store.pending_queries()],
        )


BAD_BODIES = [
    (b"not json", 400),
    (b"\xff\xfe", 400),
    (b"[1, 2]", 422),
    (b'"left"', 422),
    (b"{}", 422),
    (b'{"query_id": 1, "judgement": "left"}', 422),
    (b'{"query_id": "1", "judgement": "left", "labeller": "ann"}', 422),
    (b'{"query_id": true, "judgement": "left", "labeller": "ann"}', 422),
    (b'{"query_id": 1.0, "judgement": "left", "labeller": "ann"}', 422),
    (b'{"query_id": 0, "judgement": "left", "labeller": "ann"}', 422),
    (b'{"query_id": 99999999999999999999999, "judgement": "left", "labeller": "ann"}', 422),
    (b'{"query_id": 1, "judgement": "LEFT", "labeller": "ann"}', 422),
    (b'{"query_id": 1, "judgement": null, "labeller": "ann"}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": ""}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "' + b"x" * 65 + b'"}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "ann\\n"}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "<script>"}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "ann", "extra": 1}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "ann", "seconds": -1}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "ann", "seconds": 86401}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "ann", "seconds": "3"}', 422),
    (b'{"query_id": 1, "judgement": "left", "labeller": "ann", "seconds": NaN}', 422),
]


@pytest.mark.slow
@pytest.mark.parametrize(("body", "expected"), BAD_BODIES)
def test_malformed_answers_change_nothing(client: Client, body: bytes, expected: int) -> None:
    assert client.next("ann")[0] == 200
    before = _store_snapshot(client.server)
    status, reply = client.label(None, None, None, raw=body)
    assert status == expected and reply["error"]
    assert _store_snapshot(client.server) == before


def test_an_answer_keeps_the_time_it_took(client: Client, server: LabelServer) -> None:
    status, pair = client.next("ann")
    assert status == 200
    body = json.dumps({"query_id": pair["query_id"], "judgement": "left", "labeller": "ann",
                       "seconds": 4.5}).encode()  # fmt: skip
    status, label = client.label(None, None, None, raw=body)
    assert status == 200 and label["seconds"] == 4.5
    status, other = client.next("ann")
    assert client.label(other["query_id"], "right", "ann")[0] == 200  # not timed: a script
    with store_of(server) as store:
        assert [b.seconds for b in store.labels()] == [4.5, None]


def test_unknown_unleased_and_answered_queries_are_rejected(client: Client) -> None:
    status, pair = client.next("ann")
    qid = pair["query_id"]
    before = _store_snapshot(client.server)
    assert client.label(12345, "left", "ann")[0] == 404
    assert client.label(qid, "left", "bob")[0] == 409, "leased to ann, not bob"
    assert client.label(qid + 1, "left", "ann")[0] == 409, "never leased"
    assert _store_snapshot(client.server) == before
    assert client.label(qid, "right", "ann")[0] == 200
    before = _store_snapshot(client.server)
    assert client.label(qid, "right", "bob")[0] == 409, "already answered"
    assert _store_snapshot(client.server) == before


def test_a_query_over_more_clips_is_ranked_and_a_pair_answer_to_it_is_422(
    run_dir: Path,
) -> None:
    with Store(run_dir) as store:
        ids = [s.id for s in store.recent_segments(3)]
        (ranking,) = store.add_queries([ids], None, "random", 0)
    server = start_server(run_dir)
    client = Client(server)

    def rank(tiers, labeller="ann"):
        body = json.dumps({"query_id": ranking, "ranking": tiers, "labeller": labeller}).encode()
        status, _, reply = client.request(
            "POST", "/api/label", body, headers={"Content-Type": "application/json"}
        )
        return status, json.loads(reply)

    try:
        shown = {}
        while ranking not in shown:  # the oldest first: the pairs, then the ranking
            status, query = client.next("ann")
            assert status == 200
            shown[query["query_id"]] = [c["segment_id"] for c in query["clips"]]
            if query["query_id"] != ranking:
                assert client.label(query["query_id"], "left", "ann")[0] == 200
        assert shown[ranking] == ids and len(shown) == 4
        before = _store_snapshot(server)
        status, reply = client.label(ranking, "left", "ann")
        assert status == 422 and "shows 3 segments" in reply["error"]
        for bad in [[[0], [1]], [[0, 1], [1, 2]], [[0], [3], [1, 2]], [[]], [[0, 1, 2]] * 7]:
            assert rank(bad)[0] == 422, bad
        assert rank([[2], [0, 1]], "bob")[0] == 409, "leased to ann"
        assert _store_snapshot(server) == before
        status, label = rank([[2], [0, 1]])
        assert status == 200 and label["ranking"] == [[2], [0, 1]] and label["judgement"] is None
        with store_of(server) as store:
            stored = [b for b in store.labels() if b.query_id == ranking]
            assert [b.judgement for b in stored] == [Judgement.ranking([[2], [0, 1]], 3)]
    finally:
        server.stop()


def test_expired_lease_returns_the_query_to_the_pool(run_dir: Path) -> None:
    server = start_server(run_dir, lease_seconds=0.5)
    client = Client(server)
    try:
        qid = client.next("ann")[1]["query_id"]
        time.sleep(0.7)
        assert client.next("bob")[1]["query_id"] == qid  # back in the pool, bob has it now
        before = _store_snapshot(server)
        status, reply = client.label(qid, "left", "ann")
        assert status == 409 and "another labeller" in reply["error"]
        assert _store_snapshot(server) == before
        assert client.label(qid, "left", "bob")[0] == 200
    finally:
        server.stop()


def test_a_late_answer_nobody_else_took_is_kept(run_dir: Path) -> None:
    """Issue 12: the lease ran out while a person was still deciding, and nobody else has the
    query: the answer is a person's work and is stored (before, 409 and thrown away)."""
    server = start_server(run_dir, lease_seconds=0.5)
    client = Client(server)
    try:
        qid = client.next("ann")[1]["query_id"]
        time.sleep(0.7)
        status, reply = client.label(qid, "right", "ann")
        assert status == 200 and reply["query_id"] == qid
        with store_of(server) as store:
            (label,) = store.labels()
        assert (label.query_id, label.labeller) == (qid, "ann")
        assert client.label(qid + 1, "left", "ann")[0] == 409, "never leased: still refused"
    finally:
        server.stop()


def test_the_lease_starts_when_the_clips_are_ready(run_dir: Path) -> None:
    """Issue 12: rendering a pair can take longer than the lease; the lease is counted from when
    the page gets the clips (before, from before they were rendered)."""
    server = start_server(run_dir, lease_seconds=5.0)
    slow_render = server.query_clips

    def render_slowly(query):
        clips = slow_render(query)
        time.sleep(1.5)
        return clips

    server.query_clips = render_slowly
    client = Client(server)
    try:
        before = time.time()
        qid = client.next("ann")[1]["query_id"]
        with store_of(server) as store:
            (expires,) = [
                r["expires"]
                for r in store._read("SELECT expires FROM leases WHERE query_id=?", (qid,))
            ]
        assert expires >= before + 1.5 + 5.0 - 0.1
    finally:
        server.stop()


def _server_that_cannot_render_one(run_dir: Path) -> tuple[LabelServer, int]:
    """A started server whose first pending query's clips fail to render, and that query."""
    server = start_server(run_dir)
    broken = min(q.id for q in store_of(server).pending_queries())
    render = server.query_clips

    def fail_for_one(query):
        if query.id == broken:
            raise RuntimeError("the simulator refuses this state")
        return render(query)

    server.query_clips = fail_for_one
    return server, broken


def test_a_query_that_cannot_be_rendered_is_left_out_not_a_500(run_dir: Path) -> None:
    """Issue 12: /api/next answered 500 for a segment that could not be rendered, and the page
    asked for the same leased query again, for ever."""
    server, broken = _server_that_cannot_render_one(run_dir)
    client = Client(server)
    try:
        seen = []
        while True:
            status, pair = client.next("ann")
            if status == 204:
                break
            assert status == 200
            seen.append(pair["query_id"])
            assert client.label(pair["query_id"], "left", "ann")[0] == 200
        assert broken not in seen and len(seen) == 2
        assert client.next("bob")[0] == 204, "not leased to anyone else either"
    finally:
        server.stop()


def test_status_answers_when_the_held_out_accuracy_is_nan(client: Client) -> None:
    """Issue 12: a reward model whose held-out accuracy is NaN (few labels, all "equal") made
    /api/status answer 500, so the page never showed its instructions."""
    with store_of(client.server) as store:
        store.add_model_version("model-1.pt", 3, {"val_accuracy": float("nan")})
    status, _, body = client.get("/api/status")
    assert status == 200
    data = json.loads(body)
    assert data["reward_model"]["val_accuracy"] is None and data["instructions"]


def test_k_answers_per_query(tmp_path: Path) -> None:
    make_run(tmp_path, n_queries=1, answers_wanted=2)
    server = start_server(tmp_path)
    client = Client(server)
    try:
        qid = client.next("ann")[1]["query_id"]
        assert client.next("bob")[1]["query_id"] == qid
        assert client.next("cat")[0] == 204
        assert client.label(qid, "left", "ann")[0] == 200
        assert client.label(qid, "right", "bob")[0] == 200
        with store_of(server) as store:
            assert store.get_query(qid).status == "answered"
            assert sorted(b.labeller for b in store.labels()) == ["ann", "bob"]
    finally:
        server.stop()


def test_request_size_and_length_are_bounded(client: Client) -> None:
    qid = client.next("ann")[1]["query_id"]
    before = _store_snapshot(client.server)
    padding = " " * MAX_BODY_BYTES
    big = f'{{"query_id": {qid}, "judgement": "left", "labeller": "ann"{padding}}}'.encode()
    assert client.label(None, None, None, raw=big)[0] == 413
    body = json.dumps({"query_id": qid, "judgement": "left", "labeller": "ann"}).encode()
    # No Content-Length: without a body 411; with one, the body's bytes are no HTTP request
    # (uvicorn's parser answers 400 before the app sees them). Either way nothing is stored.
    headers = {"Content-Type": "application/json"}
    assert client.request("POST", "/api/label", b"", headers, content_length=False)[0] == 411
    status, _, _ = client.request("POST", "/api/label", body, headers, content_length=False)
    assert status in (400, 411)
    assert (
        client.label(None, None, None, raw=body, headers={"Content-Type": "text/plain"})[0] == 415
    )
    status, _, _ = client.request(
        "POST",
        "/api/label",
        b"",
        headers={"Content-Length": "-5", "Content-Type": "application/json"},
        content_length=False,
    )
    assert status == 400
    assert _store_snapshot(client.server) == before
    assert client.label(qid, "left", "ann")[0] == 200


def test_next_needs_a_valid_labeller(client: Client) -> None:
    for path in ["/api/next", "/api/next?labeller=", "/api/next?labeller=" + "a" * 65,
                 "/api/next?labeller=%0Aann", "/api/status?labeller=%3Cb%3E"]:  # fmt: skip
        status, _, body = client.get(path)
        assert status == 422 and json.loads(body)["error"], path
    with store_of(client.server) as store:
        assert store.count_live_leases() == 0


def test_status_shows_progress_model_and_instructions(client: Client, run_dir: Path) -> None:
    status, _, body = client.get("/api/status?labeller=ann")
    data = json.loads(body)
    assert status == 200
    assert data["labels"] == 0 and data["labels_due"] == 7 and data["labels_budget"] == 50
    assert data["reward_model"] is None and data["pending_queries"] == 3
    assert data["instructions"] == get_preset(ENV_ID).instructions
    with store_of(client.server) as store:
        store.add_model_version("model-1.pt", 12, {"val_accuracy": 0.75})
    qid = client.next("ann")[1]["query_id"]
    client.label(qid, "left", "ann")
    (run_dir / "instructions.md").write_text("Prefer the clip where the pole wobbles least.\n")
    data = json.loads(client.get("/api/status?labeller=ann")[2])
    assert data["labels"] == 1 and data["your_labels"] == 1 and data["pending_queries"] == 2
    assert data["reward_model"] == {"version": 1, "n_labels": 12, "val_accuracy": 0.75}
    assert data["instructions"] == "Prefer the clip where the pole wobbles least."


def test_policy_clip_is_the_newest_segment(run_dir: Path) -> None:
    server = start_server(run_dir, policy_clip_seconds=0.1)
    client = Client(server)
    try:
        deadline = time.monotonic() + 30
        clip = None
        while clip is None and time.monotonic() < deadline:
            clip = json.loads(client.get("/api/status")[2])["policy_clip"]
            time.sleep(0.1)
        with store_of(server) as store:
            newest = store.recent_segments(1)[0].id
        assert clip is not None and clip["segment_id"] == newest
        assert client.get(clip["url"])[0] == 200
    finally:
        server.stop()


def test_render_ahead_prepares_the_next_pairs(run_dir: Path) -> None:
    server = start_server(run_dir, render_ahead=3)
    try:
        with store_of(server) as store:
            wanted = {i for q in store.pending_queries() for i in (q.left_id, q.right_id)}
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if all(server.renderer.cached(i) is not None for i in wanted):
                break
            time.sleep(0.1)
        assert all(server.renderer.cached(i) is not None for i in wanted)
    finally:
        server.stop()


def test_render_ahead_grows_with_the_people_labelling(tmp_path: Path) -> None:
    make_run(tmp_path, n_segments=16, n_queries=8)  # query k shows segments k and k + 1
    with Store(tmp_path, create=False) as store:
        pending = store.pending_queries()
    server = start_server(tmp_path, render_ahead=0)
    client = Client(server)
    try:
        for name in ("ann", "bob", "cat"):
            assert client.next(name)[0] == 200  # each holds one pair, its clips drawn
        # Three people labelling: three more pairs are drawn ahead (queries 4–6), no more.
        ahead = {i for q in pending[3:6] for i in q.segment_ids}
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if all(server.renderer.cached(i) is not None for i in ahead):
                break
            time.sleep(0.1)
        assert all(server.renderer.cached(i) is not None for i in ahead)
        time.sleep(1.5)  # a pass of the render-ahead loop or two more
        later = {i for q in pending[6:] for i in q.segment_ids} - ahead
        assert all(server.renderer.cached(i) is None for i in later)
        assert json.loads(client.get("/api/status")[2])["active_labellers"] == 3
    finally:
        server.stop()


def test_concurrent_labellers_race_for_the_same_queries(tmp_path: Path) -> None:
    n_queries, n_labellers = 40, 6
    make_run(tmp_path, n_segments=4, n_queries=n_queries)
    server = start_server(tmp_path)
    client = Client(server)
    accepted: list[tuple[int, str, int]] = []
    leased: list[tuple[int, str]] = []
    errors: list[str] = []
    lock = threading.Lock()
    start = threading.Barrier(n_labellers)

    def labeller(name: str) -> None:
        start.wait()
        try:
            while True:
                status, pair = client.next(name)
                if status == 204:
                    return
                assert status == 200, status
                with lock:
                    leased.append((pair["query_id"], name))
                status, label = client.label(pair["query_id"], "left", name)
                if status != 200:
                    errors.append(f"{name}: {status} {label}")
                    return
                with lock:
                    accepted.append((pair["query_id"], name, label["label_id"]))
        except Exception as exc:
            errors.append(f"{name}: {exc!r}")

    threads = [threading.Thread(target=labeller, args=(f"l{k}",)) for k in range(n_labellers)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
    finally:
        server.stop()
    assert not errors
    # No query was leased to two labellers, and each got exactly one label.
    assert Counter(q for q, _ in leased).most_common(1)[0][1] == 1
    assert sorted(q for q, _, _ in accepted) == sorted(set(q for q, _ in leased))
    assert len(accepted) == n_queries
    assert len({name for _, name, _ in accepted}) > 1, "the labellers did race"
    with Store(tmp_path) as store:
        stored = {(b.query_id, b.labeller, b.id) for b in store.labels()}
        assert stored == set(accepted), "every acknowledged label is in the store"
        assert store.count_queries("pending") == 0


# -- OpenAPI --------------------------------------------------------------------------------


def test_openapi_describes_every_route(client: Client) -> None:
    status, _, body = client.get("/openapi.json")
    spec = json.loads(body)
    assert status == 200 and spec["openapi"].startswith("3.")
    assert set(spec["paths"]) == {
        "/api/next", "/api/label", "/api/undo", "/api/status", "/clips/{name}",
    }  # fmt: skip
    answer = spec["components"]["schemas"]["Answer"]
    (pair, _) = answer["properties"]["judgement"]["anyOf"]
    assert pair["enum"] == ["left", "right", "equal", "incomparable"]
    assert set(answer["required"]) == {"query_id", "labeller"}
    # Every route says what it may refuse, the token first.
    for path, methods in spec["paths"].items():
        for method, operation in methods.items():
            assert {"401", "404", "422"} <= set(operation["responses"]), (path, method)


@pytest.mark.skipif(shutil.which("st") is None and not Path(sys.executable).with_name("st").exists(),
                    reason="schemathesis is not installed (pip install schemathesis)")  # fmt: skip
@pytest.mark.slow
def test_fuzzing_the_openapi_description_finds_no_server_error(tmp_path: Path) -> None:
    make_run(tmp_path, n_queries=20)
    server = start_server(tmp_path)
    st = shutil.which("st") or str(Path(sys.executable).with_name("st"))
    try:
        result = subprocess.run(
            [st, "run", f"{server.base_url}/openapi.json",
             "--header", f"X-Rlhp-Token: {TOKEN}",
             "--checks", "not_a_server_error,status_code_conformance,content_type_conformance",
             # One worker: two threads of schemathesis sometimes trip CPython 3.11's AST
             # constructor ("recursion depth mismatch") in its coverage phase.
             "--max-examples", "40", "--seed", "1", "--workers", "1",
             "--phases", "examples,coverage,fuzzing", "--no-color"],
            capture_output=True, text=True, timeout=240, cwd=tmp_path,
            env={**os.environ, "SCHEMATHESIS_TELEMETRY": "false"},
        )  # fmt: skip
    finally:
        server.stop()
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-2000:]


@pytest.mark.slow
def test_rlhp_label_serves_a_run_and_keeps_its_token_out_of_logs_and_argv(run_dir: Path) -> None:
    """The token comes in RLHP_TOKEN (not the command line, which `ps` shows everyone); where
    the output is not a terminal the printed address leaves it out and names the file, readable
    by its owner only, that holds the address with it."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", "label", str(run_dir), "--port", "0"],
        stdout=subprocess.PIPE, text=True, env={**os.environ, "RLHP_TOKEN": TOKEN},
    )  # fmt: skip
    try:
        line = proc.stdout.readline()
        assert line.startswith("labelling page: http://127.0.0.1:")
        assert TOKEN not in line and str(run_dir / "page.url") in line
        assert TOKEN not in " ".join(psutil.Process(proc.pid).cmdline())
        url = (run_dir / "page.url").read_text().strip()
        assert url.endswith(f"/?token={TOKEN}")
        assert (run_dir / "page.url").stat().st_mode & 0o777 == 0o600
        port = int(url.split(":")[2].split("/")[0])
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        conn.request("GET", "/api/status", headers={"X-Rlhp-Token": TOKEN})
        response = conn.getresponse()
        assert response.status == 200 and json.loads(response.read())["pending_queries"] == 3
        conn.close()
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_rlhp_label_takes_no_token_on_its_command_line(run_dir: Path, tmp_path, capsys) -> None:
    assert main(["label", str(run_dir), "--token", TOKEN]) == 2
    err = capsys.readouterr().err
    assert "RLHP_TOKEN" in err and "--token-file" in err and len(err.splitlines()) == 1
    assert main(["label", str(run_dir), "--token-file", str(tmp_path / "none")]) == 2
    assert "cannot read" in capsys.readouterr().err
    (tmp_path / "empty").write_text("\n")
    assert main(["label", str(run_dir), "--token-file", str(tmp_path / "empty")]) == 2
    assert "is empty" in capsys.readouterr().err


def test_an_invitation_decides_who_labels_whatever_name_is_sent(run_dir: Path, capsys) -> None:
    """Issue 12: the labeller's name was whatever the client sent; an invitation's token now
    maps to one name on the server."""
    assert main(["invite", str(run_dir), "ann", "--port", "8000"]) == 0
    link = capsys.readouterr().out
    ann_token = re.search(r"token=([\w-]+)", link).group(1)
    assert ann_token not in (run_dir / "invitations.json").read_text(), "only its hash is kept"
    server = start_server(run_dir)
    client = Client(server)
    as_ann = {"X-Rlhp-Token": ann_token}
    try:
        status, _, body = client.request("GET", "/api/next?labeller=mallory", headers=as_ann,
                                         token=False)  # fmt: skip
        assert status == 200
        qid = json.loads(body)["query_id"]
        # Mallory's name in the answer does not make it hers.
        status, reply = client.label(qid, "left", "mallory", headers=as_ann, token=False)
        assert status == 200 and reply["labeller"] == "ann"
        status, _, body = client.request("GET", "/api/status", headers=as_ann, token=False)
        assert json.loads(body)["you"] == "ann" and json.loads(body)["your_labels"] == 1
        # The page opened from ann's link keeps ann's token in its cookie (not the run's), and
        # ann's token wins over a cookie of the run's token left from an earlier visit.
        _, headers, _ = client.request("GET", f"/?token={ann_token}", token=False)
        ann_cookie = headers["Set-Cookie"].split(";")[0]
        assert ann_token in ann_cookie
        status, _, body = client.request(
            "GET", "/api/status", headers={"Cookie": ann_cookie}, token=False
        )
        assert json.loads(body)["you"] == "ann"
        _, headers, _ = client.request("GET", f"/?token={TOKEN}", token=False)
        run_cookie = headers["Set-Cookie"].split(";")[0]
        both = {**as_ann, "Cookie": run_cookie}
        status, _, body = client.request("GET", "/api/status", headers=both, token=False)
        assert json.loads(body)["you"] == "ann"
        # An invitation made while the server runs works at once; a made-up token does not.
        assert main(["invite", str(run_dir), "bob"]) == 0
        bob_token = re.search(r"token=([\w-]+)", capsys.readouterr().out).group(1)
        status, _, body = client.request(
            "GET", "/api/status", headers={"X-Rlhp-Token": bob_token}, token=False
        )
        assert json.loads(body)["you"] == "bob"
        bad = client.request("GET", "/api/status", headers={"X-Rlhp-Token": "x" * 32}, token=False)
        assert bad[0] == 401
        # The run's own token still lets a person type a name.
        assert json.loads(client.get("/api/status")[2])["you"] is None
        with store_of(server) as store:
            assert store.labels_per_labeller() == {"ann": 1}
    finally:
        server.stop()
    assert main(["invite", str(run_dir), "no/slash"]) == 2


def test_undo_takes_back_your_own_last_answer_within_the_window(run_dir: Path) -> None:
    server = start_server(run_dir)
    client = Client(server)

    def undo(label_id, labeller):
        body = json.dumps({"label_id": label_id, "labeller": labeller}).encode()
        status, _, reply = client.request(
            "POST", "/api/undo", body, headers={"Content-Type": "application/json"}
        )
        return status, json.loads(reply)

    try:
        qid = client.next("ann")[1]["query_id"]
        status, label = client.label(qid, "left", "ann")
        assert status == 200
        assert undo(label["label_id"], "bob")[0] == 409, "not bob's to take back"
        status, reply = undo(label["label_id"], "ann")
        assert status == 200 and reply["query_id"] == qid
        with store_of(server) as store:
            assert store.count_labels() == 0 and store.get_meta("labels_removed") == 1
        # The same pair comes back to ann (leased to her again), and she answers otherwise.
        assert client.next("ann")[1]["query_id"] == qid
        status, again = client.label(qid, "right", "ann")
        assert status == 200 and again["judgement"] == "right"
        # A new id: the one taken back names the answer that was taken back, never another.
        assert again["label_id"] > label["label_id"]
        with store_of(server) as store:
            old = store._read("SELECT id FROM labels WHERE id=?", (again["label_id"],))[0]
        # Too late: the window is measured from the answer.
        with store_of(server) as store, store._write() as c:
            c.execute("UPDATE labels SET created=created-60 WHERE id=?", (old["id"],))
        status, reply = undo(again["label_id"], "ann")
        assert status == 409 and "too late" in reply["error"]
    finally:
        server.stop()


def test_clips_are_rendered_with_the_runs_own_preset(tmp_path: Path) -> None:
    """The page makes its clip env from the run's config (its choices over the task's preset),
    and from the task's own preset where the directory has no config (imported labels)."""
    from rlhp.config import TrainConfig

    run_dir = tmp_path / "run"
    make_run(run_dir, env_id="MinAtar/Breakout-v1")
    server = LabelServer(run_dir, clip_size=64)
    try:
        presets = server.renderer.painter.presets
        assert presets("MinAtar/Breakout-v1").wrap.keywords["end_penalty"] == -10.0
        TrainConfig(env_id="MinAtar/Breakout-v1", end_penalty=-2.5).save(run_dir / "config.json")
        preset = presets("MinAtar/Breakout-v1")
        assert preset.wrap.keywords["end_penalty"] == -2.5
    finally:
        server.stop()


def test_status_answers_when_a_labellers_agreement_is_not_a_number(run_dir: Path) -> None:
    """A labeller whose answers in a fit were all "equal" has no measurable agreement: the
    store's metrics may hold NaN (older stores) and /api/status still answers, with null."""
    with Store(run_dir, create=False) as store:
        query = store.pending_queries()[0]
        store.add_label(query.id, Judgement.from_answer("equal"), "ann")
        metrics = {"labellers": [{"labeller": "ann", "answers": 1, "agreement": float("nan"),
                                  "error_rate": float("nan")}]}  # fmt: skip
        store.add_model_version("models/v1.pt", 1, metrics)
    server = start_server(run_dir)
    try:
        status, _, body = Client(server).request("GET", "/api/status")
        assert status == 200, body
        ann = next(r for r in json.loads(body)["labellers"] if r["labeller"] == "ann")
        assert ann["agreement"] is None and ann["error_rate"] is None
    finally:
        server.stop()


def _ann_and_client(run_dir: Path, capsys) -> tuple[str, LabelServer]:
    assert main(["invite", str(run_dir), "ann"]) == 0
    token = re.search(r"token=([\w-]+)", capsys.readouterr().out).group(1)
    return token, start_server(run_dir)


def test_the_run_token_cannot_act_as_an_invited_labeller(run_dir: Path, capsys) -> None:
    ann_token, server = _ann_and_client(run_dir, capsys)
    client = Client(server)
    try:
        assert client.request("GET", "/api/next?labeller=ann")[0] == 403
        status, _, body = client.request("GET", "/api/next?labeller=bob")
        assert status == 200
        qid = json.loads(body)["query_id"]
        assert client.label(qid, "left", "ann")[0] == 403  # the run's token, ann's name
        status, reply = client.label(qid, "left", "bob")
        assert status == 200 and reply["labeller"] == "bob"
        undo = {"label_id": reply["label_id"], "labeller": "ann"}
        status, _, _ = client.request("POST", "/api/undo", json.dumps(undo).encode(),
                                      headers={"Content-Type": "application/json"})  # fmt: skip
        assert status == 403
        with store_of(server) as store:
            assert [lab.labeller for lab in store.labels()] == ["bob"]
    finally:
        server.stop()


def test_invitations_are_revoked_listed_and_read_fail_closed(run_dir: Path, capsys) -> None:
    ann_token, server = _ann_and_client(run_dir, capsys)
    client = Client(server)
    as_ann = {"X-Rlhp-Token": ann_token}
    path = run_dir / "invitations.json"
    try:
        assert client.request("GET", "/api/status", headers=as_ann, token=False)[0] == 200
        assert main(["invite", str(run_dir), "--list"]) == 0
        assert capsys.readouterr().out.startswith("ann\tinvited ")
        good = path.read_text()
        # A hand edit with a syntax error: nobody is admitted by an invitation, no 500, and the
        # run's own token still works; mended, ann is back.
        path.write_text(good[:-5])
        assert client.request("GET", "/api/status", headers=as_ann, token=False)[0] == 401
        assert client.request("GET", "/api/status")[0] == 200
        path.write_text(good.replace('"token_sha256"', '"token"'))  # an entry without its hash
        assert client.request("GET", "/api/status", headers=as_ann, token=False)[0] == 401
        path.write_text(good)
        assert client.request("GET", "/api/status", headers=as_ann, token=False)[0] == 200
        assert main(["invite", str(run_dir), "ann", "--revoke"]) == 0
        assert client.request("GET", "/api/status", headers=as_ann, token=False)[0] == 401
        assert main(["invite", str(run_dir), "ann", "--revoke"]) == 2  # nothing left to revoke
    finally:
        server.stop()


def test_invitations_made_at_once_are_all_kept(run_dir: Path) -> None:
    """Invitations made at once (two rlhp invite, say): each one's token, already printed,
    stays valid."""
    from concurrent.futures import ThreadPoolExecutor

    from rlhp.web.invitations import Invitations, invite

    start = threading.Barrier(24)

    def one(k: int) -> str:
        start.wait()
        return invite(run_dir, f"p{k}")

    with ThreadPoolExecutor(24) as pool:
        tokens = list(pool.map(one, range(24)))
    invitations = Invitations(run_dir)
    assert sorted(invitations.labeller(t) or "" for t in tokens) == sorted(
        f"p{k}" for k in range(24)
    )


def test_an_unrenderable_query_is_asked_again_not_waited_for(run_dir: Path) -> None:
    """A query whose clips cannot be rendered is marked "can't show" in the store: no server
    (a restarted one too) leases it again, and the asking step asks another in its place, so a
    run waiting for its first labels is not stuck one short."""
    import numpy as np

    from rlhp.feedback.asking import Asker
    from rlhp.feedback.queries import QueryMaker
    from rlhp.feedback.schedule import LabelSchedule
    from rlhp.feedback.selection import make_selector

    server, broken = _server_that_cannot_render_one(run_dir)
    client = Client(server)
    try:
        status, pair = client.next("ann")
        assert status == 200 and pair["query_id"] != broken
    finally:
        server.stop()
    with Store(run_dir, create=False) as store:
        assert store.unshowable_queries() == {broken}
        assert store.count_showable_queries() == store.count_queries() - 1 == 2
        again = start_server(run_dir)
        try:
            leased = store.lease_query("cat", 60, exclude=store.unshowable_queries())
            assert leased is not None and leased.id != broken
        finally:
            again.stop()
        maker = QueryMaker(store, make_selector("random"), 10, 2000, np.random.default_rng(0))
        asker = Asker(store, maker, LabelSchedule(3, 100, initial_fraction=1.0), 3, 2000, None)
        assert asker.step(0, None) == 3
        assert store.count_queries() == 4 and store.count_showable_queries() == 3


def test_people_labelling_are_asked_for_pairs_ahead_of_the_schedule_up_to_the_budget(
    tmp_path: Path,
) -> None:
    """A crowd takes a round's queries in seconds: while people label, the asking step keeps
    ``ask_ahead`` open answers for each of them, beyond what the schedule has due, never past
    the budget; with nobody labelling, or ``ask_ahead`` 0, it keeps to the schedule."""
    from rlhp.feedback.asking import Asker
    from rlhp.feedback.queries import QueryMaker
    from rlhp.feedback.schedule import LabelSchedule
    from rlhp.feedback.selection import make_selector

    make_run(tmp_path, n_segments=12, n_queries=3)
    with Store(tmp_path, create=False) as store:
        maker = QueryMaker(store, make_selector("random"), 10, 2000, np.random.default_rng(0))
        schedule = LabelSchedule(3, 10**6, initial_fraction=1.0)  # 3 due, and no more for long

        def asker(budget: int, ahead: int, batch: int = 1) -> None:
            Asker(store, maker, schedule, budget, 2000, None, ask_ahead=ahead).step(
                10, None, min_batch=batch
            )

        asker(40, 2)
        assert store.count_queries() == 3  # nobody labels
        first = store.pending_queries()
        store.add_label(first[0].id, Judgement.from_answer("left"), "ann")
        assert store.lease_query("bob", 60) is not None  # bob has a pair in front of him
        assert store.people_labelling(60) == 2
        asker(40, 0)
        assert store.count_queries() == 3  # the schedule alone
        asker(40, 2)
        assert store.count_open_answers() == 4 and store.count_queries() == 5  # 2 for each
        asker(40, 2)
        assert store.count_queries() == 5  # enough open: nothing more
        store.note_waiting("cat")  # asked for a pair and found none: labelling too
        assert store.people_labelling(60) == 3
        asker(40, 2, batch=4)
        assert store.count_queries() == 9  # 2 short, topped up by a batch of 4
        asker(10, 5)
        assert store.count_queries() == 10  # 15 wanted open, the budget allows one more
        # A synthetic teacher answers as asked: nothing ahead (oracle answers them all).
        from rlhp.feedback.teachers import make_teacher

        teacher = make_teacher("oracle", np.random.default_rng(0))
        Asker(store, maker, schedule, 40, 2000, teacher, ask_ahead=2).step(10, None)
        assert store.count_queries() == 10 and store.count_open_answers() == 0


def test_someone_who_finds_no_pair_counts_as_labelling(tmp_path: Path) -> None:
    make_run(tmp_path, n_queries=1)
    server = start_server(tmp_path)
    client = Client(server)
    try:
        assert client.next("ann")[0] == 200  # ann holds the only pair
        assert client.next("bob")[0] == 204  # bob finds none
        with Store(tmp_path, create=False) as store:
            assert store.people_labelling(60) == 2  # ann by her lease, bob by his wait
    finally:
        server.stop()


def test_open_answers_count_each_answer_a_query_still_wants(tmp_path: Path) -> None:
    ids = make_run(tmp_path, n_queries=2, answers_wanted=3)
    with Store(tmp_path, create=False) as store:
        assert store.count_open_answers() == 6
        store.add_label(ids[0], Judgement.from_answer("left"), "ann")
        assert store.count_open_answers() == 5
        store.mark_unshowable(ids[1])
        assert store.count_open_answers() == 2


def test_an_invited_labeller_sees_only_their_own_standing(run_dir: Path, capsys) -> None:
    ann_token, server = _ann_and_client(run_dir, capsys)
    client = Client(server)
    try:
        for name in ("bob", "cat"):
            status, _, body = client.request("GET", f"/api/next?labeller={name}")
            assert client.label(json.loads(body)["query_id"], "left", name)[0] == 200
        status, _, body = client.request("GET", "/api/status", headers={"X-Rlhp-Token": ann_token},
                                         token=False)  # fmt: skip
        assert status == 200 and [r["labeller"] for r in json.loads(body)["labellers"]] == []
        owner = json.loads(client.request("GET", "/api/status")[2])["labellers"]
        assert sorted(r["labeller"] for r in owner) == ["bob", "cat"]  # the run's token: all
    finally:
        server.stop()


def test_a_local_page_answers_only_to_local_host_names(client: Client) -> None:
    """DNS rebinding: a page elsewhere whose name now points at 127.0.0.1 is refused, with the
    run's token or without; the local names are served."""
    port = client.server.port
    for host in ("evil.example", f"evil.example:{port}", "10.0.0.7"):
        status, _, body = client.request("GET", "/api/status", headers={"Host": host})
        assert status == 403 and b"local address" in body, (host, status)
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", "localhost"):
        assert client.request("GET", "/api/status", headers={"Host": host})[0] == 200, host


@pytest.mark.slow
def test_rlhp_label_stops_with_one_line_when_its_run_directory_vanishes(run_dir: Path) -> None:
    """The store or the clip folder removed under a serving page: it stops, with one line and
    exit code 2, within a few seconds; before, it kept answering 204s and logging render
    failures."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", "label", str(run_dir), "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout.readline().startswith("labelling page: ")
        for path in sorted(run_dir.iterdir(), reverse=True):
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 2, err[-1000:]
    lines = [line for line in err.splitlines() if line.startswith("rlhp: error:")]
    assert len(lines) == 1 and "is gone; the labelling page stopped" in lines[0], err[-1000:]


@pytest.mark.slow
def test_rlhp_label_exits_on_sigterm_after_rendering_a_classic_control_clip(tmp_path: Path) -> None:
    """Pendulum's renderer is pygame, and SDL takes SIGTERM for itself when it starts unless
    told not to: a page that had rendered one clip kept serving after SIGTERM, for ever."""
    make_run(tmp_path, env_id="Pendulum-v1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", "label", str(tmp_path), "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env={**os.environ, "RLHP_TOKEN": TOKEN},
    )  # fmt: skip
    try:
        port = int(re.search(r"http://[^/]+:(\d+)/", proc.stdout.readline()).group(1))
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        conn.request("GET", "/api/next?labeller=ann", headers={"X-Rlhp-Token": TOKEN})
        response = conn.getresponse()
        assert response.status == 200 and len(json.loads(response.read())["clips"]) == 2
        conn.close()
        started = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=15)
        assert time.monotonic() - started < 10
        assert proc.returncode in (-signal.SIGTERM, 143)
    finally:
        proc.kill()
        proc.wait()


# -- connections that ask nothing -------------------------------------------------------------


def _connect(port: int, source: str = "127.0.0.1") -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=10, source_address=(source, 0))
    return s


def _closed_within(s: socket.socket, seconds: float) -> bytes | None:
    """What the server sent before closing ``s`` within ``seconds`` (None: still open)."""
    s.settimeout(seconds)
    got = b""
    try:
        while True:
            chunk = s.recv(4096)
            if not chunk:
                return got
            got += chunk
    except TimeoutError:
        return None
    except ConnectionResetError:
        return got


def test_a_connection_that_sends_nothing_or_half_a_header_is_closed(server, monkeypatch):
    import rlhp.web.guard as guard

    monkeypatch.setattr(guard, "HEADER_SECONDS", 1.0)
    idle = _connect(server.port)
    half = _connect(server.port)
    half.sendall(b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
    try:
        assert _closed_within(idle, 5) is not None, "an idle connection stayed open"
        answer = _closed_within(half, 5)
        assert answer is not None and answer.startswith(b"HTTP/1.1 408"), answer
    finally:
        idle.close()
        half.close()


def test_a_huge_request_header_is_refused(server):
    s = _connect(server.port)
    try:
        s.sendall(b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 100_000)
        answer = _closed_within(s, 10)
        assert answer is not None and answer.startswith(b"HTTP/1.1 431"), answer
    finally:
        s.close()


def test_valid_requests_are_answered_beside_hundreds_of_idle_connections(client: Client):
    """300 connections from four other addresses that send nothing (past the old limit of 256
    connections, which then answered every request 503); one address holds no more than its
    share, and the page still answers its own labeller at once."""
    import rlhp.web.guard as guard

    idle = []
    try:
        for k in range(300):
            idle.append(_connect(client.server.port, f"127.0.0.{2 + k % 4}"))
        time.sleep(0.5)
        started = time.monotonic()
        assert client.request("GET", "/api/status")[0] == 200
        assert time.monotonic() - started < 2.0
        # Each address got at most its share: the rest were closed at once.
        dropped = sum(_closed_within(s, 0.05) is not None for s in idle[: 8 * guard.MAX_PER_CLIENT])
        assert dropped >= 300 - 4 * guard.MAX_PER_CLIENT
    finally:
        for s in idle:
            s.close()


def test_moments_and_ratings_are_answered_through_the_api(tmp_path: Path):
    """A query that asks for moments and ratings: the page's key press is credited to the
    steps seen just before it, a span is kept as marked, ratings as given; what a query does
    not ask for, or a moment off the clip, is refused with why."""
    make_run(tmp_path, n_queries=0, steps=30)
    with Store(tmp_path) as store:
        ids = [s.id for s in store.recent_segments(10)]
        asked = store.add_queries(
            [(ids[0], ids[1])], None, "random", 0, asks=("pairs", "moments", "ratings")
        )[0]
        pairs_only = store.add_queries([(ids[2], ids[3])], None, "random", 0)[0]
    server = start_server(tmp_path)
    try:
        client = Client(server)
        status, query = client.next("ann")
        assert status == 200 and query["query_id"] == asked
        assert query["asks"] == ["pairs", "moments", "ratings"]
        clip = query["clips"][1]
        assert clip["steps"] == 30
        # Played at its own speed, or at 20 steps a second if that is slower.
        per_second = min(clip["steps"] * clip["fps"] / clip["frames"], 20.0)
        answer = {
            "query_id": asked,
            "labeller": "ann",
            "judgement": "left",
            "moments": [
                {"position": 1, "step": 25, "good": False},
                {"position": 0, "start": 3, "end": 9, "good": True},
            ],
            "ratings": [{"position": 0, "value": 4}, {"position": 1, "value": 2}],
            "seconds": 6.5,
        }
        body = json.dumps(answer).encode()
        status, _, reply = client.request(
            "POST", "/api/label", body, headers={"Content-Type": "application/json"}
        )
        assert status == 200, reply
        stored = json.loads(reply)
        late = 25 + 1 - int(0.2 * per_second)
        early = 25 - int(np.ceil(1.0 * per_second))
        assert stored["moments"] == [[0, 3, 9, 1], [1, max(0, early), late, -1]]
        assert stored["ratings"] == [[0, 4], [1, 2]] and stored["judgement"] == "left"

        status, query = client.next("ann")
        assert query["query_id"] == pairs_only and query["asks"] == ["pairs"]
        refused = {
            "not moments": {"moments": [{"position": 0, "start": 0, "end": 2, "good": True}]},
            "press \\(step\\) or a span": {
                "moments": [{"position": 0, "step": 1, "start": 0, "end": 2, "good": True}]
            },
            "rating": {"ratings": [{"position": 0, "value": 6}]},
        }
        for message, extra in refused.items():
            body = json.dumps({"query_id": pairs_only, "labeller": "ann", **extra}).encode()
            status, _, reply = client.request(
                "POST", "/api/label", body, headers={"Content-Type": "application/json"}
            )
            assert status in (409, 422) and re.search(message, reply.decode()), reply
        with Store(tmp_path) as store:
            assert store.count_labels() == 1
    finally:
        server.stop()


def test_a_correction_names_an_action_the_run_has(tmp_path: Path):
    """A query asking for corrections tells the page the run's actions (a MuJoCo robot's
    actuators); a correction of one of them is stored, one of a dimension the robot lacks is
    refused."""
    make_run(tmp_path, n_queries=0, steps=8)
    with Store(tmp_path) as store:
        ids = [s.id for s in store.recent_segments(10)]
        (asked,) = store.add_queries([(ids[0], ids[1])], None, "random", 0, asks=["corrections"])
    server = start_server(tmp_path)
    try:
        client = Client(server)
        status, query = client.next("ann")
        assert status == 200 and query["asks"] == ["corrections"]
        assert query["actions"] == {"kind": "continuous", "names": ["slide"]}  # the cart

        def send(correction: dict) -> tuple[int, bytes]:
            body = json.dumps(
                {"query_id": asked, "labeller": "ann", "corrections": [correction]}
            ).encode()
            status, _, reply = client.request(
                "POST", "/api/label", body, headers={"Content-Type": "application/json"}
            )
            return status, reply

        status, reply = send({"position": 1, "step": 3, "dimension": 1, "direction": 1})
        assert status == 422 and b"dimensions 0" in reply
        status, reply = send({"position": 1, "step": 3, "dimension": 0, "direction": -1})
        assert status == 200, reply
        assert json.loads(reply)["corrections"] == [[1, 3, 0, -1]]
    finally:
        server.stop()
