"""The melody task: its sound decodes back to its notes, its piano roll shows them, its taste
rules score hand-made melodies as they say, and its clips are served as sound."""

from __future__ import annotations

import http.client
import json

import gymnasium as gym
import numpy as np
import pytest

from rlhp.envs import melody as m
from rlhp.envs.presets import get_preset
from rlhp.envs.sound import read_wav, wav_bytes

C, D, E, F, G, A, B = range(7)  # choices: the scale's notes from C4
C5, C6 = 7, 14
HOLD, REST = m.HOLD, m.REST


def moves(choices: list[int], before: list[int] | None = None) -> list[int]:
    """The actions (moves along the scale) that make ``choices`` after ``before``."""
    made, out = list(before or []), []
    for c in choices:
        if c >= m.PITCHES:
            out.append(c)
        else:
            last = next((x for x in reversed(made) if x < m.PITCHES), m.START)
            assert abs(c - last) <= 7, "one move goes at most seven steps"
            out.append(c - last + m.START)
        made.append(c)
    assert m.notes_of_moves(before or [], out) == choices
    return out


def decoded_notes(samples: np.ndarray, rate: int, steps: int) -> list[float | None]:
    """The pitch (MIDI, fractional) heard in each step, by the FFT's strongest peak; ``None``
    where the step is silent."""
    n = int(round(m.STEP_SECONDS * rate))
    out: list[float | None] = []
    for k in range(steps):
        chunk = samples[k * n : (k + 1) * n]
        if np.sqrt(np.mean(chunk**2)) < 1e-3:
            out.append(None)
            continue
        spectrum = np.abs(np.fft.rfft(chunk * np.hanning(len(chunk)), 8 * len(chunk)))
        freq = np.fft.rfftfreq(8 * len(chunk), 1 / rate)[int(np.argmax(spectrum))]
        out.append(69 + 12 * np.log2(freq / 440.0))
    return out


def onsets(samples: np.ndarray, rate: int) -> list[int]:
    """Steps at which a note starts, found from the sound alone: where the envelope jumps."""
    hop = int(0.005 * rate)
    peaks = [np.abs(samples[i : i + hop]).max() for i in range(0, len(samples), hop)]
    energy = np.array([0.0, *peaks])  # silence before the clip
    rise = np.flatnonzero((energy[1:] > 0.05) & (energy[1:] > 1.8 * energy[:-1] + 0.02))
    steps = sorted({int(round(i * hop / rate / m.STEP_SECONDS)) for i in rise})
    return steps


def test_the_sound_decodes_to_the_notes_played_in_pitch_and_time():
    choices = [C, E, G, HOLD, C5, REST, B, A, F, HOLD, HOLD, D, REST, REST, C, C5]
    states = np.full((len(choices), 2 * m.LENGTH), -1.0)
    samples, rate = m.MelodyEnv().render_sound(states, moves(choices))
    back, rate = read_wav(wav_bytes(samples, rate))  # through the file the page is sent
    assert rate == m.SAMPLE_RATE and len(back) == len(choices) * m.STEP_SECONDS * rate
    heard = decoded_notes(back, rate, len(choices))
    for step, (sounding, pitch) in enumerate(zip(m.sounding(choices), heard, strict=True)):
        if sounding is None:
            assert pitch is None, step
        else:
            assert pitch is not None and abs(pitch - sounding) < 0.5, (step, pitch, sounding)
    # A new attack at each note, none at a hold; in time within one step.
    played = [k for k, c in enumerate(choices) if c not in (HOLD, REST)]
    assert onsets(back, rate) == played


def test_a_hold_at_the_start_of_a_clip_goes_on_with_the_note_before():
    env = m.MelodyEnv()
    env.reset(seed=0)
    for a in moves([G, HOLD]):
        env.step(a)
    state = env.get_render_state()
    samples, rate = env.render_sound(state[None], [HOLD])
    (pitch,) = decoded_notes(samples, rate, 1)
    assert pitch is not None and abs(pitch - m.midi_of(G)) < 0.5


