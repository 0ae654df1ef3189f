"""The labelling page in a real browser: Debian's headless Chromium driven by Playwright."""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from rlhp.core.judgements import Correction, Judgement, Moment, Rating
from rlhp.store import Store
from rlhp.web.server import LabelServer
from test_web_api import ENV_ID, TOKEN, make_run

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

# The page shows a query and its pair can be answered.
PAIR_READY = "() => window.rlhp.current && !document.getElementById('answer-left').disabled"

pytestmark = [
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason="needs Debian's chromium (apt-get install chromium)"
    ),
    pytest.mark.skipif(importlib.util.find_spec("playwright") is None, reason="needs playwright"),
]


def wait_for_labels(store: Store, n: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while store.count_labels() < n and time.monotonic() < deadline:
        time.sleep(0.05)


def frames(page) -> list[int | None]:
    return page.evaluate(
        "() => ['left', 'right'].map((id) => {"
        "  const f = document.getElementById(id).dataset.frame;"
        "  return f === undefined ? null : Number(f); })"
    )


def lit_pixels(page, canvas_id: str) -> int:
    """How many pixels of a canvas differ from its first pixel (0 for a blank canvas)."""
    return page.evaluate(
        "(id) => { const c = document.getElementById(id);"
        "  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
        "  let n = 0; for (let i = 0; i < d.length; i += 4) {"
        "    if (Math.abs(d[i] - d[0]) + Math.abs(d[i+1] - d[1]) + Math.abs(d[i+2] - d[2]) > 30) n++; }"
        "  return n; }",
        canvas_id,
    )


def open_page(playwright, url: str):
    """Headless Chromium on ``url``: the browser, the page, and the page's script errors."""
    browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(url)
    return browser, page, errors


@contextmanager
def browsing(url: str, ready: str = "", timeout: float = 60_000) -> Iterator[tuple]:
    """Chromium's page on ``url`` once the script ``ready`` holds, and its script errors."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser, page, errors = open_page(p, url)
        try:
            if ready:
                page.wait_for_function(ready, timeout=timeout)
            yield page, errors
        finally:
            browser.close()


@contextmanager
def serving(run_dir: Path, **options) -> Iterator[tuple[LabelServer, Store]]:
    """A LabelServer on ``run_dir`` (the tests' token, 96-pixel clips) and the run's store."""
    server = LabelServer(run_dir, token=TOKEN, **{"clip_size": 96, **options}).start()
    store = Store(run_dir, create=False)
    try:
        yield server, store
    finally:
        store.close()
        server.stop()


def one_query(run_dir: Path, asks: tuple[str, ...], steps: int, env_id: str = ENV_ID) -> int:
    """A run of two segments and one query over both, asking for ``asks``: the query's id."""
    make_run(run_dir, n_segments=2, n_queries=0, steps=steps, env_id=env_id)
    with Store(run_dir) as store:
        ids = [s.id for s in reversed(store.recent_segments(2))]
        (asked,) = store.add_queries([ids], None, "random", 0, asks=asks)
    return asked


@pytest.mark.slow
def test_page_plays_both_clips_and_records_answers(tmp_path: Path) -> None:
    # Four pairs: the page's first load (before the reload below) leases one to an anonymous id.
    make_run(tmp_path, n_segments=4, n_queries=4, steps=12)
    with serving(tmp_path) as (server, store):
        with browsing(server.url) as (page, errors):
            # The token moved from the address to the page's cookie at the first load.
            assert page.evaluate("() => location.search") == ""
            # The name a labeller typed earlier is kept in localStorage and used from the start.
            page.evaluate("() => localStorage.setItem('rlhpLabeller', 'tester')")
            page.reload()
            assert page.input_value("#labeller") == "tester"
            page.wait_for_function(
                "() => !document.getElementById('answer-left').disabled", timeout=60_000
            )
            # Both clips play: the frame advances on both canvases, in step, and shows a scene.
            first = frames(page)
            page.wait_for_timeout(400)
            later = frames(page)
            assert None not in first and None not in later
            assert later[0] != first[0] and later[1] != first[1]
            assert abs(later[0] - later[1]) <= 1, "the two clips play in sync"
            assert lit_pixels(page, "left") > 100 and lit_pixels(page, "right") > 100
            shown = page.evaluate("() => window.rlhp.current.query_id")
            assert page.inner_text("#instructions").startswith("Look at the clips")

            page.keyboard.press("ArrowLeft")
            wait_for_labels(store, 1)
            page.wait_for_function(
                f"() => window.rlhp.current && window.rlhp.current.query_id !== {shown}"
                " && !document.getElementById('answer-right').disabled",
                timeout=60_000,
            )
            second = page.evaluate("() => window.rlhp.current.query_id")
            page.click("#answer-right")
            wait_for_labels(store, 2)
            page.wait_for_function(
                "() => document.getElementById('labels').textContent === '2'", timeout=30_000
            )
            # A mistyped key: u takes the answer back and shows that pair again.
            page.wait_for_function(
                "() => !document.getElementById('undo').hidden"
                " && !document.getElementById('answer-right').disabled",
                timeout=60_000,
            )
            page.keyboard.press("u")
            page.wait_for_function(
                f"() => window.rlhp.current && window.rlhp.current.query_id === {second}"
                " && !document.getElementById('answer-left').disabled",
                timeout=60_000,
            )
            assert store.count_labels() == 1
            page.keyboard.press("ArrowLeft")
            wait_for_labels(store, 2)
            assert not errors
        labels = store.labels()
        assert [(b.judgement.answer, b.labeller) for b in labels] == [
            ("left", "tester"),
            ("left", "tester"),  # the second answer, "right", was taken back and given again
        ]
        assert labels[0].query_id == shown and labels[1].query_id == second != shown
        # The page's stopwatch: each answer's time from its clips being shown, under the
        # whole test's length.
        assert all(b.seconds is not None and 0 < b.seconds < 300 for b in labels), labels


def clip_frames(page, n: int) -> list[int | None]:
    return page.evaluate(
        "(n) => Array.from({length: n}, (_, i) => {"
        "  const f = document.getElementById('clip-' + i).dataset.frame;"
        "  return f === undefined ? null : Number(f); })",
        n,
    )


@pytest.mark.slow
def test_page_ranks_four_clips_by_keyboard(tmp_path: Path) -> None:
    """Issue 12: a query over four clips is shown as four clips playing in sync; the person
    orders them by keyboard (best first, = for a tie) and the tiers land in the store."""
    make_run(tmp_path, n_segments=4, n_queries=0, steps=12)
    with Store(tmp_path) as store:
        ids = [s.id for s in reversed(store.recent_segments(4))]
        (ranked,) = store.add_queries([ids], None, "random", 48)
        (pair,) = store.add_queries([ids[:2]], None, "random", 48)
        # Two people labelled before, and the reward model rated them: the page lists them.
        done = store.add_queries([ids[2:], ids[1:3]], None, "random", 48)
        store.add_label(done[0], Judgement.from_answer("left"), "ann")
        store.add_label(done[1], Judgement.from_answer("right"), "bob")
        store.add_model_version("reward-v00001.pt", 2, {"labellers": [
            {"labeller": "ann", "answers": 1, "agreement": 1.0, "error_rate": 0.08},
            {"labeller": "bob", "answers": 1, "agreement": 0.0, "error_rate": 0.61},
        ]})  # fmt: skip
    with serving(tmp_path) as (server, store):
        four_shown = "() => window.rlhp.current && window.rlhp.current.clips.length === 4"
        with browsing(server.url, ready=four_shown) as (page, errors):
            assert page.inner_text("h1") == "Rank the clips, best first"
            assert page.is_hidden("#pair-answers") and page.is_visible("#rank-answers")
            first = clip_frames(page, 4)
            page.wait_for_timeout(400)
            later = clip_frames(page, 4)
            assert None not in first and None not in later
            assert all(b != a for a, b in zip(first, later, strict=True)), "all four play"
            assert max(later) - min(later) <= 1, "in sync"
            assert all(lit_pixels(page, f"clip-{i}") > 100 for i in range(4))
            page.wait_for_function(
                "() => !document.getElementById('labellers-box').hidden", timeout=30_000
            )
            table = page.inner_text("#labellers-table")
            assert "bob\t1\t0.00\t0.61" in table and "ann\t1\t1.00\t0.08" in table
            # Clip 3 best, clip 1 tied with it, then 4, then 2; a slip (2 too early) is
            # taken back with Backspace. Enter does nothing until all four are placed.
            for key in ["3", "=", "1", "2", "Backspace", "4", "Enter"]:
                page.keyboard.press(key)
            assert store.count_labels() == 2
            assert page.inner_text("#clips").count("tied 1st") == 2
            page.keyboard.press("2")
            page.keyboard.press("Enter")
            wait_for_labels(store, 3)
            # The next query is a pair: the page switches back to two clips and the arrows.
            page.wait_for_function(
                f"() => window.rlhp.current && window.rlhp.current.query_id === {pair}"
                " && !document.getElementById('answer-left').disabled",
                timeout=60_000,
            )
            assert page.inner_text("h1") == "Which clip is better?"
            page.keyboard.press("ArrowRight")
            wait_for_labels(store, 4)
            assert not errors
        by_query = {b.query_id: b.judgement for b in store.labels()}
        assert by_query[ranked] == Judgement.ranking([[2, 0], [3], [1]], 4)
        assert by_query[pair] == Judgement.from_answer("right")


@pytest.mark.slow
def test_a_melody_run_with_a_person_serves_sound_they_hear_and_answer(tmp_path: Path) -> None:
    """`rlhp train --env rlhp/Melody-v0 --teacher human`: the run's own page, in a browser.
    s plays the left melody then the right one, each to its end, the piano roll's cursor
    following the sound; d plays the right one again; the answer given by key is in the run's
    store."""
    import subprocess
    import sys

    run_dir = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlhp.cli", "train", "--env", "rlhp/Melody-v0", "--teacher",
         "human", "--steps", "2000", "--labels", "8", "--run-dir", str(run_dir),
         "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        for line in proc.stdout:
            if line.startswith("labelling page: "):
                break
        url = (run_dir / "page.url").read_text().strip()
        answerable = "() => !document.getElementById('answer-left').disabled"
        with browsing(url, ready=answerable, timeout=120_000) as (page, errors):
            kinds = page.evaluate("() => window.rlhp.current.clips.map((c) => c.kind)")
            assert kinds == ["sound", "sound"]
            assert page.inner_text("#message").startswith("Listen: a plays the left")
            assert frames(page) == [0, 0]  # silent: the roll waits at its first step
            page.keyboard.press("s")
            page.wait_for_function(  # the left one plays, its cursor moving
                "() => Number(document.getElementById('left').dataset.frame) >= 4",
                timeout=30_000,
            )
            assert page.evaluate("() => window.rlhp.players.right.audio.paused")
            page.wait_for_function(
                "() => window.rlhp.heard.left === 1 && window.rlhp.heard.right === 1",
                timeout=30_000,
            )
            page.keyboard.press("d")  # the right one alone, again
            page.wait_for_function("() => window.rlhp.heard.right === 2", timeout=30_000)
            assert page.evaluate("() => window.rlhp.heard.left") == 1
            shown = page.evaluate("() => window.rlhp.current.query_id")
            page.keyboard.press("ArrowLeft")
            with Store(run_dir, create=False) as store:
                wait_for_labels(store, 1)
                (label,) = store.labels()
            assert label.query_id == shown and label.judgement.answer == "left"
            assert not errors
    finally:
        proc.terminate()
        proc.wait(timeout=60)


def timeline_drag(page, bar: str, steps: int, start: int, end: int, bad: bool = False) -> None:
    """Drag along a clip's timeline from step ``start`` to step ``end`` (both included)."""
    box = page.locator(bar).bounding_box()
    y = box["y"] + box["height"] / 2

    def x(step: int) -> float:
        return box["x"] + (step + 0.5) / steps * box["width"]

    page.mouse.move(x(start), y)
    if bad:
        page.keyboard.down("Shift")
    page.mouse.down()
    page.mouse.move((x(start) + x(end)) / 2, y, steps=3)
    page.mouse.move(x(end), y, steps=3)
    page.mouse.up()
    if bad:
        page.keyboard.up("Shift")


def timeline_colour(page, bar_id: str, steps: int, step: float) -> list[int]:
    """The colour (r, g, b) a timeline is drawn in at ``step``, halfway up."""
    return page.evaluate(
        "([id, steps, step]) => { const c = document.getElementById(id);"
        "  const x = Math.floor((step + 0.5) / steps * c.width);"
        "  return Array.from(c.getContext('2d').getImageData(x, c.height / 2, 1, 1).data)"
        "    .slice(0, 3); }",
        [bar_id, steps, step],
    )


@pytest.mark.slow
def test_page_marks_moments_by_key_and_on_the_timeline(tmp_path: Path) -> None:
    """A pair that also asks for moments: b pressed while the right clip plays marks what was
    just seen bad; spans dragged on the timelines (Shift: bad) mark exactly their steps; c
    clears a slip; the arrow answers the pair and carries the moments into the store."""
    steps = 40  # shown in 20 frames: frame k shows step round(k * 39 / 19)
    asked = one_query(tmp_path, ("pairs", "moments"), steps)
    with serving(tmp_path, max_frames=20) as (server, store):
        with browsing(server.url, ready=PAIR_READY) as (page, errors):
            # The page's clock runs from its load: when the clips were shown, answered, stored.
            shown_ms = page.evaluate("() => window.rlhp.current.shownAt")
            clip = page.evaluate("() => window.rlhp.current.clips[1]")
            assert page.evaluate("() => window.rlhp.current.asks") == ["pairs", "moments"]
            assert clip["steps"] == steps and clip["frames"] == 20
            # 25 steps a second at the task's own speed: played at 20 (10 frames a second).
            assert steps * clip["fps"] / clip["frames"] == 25.0
            assert page.evaluate("() => window.rlhp.players.right.fps") == 10.0
            assert page.is_visible("#left-timeline") and page.is_visible("#right-timeline")
            assert page.is_visible("#mark-mode") and page.is_hidden("#extras-send")
            assert page.is_hidden("#left + figcaption + .extras .rating")
            assert "[g] marks" not in page.inner_text("#extra-help")
            assert "g marks what you just saw good" in page.inner_text("#extra-help")
            # The first clip has the focus; Tab moves it to the other one, visibly.
            assert page.evaluate(
                "() => document.getElementById('left').parentElement.classList.contains('focus')"
            )
            page.keyboard.press("Tab")
            assert page.evaluate("() => window.rlhp.focus") == 1
            assert "in focus" in page.evaluate(
                "() => getComputedStyle(document.querySelector('#right + figcaption'),"
                " '::after').content"
            )
            # b while the right clip plays, at a step well inside it (no loop back between
            # reading the step and the key's arrival).
            page.wait_for_function(
                "() => { const f = Number(document.getElementById('right').dataset.frame);"
                "  return f >= 5 && f <= 9; }",
                timeout=30_000,
                polling=5,
            )
            before = int(page.evaluate("() => document.getElementById('right').dataset.step"))
            page.keyboard.press("b")
            after = int(page.evaluate("() => document.getElementById('right').dataset.step"))
            (press,) = page.evaluate("() => window.rlhp.marks")
            assert press["position"] == 1 and press["good"] is False
            assert before <= press["step"] <= after, (before, press, after)
            # A slip on the left timeline, cleared with c (the drag gave the left the focus).
            timeline_drag(page, "#left-timeline", steps, 20, 25)
            assert page.evaluate("() => window.rlhp.focus") == 0
            assert len(page.evaluate("() => window.rlhp.marks")) == 2
            page.keyboard.press("c")
            assert page.evaluate("() => window.rlhp.marks") == [press]
            # Steps 3 … 8 of the left clip good, 30 … 35 of the right one bad (Shift).
            timeline_drag(page, "#left-timeline", steps, 3, 8)
            timeline_drag(page, "#right-timeline", steps, 35, 30, bad=True)
            green = timeline_colour(page, "left-timeline", steps, 5)
            red = timeline_colour(page, "right-timeline", steps, 33)
            assert green[1] > green[0] + 50 and green[1] > green[2] + 50, green
            assert red[0] > red[1] + 50 and red[0] > red[2] + 50, red
            assert timeline_colour(page, "left-timeline", steps, 15) == [233, 236, 241]
            marks = page.evaluate("() => window.rlhp.marks")
            assert marks[1:] == [
                {"position": 0, "good": True, "start": 3, "end": 9},
                {"position": 1, "good": False, "start": 30, "end": 36},
            ]
            answer_ms = page.evaluate("() => performance.now()")
            page.keyboard.press("ArrowLeft")
            wait_for_labels(store, 1)
            stored_ms = page.evaluate("() => performance.now()")
            assert not errors
        (label,) = store.labels()
        assert label.query_id == asked and label.judgement.answer == "left"
        per_second = min(steps * clip["fps"] / clip["frames"], 20.0)
        pressed = Moment.from_press(1, press["step"], False, per_second, steps)
        assert set(label.judgement.moments) == {
            Moment(0, 3, 9, True),  # exactly the steps marked
            Moment(1, 30, 36, False),
            pressed,  # what was seen before the press
        }
        assert pressed.end <= press["step"] and pressed.start < pressed.end
        assert label.judgement.ratings == ()
        print(
            f"\nmoments query: page load to clips shown {shown_ms / 1000:.2f} s, marking "
            f"(scripted) {(answer_ms - shown_ms) / 1000:.2f} s, answer to stored "
            f"{(stored_ms - answer_ms) / 1000:.2f} s; page load to first answer stored "
            f"{stored_ms / 1000:.2f} s"
        )


@pytest.mark.slow
def test_page_rates_clips_by_keyboard_and_sends_with_enter(tmp_path: Path) -> None:
    """A query that asks only for ratings: no pair answers, a Send button that waits for a
    rating; 4 rates the clip in focus (and moves the focus on), 2 the next, Enter sends; u takes
    the answer back with its ratings."""
    asked = one_query(tmp_path, ("ratings",), steps=12)
    ratings_shown = (
        "() => window.rlhp.current && document.querySelector('.rating')"
        " && !document.querySelector('#left + figcaption + .extras .rating').hidden"
    )
    with serving(tmp_path) as (server, store):
        with browsing(server.url, ready=ratings_shown) as (page, errors):
            assert page.inner_text("h1") == "Rate each clip"
            assert page.is_hidden("#pair-answers") and page.is_hidden("#rank-answers")
            assert page.is_hidden("#left-timeline") and page.is_hidden("#mark-mode")
            assert page.is_visible("#extras-send") and page.is_disabled("#extras-send")
            page.keyboard.press("Enter")  # nothing rated yet: nothing sent
            page.keyboard.press("4")
            assert page.evaluate("() => window.rlhp.focus") == 1
            assert page.is_enabled("#extras-send")
            page.keyboard.press("2")
            on = page.evaluate(
                "() => Array.from(document.querySelectorAll('button.rate.on'),"
                " (b) => b.closest('figure').dataset.position + ':' + b.dataset.value)"
            )
            assert on == ["0:4", "1:2"]
            assert store.count_labels() == 0
            page.keyboard.press("Enter")
            wait_for_labels(store, 1)
            # u takes the answer back: the clips come back with the ratings they were given,
            # and changing one keeps the other.
            page.wait_for_function("() => !document.getElementById('undo').hidden")
            page.keyboard.press("u")
            page.wait_for_function(
                f"() => window.rlhp.current && window.rlhp.current.query_id === {asked}"
                " && document.querySelectorAll('button.rate.on').length === 2",
                timeout=60_000,
            )
            assert store.count_labels() == 0
            assert page.is_enabled("#extras-send")
            page.keyboard.press("5")
            page.keyboard.press("Enter")
            wait_for_labels(store, 1)
            assert not errors
        (label,) = store.labels()
        assert label.query_id == asked
        assert label.judgement.ratings == (Rating(0, 5), Rating(1, 2))
        assert label.judgement.tiers == () and label.judgement.moments == ()
        assert label.seconds is not None and label.seconds > 0


def shown_step(page, canvas_id: str) -> tuple[int, bool]:
    """The step a clip shows and whether it is paused there."""
    step, held = page.evaluate(
        "(id) => { const c = document.getElementById(id);"
        "  return [Number(c.dataset.step), window.rlhp.players[id].held !== null]; }",
        canvas_id,
    )
    return step, held


def wait_for_step(page, canvas_id: str, step: int) -> None:
    """Until the clip ``canvas_id`` is paused and shows ``step``."""
    page.wait_for_function(
        "([id, step]) => window.rlhp.players[id].held !== null"
        "  && Number(document.getElementById(id).dataset.step) === step",
        arg=[canvas_id, step],
        timeout=10_000,
        polling=5,
    )


def pause_at(page, canvas_id: str, step: int, frames: int) -> None:
    """k pauses the clip in focus; , back to its first frame, then . on to ``step`` (the clip
    shows one step per frame)."""
    page.keyboard.press("k")
    for _ in range(frames):
        page.keyboard.press(",")
    wait_for_step(page, canvas_id, 0)
    for _ in range(step):
        page.keyboard.press(".")
    wait_for_step(page, canvas_id, step)


def listed(page, canvas_id: str) -> str:
    """The corrections listed under a clip, as one line of words."""
    text = page.inner_text(f"#{canvas_id} + figcaption + .extras .corrections")
    return " ".join(text.split())


def is_purple(colour: list[int]) -> bool:
    r, g, b = colour
    return b > g + 60 and r > g + 40


@pytest.mark.slow
def test_page_corrects_a_continuous_action_by_keyboard(tmp_path: Path) -> None:
    """A HalfCheetah pair that also asks for corrections: the page lists the robot's six
    actuators; k pauses the right clip, , and . step it to step 5, ] ] picks the third actuator
    and - asks for less of it there. A slip (+ a step on) is taken back with z, one on the left
    clip cleared with c; the arrow answers the pair, and the correction is in the store."""
    steps = 12
    asked = one_query(tmp_path, ("pairs", "corrections"), steps, env_id="HalfCheetah-v5")
    with serving(tmp_path) as (server, store):
        with browsing(server.url, ready=PAIR_READY) as (page, errors):
            query = page.evaluate("() => window.rlhp.current")
            assert query["asks"] == ["pairs", "corrections"]
            names = ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"]
            assert query["actions"] == {"kind": "continuous", "names": names}
            assert all(c["frames"] == steps for c in query["clips"])
            assert page.inner_text("h1") == "Which clip is better?"
            assert page.is_visible("#correct-panel") and page.is_visible("#right-timeline")
            assert page.is_hidden("#mark-mode") and page.is_hidden("#extras-send")
            assert page.is_hidden("#left + figcaption + .extras .rating")
            dims = page.locator("#correct-choices .dimension .name").all_inner_texts()
            assert dims == names
            help_text = page.inner_text("#extra-help")
            assert "k (or Space) pauses" in help_text
            assert "- says it should have done less of the dimension picked" in help_text
            assert "z takes the clip's last correction back" in help_text
            # The right clip: paused at step 5; the third actuator; less of it.
            page.keyboard.press("Tab")
            pause_at(page, "right", 5, steps)
            assert "at step 5 (paused)" in page.inner_text("#correct-where")
            page.keyboard.press("]")
            page.keyboard.press("]")
            assert page.evaluate("() => window.rlhp.dimension") == 2
            page.keyboard.press("-")
            made = {"position": 1, "step": 5, "dimension": 2, "direction": -1}
            assert page.evaluate("() => window.rlhp.corrections") == [made]
            # Listed under the clip and drawn on its timeline (a purple triangle at step 5).
            assert listed(page, "right") == ("step 5 → less bfoot ×")
            top = page.evaluate(
                "([steps, step]) => { const c = document.getElementById('right-timeline');"
                "  const x = Math.floor((step + 0.5) / steps * c.width);"
                "  return Array.from(c.getContext('2d').getImageData(x, 2, 1, 1).data)"
                "    .slice(0, 3); }",
                [steps, 5],
            )
            assert is_purple(top), top
            # A slip one step on (more of it), taken back with z.
            page.keyboard.press(".")
            wait_for_step(page, "right", 6)
            page.keyboard.press("+")
            assert len(page.evaluate("() => window.rlhp.corrections")) == 2
            page.keyboard.press("z")
            assert page.evaluate("() => window.rlhp.corrections") == [made]
            # Another on the left clip, made while it plays (it pauses there), cleared by c.
            page.keyboard.press("Shift+Tab")
            assert page.evaluate("() => window.rlhp.focus") == 0
            assert shown_step(page, "left")[1] is False
            page.keyboard.press("=")
            (left,) = [c for c in page.evaluate("() => window.rlhp.corrections") if
                       c["position"] == 0]  # fmt: skip
            assert shown_step(page, "left") == (left["step"], True)
            page.keyboard.press("c")
            assert page.evaluate("() => window.rlhp.corrections") == [made]
            assert listed(page, "left") == ""
            # k plays the left clip on; the right one stays paused (at step 6, after the slip).
            page.keyboard.press("k")
            assert shown_step(page, "left")[1] is False
            assert shown_step(page, "right") == (6, True)
            page.keyboard.press("ArrowRight")
            wait_for_labels(store, 1)
            assert not errors
        (label,) = store.labels()
        assert label.query_id == asked and label.judgement.answer == "right"
        assert label.judgement.corrections == (Correction(1, 5, dimension=2, direction=-1),)
        assert label.judgement.moments == () and label.judgement.ratings == ()


@pytest.mark.slow
def test_page_corrects_a_discrete_action_beside_moments_and_sends_with_enter(
    tmp_path: Path,
) -> None:
    """A MinAtar Breakout query asking for moments and corrections, no pair: dragging on a
    timeline still marks steps; the keys pause the left clip at step 3 and w says it should
    have taken the game's second action there; Enter sends both."""
    steps = 12
    asked = one_query(tmp_path, ("moments", "corrections"), steps, env_id="MinAtar/Breakout-v1")
    corrections_shown = (
        "() => window.rlhp.current && window.rlhp.current.query_id === "
        + str(asked)
        + " && !document.getElementById('correct-panel').hidden"
    )
    with serving(tmp_path) as (server, store):
        with browsing(server.url, ready=corrections_shown) as (page, errors):
            actions = page.evaluate("() => window.rlhp.current.actions")
            assert actions == {
                "kind": "discrete",
                "names": ["action 0", "action 1", "action 2"],
            }
            assert (
                page.inner_text("h1") == "Mark good and bad moments, and correct the actions taken"
            )
            assert page.is_hidden("#pair-answers") and page.is_visible("#extras-send")
            assert page.is_disabled("#extras-send")
            buttons = page.locator("#correct-choices button.choice").all_inner_texts()
            assert [b.split() for b in buttons] == [
                ["q", "action", "0"], ["w", "action", "1"], ["e", "action", "2"]
            ]  # fmt: skip
            # The timeline marks moments as before (the keys pick a correction's step).
            timeline_drag(page, "#right-timeline", steps, 2, 4)
            assert page.evaluate("() => window.rlhp.marks") == [
                {"position": 1, "good": True, "start": 2, "end": 5}
            ]
            page.keyboard.press("Shift+Tab")
            assert page.evaluate("() => window.rlhp.focus") == 0
            pause_at(page, "left", 3, steps)
            page.keyboard.press("w")
            assert page.evaluate("() => window.rlhp.corrections") == [
                {"position": 0, "step": 3, "action": 1}
            ]
            assert listed(page, "left") == ("step 3 → action 1 ×")
            # A second action at the same step replaces the first; the button does as the key.
            page.click("#correct-choices button[data-action='2']")
            assert page.evaluate("() => window.rlhp.corrections") == [
                {"position": 0, "step": 3, "action": 2}
            ]
            page.keyboard.press("w")
            assert page.is_enabled("#extras-send")
            page.keyboard.press("Enter")
            wait_for_labels(store, 1)
            assert not errors
        (label,) = store.labels()
        assert label.query_id == asked
        assert label.judgement.corrections == (Correction(0, 3, action=1),)
        assert [(m.position, m.start, m.end, m.good) for m in label.judgement.moments] == [
            (1, 2, 5, True)
        ]
