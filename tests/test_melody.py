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

C, D, E, F, G, A, B = 0, 2, 4, 5, 7, 9, 11  # choices: semitones above C4
C5 = 12
HOLD, REST = m.HOLD, m.REST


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
    choices = [C, E, G, HOLD, C5, REST, B, A, F + 1, HOLD, HOLD, D, REST, REST, C, 24]
    samples, rate = m.MelodyEnv().render_sound(np.full((len(choices), m.LENGTH), -1.0), choices)
    back, rate = read_wav(wav_bytes(samples, rate))  # through the file the page is sent
    assert rate == m.SAMPLE_RATE and len(back) == len(choices) * m.STEP_SECONDS * rate
    heard = decoded_notes(back, rate, len(choices))
    for step, (choice, pitch) in enumerate(zip(choices, heard, strict=True)):
        sounding = m.sounding(choices)[step]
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
    for c in (G, HOLD):
        env.step(c)
    state = env.get_render_state()
    samples, rate = env.render_sound(state[None], [HOLD])
    (pitch,) = decoded_notes(samples, rate, 1)
    assert pitch is not None and abs(pitch - (m.LOWEST + G)) < 0.5


def test_the_piano_roll_shows_the_notes_that_were_played():
    choices = [C, HOLD, E, REST, G, C5, F + 1, 24]
    roll = m.piano_roll(choices, cursor=None, size=(8 * 10, m.PITCHES * 4))
    rows = np.linspace(roll.shape[0], 0, m.PITCHES + 1).round().astype(int)
    for step, midi in enumerate(m.sounding(choices)):
        column = roll[:, step * 10 + 5]
        lit = [p for p in range(m.PITCHES) if (column[(rows[p + 1] + rows[p]) // 2] < 220).any()]
        assert lit == ([] if midi is None else [midi - m.LOWEST]), step
    # Out of key in another colour (F#: red), in key blue.
    assert roll[(rows[7] + rows[6]) // 2, 6 * 10 + 5, 0] > 150
    assert roll[(rows[5] + rows[4]) // 2, 2 * 10 + 5, 2] > 150


def score_at(choices: list[int], t: int) -> float:
    return m.step_score(choices, t)


def test_each_taste_rule_on_a_hand_made_melody():
    t = m.TASTE
    # In key or not.
    assert score_at([C], 0) == t.in_key
    assert score_at([C + 1], 0) == t.out_of_key
    # A step beats a leap; beyond an octave is worse still.
    assert score_at([C, D], 1) == t.in_key + t.step
    assert score_at([C, A], 1) == t.in_key + t.big_leap
    assert score_at([C, 14], 1) == t.in_key + t.octave_leap
    # After a leap, a step back the other way; not another leap the same way.
    assert score_at([C, A, G], 2) == t.in_key + t.step + t.recovery
    assert score_at([C, A, B], 2) == t.in_key + t.step + t.no_recovery
    # One note held on past four steps.
    assert score_at([C, HOLD, HOLD, HOLD, HOLD], 4) == t.long_note
    assert score_at([C, HOLD, HOLD, HOLD], 3) == 0.0
    # A phrase (two bars) ends on the tonic, or else.
    phrase = [E] * 15
    assert score_at([*phrase, C], 15) == t.in_key + t.phrase_tonic + t.small_leap
    assert score_at([*phrase, G], 15) == t.in_key + t.phrase_dominant + t.small_leap
    assert score_at([*phrase, REST], 15) == t.rest + t.phrase_other
    # A bar ends on a note of the tonic chord.
    assert score_at([D] * 7 + [E], 7) == t.in_key + t.step + t.bar_chord
    # The opening motif comes back (same intervals, holds and rests, a bar later).
    bar = [C, D, HOLD, E, REST, REST, REST, REST]
    motif, other = score_at(bar + [G, A, HOLD, B], 11), score_at(bar + [G, A, HOLD, C5], 11)
    assert motif - other == pytest.approx(t.motif + t.step - t.small_leap)  # B: a step, C: a leap
    # Silence: a rest costs a little, a long one more.
    assert score_at([REST, REST, REST], 2) == t.rest + t.long_rest
    # A melody the rules like scores far above random choices.
    tune = [C, D, E, F, G, HOLD, E, C, C, D, E, F, G, HOLD, D, C] * 2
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
    from test_web_api import TOKEN, make_run

    from rlhp.web.server import LabelServer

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