def test_the_piano_roll_shows_the_notes_that_were_played():
    choices = [C, HOLD, E, REST, G, C5, F, C6]  # a roll draws any choices, moves or not
    roll = m.piano_roll(choices, cursor=None, size=(8 * 10, m.PITCHES * 4))
    rows = np.linspace(roll.shape[0], 0, m.PITCHES + 1).round().astype(int)
    for step in range(len(choices)):
        column = roll[:, step * 10 + 5]
        lit = [p for p in range(m.PITCHES) if (column[(rows[p + 1] + rows[p]) // 2] < 220).any()]
        sounding = m.sounding_choice(choices[: step + 1])
        assert lit == ([] if sounding is None else [sounding]), step
    # A hold goes on from the note before, with no gap between them; a new note has one.
    c_row, e_row = (rows[C + 1] + rows[C]) // 2, (rows[E + 1] + rows[E]) // 2
    blue = lambda y, x: tuple(roll[y, x]) == (40, 90, 200)  # noqa: E731
    assert blue(c_row, 10) and not blue(e_row, 20) and blue(e_row, 21)


def score_at(choices: list[int], t: int) -> float:
    return m.step_score(choices, t)


def test_each_taste_rule_on_a_hand_made_melody():
    t = m.TASTE
    n = t.note  # what a note played (not a hold, not a rest) earns
    assert score_at([C], 0) == n
    # A step beats a leap; beyond an octave is worse still.
    assert score_at([C, D], 1) == n + t.step
    assert score_at([C, E], 1) == n + t.small_leap
    assert score_at([C, A], 1) == n + t.big_leap
    assert score_at([C, C6], 1) == n + t.octave_leap
    # After a leap, a step back the other way; not another leap the same way.
    assert score_at([C, A, G], 2) == n + t.step + t.recovery
    assert score_at([C, A, B], 2) == n + t.step + t.no_recovery
    # One note held on past four steps.
    assert score_at([C, HOLD, HOLD, HOLD, HOLD], 4) == t.long_note
    assert score_at([C, HOLD, HOLD, HOLD], 3) == 0.0
    # A phrase (two bars) ends on the tonic, or else.
    phrase = [C, D, E, F, G, A, B, C5, B, A, G, F, E, D, E]  # its second bar varied
    v = t.varied_bar
    assert score_at([*phrase, C], 15) == pytest.approx(n + t.phrase_tonic + t.small_leap + v)
    assert score_at([*phrase, G], 15) == pytest.approx(n + t.phrase_dominant + t.small_leap + v)
    assert score_at([*phrase, REST], 15) == pytest.approx(t.rest + t.phrase_other + v)
    # A bar ends on a note of the tonic chord, with four pitches or more in it (or fewer than
    # three: dull), and not as the bar before.
    bar = [C, D, E, F, G, A, B, G]
    assert score_at(bar, 7) == n + t.small_leap + t.bar_chord + t.varied_bar
    assert score_at([D] * 7 + [E], 7) == n + t.step + t.bar_chord + t.dull_bar
    assert score_at(bar + bar, 15) == score_at([A] + bar[1:] + bar, 15) + t.repeated_bar
    # Trilling between two notes.
    assert score_at([C, D, C, D], 3) == n + t.step + t.trill
    # The opening motif comes back (same intervals, holds and rests, a bar later).
    bar = [C, E, HOLD, G, REST, REST, REST, REST]
    motif, other = score_at(bar + [D, F, HOLD, A], 11), score_at(bar + [D, F, HOLD, G], 11)
    assert motif - other == pytest.approx(t.motif + t.small_leap - t.step)  # same shape, once
    # Silence: a rest costs a little, a long one more.
    assert score_at([REST, REST, REST], 2) == t.rest + t.long_rest
    # A melody the rules like scores far above random choices.
    tune = [C, D, E, F, G, HOLD, E, C, D, E, F, G, A, HOLD, B, C5] + [B, A, G, F, E, D, C, HOLD,
            E, D, C, D, E, F, D, C]  # fmt: skip
    rng = np.random.default_rng(0)
    random = [m.taste(rng.integers(m.CHOICES, size=m.LENGTH)) for _ in range(50)]
    assert m.taste(tune) > max(random) + 10


def test_the_env_is_a_gymnasium_env_with_a_fixed_horizon_and_the_score_in_info():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(m.ENV_ID)
    check_env(env.unwrapped, skip_render_check=True)
    preset = get_preset(m.ENV_ID)
    env = preset.make_env()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (m.OBS_SIZE,)
    total, steps, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert info["rule_score"] == reward == info["true_reward"]
        total += reward
        steps += 1
        done = terminated or truncated
    assert steps == preset.horizon == m.LENGTH and not terminated
    assert preset.segment_steps * m.STEP_SECONDS == 4.0  # a phrase: two bars, 4 s


def test_melody_clips_are_served_as_sound_and_a_piano_roll(tmp_path):
    from rlhp.web.server import LabelServer
    from test_web_api import TOKEN, make_run

    make_run(tmp_path, n_segments=2, n_queries=1, steps=16, env_id=m.ENV_ID)
    server = LabelServer(tmp_path, token=TOKEN).start()
    try:
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
        conn.request("GET", "/api/next?labeller=ann", headers={"X-Rlhp-Token": TOKEN})
        clips = json.loads(conn.getresponse().read())["clips"]
        for clip in clips:
            assert clip["kind"] == "sound" and clip["frames"] == 16
            assert clip["fps"] == pytest.approx(1 / m.STEP_SECONDS)  # real time
            conn.request("GET", clip["sound_url"], headers={"X-Rlhp-Token": TOKEN})
            response = conn.getresponse()
            assert response.status == 200 and response.getheader("Content-Type") == "audio/wav"
            samples, rate = read_wav(response.read())
            assert len(samples) / rate == pytest.approx(16 * m.STEP_SECONDS)
        conn.close()
    finally:
        server.stop()


@pytest.mark.slow
def test_rlhp_train_on_the_melody_then_rlhp_video_writes_the_policys_notes(tmp_path, capsys):
    """A short run with no option but its budgets (the taste oracle), its reward model above
    chance on the answers it was not fitted on; then the video's sound decodes to the notes
    the policy plays."""
    import rlhp
    from rlhp.cli import main

    run_dir = tmp_path / "run"
    assert main(["train", "--env", m.ENV_ID, "--steps", "8000", "--labels", "200",
                 "--video-every", "8000", "--run-dir", str(run_dir), "--no-progress"]) == 0  # fmt: skip
    # --video-every: the piano roll and, beside it, the sound of the policy's melody.
    (clip,) = (run_dir / "videos").glob("step-*.wav")
    samples, rate = read_wav(clip.read_bytes())
    assert clip.with_suffix(".mp4").exists() and len(samples) / rate >= m.LENGTH * m.STEP_SECONDS
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["teacher"] == "oracle" and summary["labels_used"] == 200
    assert summary["reward_val_accuracy"] > 0.6  # held-out answers; chance is 0.5
    capsys.readouterr()
    assert main(["video", str(run_dir), "--out", str(tmp_path / "tune.wav")]) == 0
    samples, rate = read_wav((tmp_path / "tune.wav").read_bytes())
    assert len(samples) == m.LENGTH * m.STEP_SECONDS * rate  # one episode

    loaded = rlhp.load(run_dir)
    env = loaded.preset.make_env()
    obs, _ = env.reset(seed=0)
    played = []
    for _ in range(m.LENGTH):
        action = int(loaded.predict(obs[None])[0])
        played.append(action)
        obs, *_ = env.step(action)
    heard = decoded_notes(samples, rate, m.LENGTH)
    for step, midi in enumerate(m.sounding(m.notes_of_moves([], played))):
        if midi is None:
            assert heard[step] is None, step
        else:
            assert heard[step] is not None and abs(heard[step] - midi) < 0.5, step


def test_the_scripted_listener_judges_clips_by_their_taste_with_noise():
    from rlhp.core.segments import Segment

    def clip(notes: list[int], before: list[int]) -> Segment:
        acts = moves(before + notes)
        states = np.full((len(notes), 2 * m.LENGTH), -1.0)
        for k in range(len(notes)):
            made = before + notes[:k]
            states[k, : len(made)] = made
            states[k, m.LENGTH : m.LENGTH + len(made)] = acts[: len(made)]
        n = len(notes)
        return Segment(np.zeros((n, m.OBS_SIZE), np.float32), np.array(acts[len(before):]),
                       np.zeros(n, np.float32), states=states)  # fmt: skip

    nice = clip([C, D, E, F, G, HOLD, E, C, C, D, E, F, G, HOLD, D, C], before=[])
    ugly = clip([C, 7, REST, REST, REST, 3, 10, HOLD, HOLD, HOLD, HOLD, HOLD, 3, 10, 6, 0],
                before=[])  # fmt: skip
    assert m.clip_taste(nice) == m.taste(m.notes_of_moves([], nice.actions))
    # A clip later in the melody is scored with what came before it (the phrase end at 15).
    later = clip([E, D, C, HOLD], before=[C] * 12)
    assert m.clip_taste(later) == pytest.approx(m.taste([C] * 12 + [E, D, C, HOLD], start=12))
    answers = [m.judge(nice, ugly) for _ in range(200)]
    assert set(answers) <= {1.0, -1.0} and np.mean(np.array(answers) > 0) > 0.99
    close = clip([C, D, E, F, G, HOLD, E, C, C, D, E, F, G, HOLD, D, D], before=[])
    share = np.mean([m.judge(nice, close) > 0 for _ in range(2000)])
    assert 0.55 < share < 0.99  # a close call: the better one, but not always


def test_the_docs_own_sound_env_is_served_with_its_sound(tmp_path, monkeypatch):
    """docs/subjective-tasks.md's example env, as written there: its clips play on the page."""
    import re
    import sys
    from pathlib import Path

    from rlhp.web.server import LabelServer
    from test_web_api import TOKEN, make_run

    doc = (Path(__file__).parents[1] / "docs" / "subjective-tasks.md").read_text()
    (code,) = [b for b in re.findall(r"```python\n(.*?)```", doc, re.S) if "class Chimes" in b]
    (tmp_path / "chimes_doc.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    make_run(run_dir, n_segments=2, n_queries=1, steps=12, env_id="chimes_doc:Chimes-v0")
    server = LabelServer(run_dir, token=TOKEN).start()
    try:
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
        conn.request("GET", "/api/next?labeller=ann", headers={"X-Rlhp-Token": TOKEN})
        (clip, _) = json.loads(conn.getresponse().read())["clips"]
        assert clip["kind"] == "sound" and clip["frames"] == 12
        conn.request("GET", clip["sound_url"], headers={"X-Rlhp-Token": TOKEN})
        samples, rate = read_wav(conn.getresponse().read())
        assert rate == 24_000 and len(samples) == 12 * rate // 4
        conn.close()
    finally:
        server.stop()
        sys.modules.pop("chimes_doc", None)


def test_an_action_is_a_move_along_the_scale_from_the_last_note():
    up, down, same = m.START + 1, m.START - 2, m.START
    assert m.notes_of_moves([], [same, up, up, m.HOLD, down, m.REST, up]) == [
        C5,
        C5 + 1,
        C5 + 2,
        HOLD,
        C5,
        REST,
        C5 + 1,  # from C5; a rest or a hold moves nothing
    ]
    assert m.note_of_move([C6], m.START + 7) == C6  # kept within the two octaves
    assert m.note_of_move([C], 0) == C
    env = gym.make(m.ENV_ID).unwrapped
    env.reset(seed=0)
    for a in (m.START, m.START + 2, m.HOLD):
        env.step(a)
    assert env.choices == [C5, C5 + 2, HOLD]
    saved = env.get_render_state()
    env.reset(seed=1)
    env.set_render_state(saved)
    assert env.choices == [C5, C5 + 2, HOLD] and env.actions == [m.START, m.START + 2, m.HOLD]
