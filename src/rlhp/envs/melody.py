"""A task judged by ear: the agent writes a melody one note at a time (``rlhp/Melody-v0``).

Each step the agent picks what the next eighth note is: a note of the C major scale from C4 to
C6 (15 of them), a rest, or a hold (the note before sounds on). It picks a note as a move along
the scale from the last note played, up to seven steps up or down (from C5 for the first):
the size of a melody's steps is then in the action itself, as a player thinks of it, and a
reward model learns "move by steps" from a few hundred judgements; from absolute pitches it
has to learn each pair of notes apart, which it did not in a thousand. A melody is four bars of 4/4, 32 steps of a quarter second (120 beats a
minute): 8 s. The observation is the last 8 moves (one-hot), the note sounding now and the
note before it, and where the step falls in the bar and in the melody. The env's reward is what a listener's taste would say of each new note;
rlhp never shows it to the agent learning from preferences, it is the benchmarks' "true reward"
(as the MuJoCo tasks' own rewards are).

The taste is rules of the kind that RL-Tuner (Jaques et al. 2017) used as its reward, for
melodies (in key by construction: the notes are the scale's): move by steps rather than leaps; after a leap, step back the other
way; do not hold or repeat one note for long, nor trill between two; use several pitches in a
bar and do not play the bar before again; end each two-bar phrase on the tonic (C), each bar
on a note of the tonic chord; bring a bar's opening motif back; do not fall silent.
:func:`taste` scores any span of notes, and the reward of a step is what its note adds.

What a person judges is heard: :meth:`MelodyEnv.render_sound` synthesises the notes of a span
of steps with NumPy (a few harmonics under an attack-decay envelope, 24,000 samples a second,
no synthesiser or sound font), and ``render()`` draws the melody so far as a piano roll.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

ENV_ID = "rlhp/Melody-v0"

LOWEST = 60  # MIDI C4
SCALE = (0, 2, 4, 5, 7, 9, 11)  # C major, semitones above C
PITCHES = 15  # the scale over two octaves: C4 ... C6
REST = PITCHES
HOLD = PITCHES + 1
CHOICES = PITCHES + 2
STEPS_PER_BAR = 8  # eighth notes in 4/4
BARS = 4
LENGTH = STEPS_PER_BAR * BARS
PHRASE = 2 * STEPS_PER_BAR  # a phrase is two bars
WINDOW = 8  # choices the agent sees
STEP_SECONDS = 0.25  # an eighth note at 120 beats per minute
SAMPLE_RATE = 24_000  # samples a second (a standard rate; a step is 6,000 of them)

TONIC_CHORD = frozenset({0, 4, 7})

# The window's choices, then the pitch sounding now and the note before it (one-hot, the last
# entry for none), and where the step falls in the bar and in the melody. Every entry is on
# often under random choices: the reward model standardises its inputs with the statistics of
# its first (the random policy's) clips, and an entry that is hardly ever on there would be
# magnified many times when a later policy turns it on.
OBS_SIZE = WINDOW * CHOICES + 2 * (PITCHES + 1) + STEPS_PER_BAR + BARS


def midi_of(choice: int) -> int | None:
    """The MIDI note of a pitch choice (``None`` for a rest or a hold)."""
    if not 0 <= choice < PITCHES:
        return None
    octave, degree = divmod(int(choice), len(SCALE))
    return LOWEST + 12 * octave + SCALE[degree]


START = 7  # a melody's first move is made from C5, the middle of the range
MOVES = PITCHES  # actions 0 … 14: a move of -7 … +7 steps of the scale


def note_of_move(history: list[int], action: int) -> int:
    """The choice (a note of the scale, a rest or a hold) that ``action`` makes after the
    choices ``history``: a move of ``action - 7`` steps along the scale from the last note
    played (from C5 before the first), kept within the range; rest and hold as they are."""
    if action >= MOVES:
        return int(action)
    last = next((c for c in reversed(history) if c < PITCHES), START)
    return int(min(PITCHES - 1, max(0, last + action - START)))


def notes_of_moves(history: list[int], actions: Any) -> list[int]:
    """The choices that a sequence of actions makes after ``history``."""
    made = list(history)
    for a in actions:
        made.append(note_of_move(made, int(np.asarray(a).reshape(-1)[0])))
    return made[len(history) :]


def sounding_choice(choices: list[int]) -> int | None:
    """The pitch choice (0 … :data:`PITCHES` − 1) sounding after the last step, if any."""
    for c in reversed(choices):
        if c == REST:
            return None
        if c != HOLD:
            return int(c)
    return None


def frequency(midi: float) -> float:
    """Equal temperament, A4 (MIDI 69) = 440 Hz."""
    return 440.0 * 2.0 ** ((midi - 69) / 12)


def sounding(choices: np.ndarray | list[int], before: int | None = None) -> list[int | None]:
    """The pitch (MIDI) that sounds at each step: a hold keeps the one before, a rest is silent.

    ``before``: the MIDI note sounding just before the first step (a held note goes on)."""
    out: list[int | None] = []
    now = before
    for c in choices:
        c = int(c)
        if c == REST:
            now = None
        elif c != HOLD:
            now = midi_of(c)
        out.append(now)
    return out


# -- taste ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Taste:
    """The weights of the rules (what each adds to, or takes from, a note's score)."""

    note: float = 0.3  # a note played (rather than a hold or a rest)
    step: float = 0.5  # one or two semitones from the note before
    small_leap: float = 0.2  # three or four
    big_leap: float = -0.6  # more than a fifth
    octave_leap: float = -1.0  # more than an octave
    recovery: float = 0.5  # after a leap of a fourth or more, a step back the other way
    no_recovery: float = -0.3
    long_note: float = -0.5  # each step that one pitch sounds on past four
    phrase_tonic: float = 2.0  # a phrase's last step sounds C
    phrase_dominant: float = 0.5  # ... or G
    phrase_other: float = -0.5
    bar_chord: float = 0.5  # a bar's last step sounds a note of C-E-G
    motif: float = 1.5  # a bar opens with the intervals the bar before opened with
    rest: float = -0.1
    long_rest: float = -0.5  # each rest past two in a row
    trill: float = -1.0  # the last four notes swing between two pitches (a-b-a-b)
    varied_bar: float = 0.5  # a bar of four pitches or more
    dull_bar: float = -1.0  # a bar of fewer than three
    repeated_bar: float = -1.5  # a bar the same as the bar before, step for step


TASTE = Taste()


def step_score(history: list[int], t: int, taste: Taste = TASTE) -> float:
    """What choice ``history[t]`` adds, given the choices before it; ``t`` is the position in
    the melody (0-based)."""
    choice = history[t]
    score = 0.0
    onsets = [(i, midi_of(c)) for i, c in enumerate(history[: t + 1]) if midi_of(c) is not None]
    if choice == REST:
        score += taste.rest
        run = 0
        for c in reversed(history[: t + 1]):
            if c != REST:
                break
            run += 1
        if run > 2:
            score += taste.long_rest
    elif choice != HOLD:
        pitch = midi_of(choice)
        assert pitch is not None
        score += taste.note
        last4 = [p for _, p in onsets[-4:]]
        if len(last4) == 4 and last4[0] == last4[2] and last4[1] == last4[3] != last4[0]:
            score += taste.trill
        if len(onsets) >= 2:
            before = onsets[-2][1]
            assert before is not None
            interval = abs(pitch - before)
            if interval > 12:
                score += taste.octave_leap
            elif interval > 7:
                score += taste.big_leap
            elif interval in (1, 2):
                score += taste.step
            elif interval in (3, 4):
                score += taste.small_leap
            if len(onsets) >= 3:
                earlier = onsets[-3][1]
                assert earlier is not None
                leap = before - earlier
                if abs(leap) >= 5:
                    move = pitch - before
                    back = 1 <= abs(move) <= 2 and np.sign(move) == -np.sign(leap)
                    score += taste.recovery if back else taste.no_recovery
    notes = sounding(history[: t + 1])
    if notes[t] is not None:
        run = 0
        for n in reversed(notes):
            if n != notes[t]:
                break
            run += 1
        if run > 4:
            score += taste.long_note
    now = notes[t]
    if t % PHRASE == PHRASE - 1:
        ending = {0: taste.phrase_tonic, 7: taste.phrase_dominant}
        score += taste.phrase_other if now is None else ending.get(now % 12, taste.phrase_other)
    elif t % STEPS_PER_BAR == STEPS_PER_BAR - 1 and now is not None and now % 12 in TONIC_CHORD:
        score += taste.bar_chord
    if t % STEPS_PER_BAR == STEPS_PER_BAR - 1:
        bar = history[t - STEPS_PER_BAR + 1 : t + 1]
        pitches = {n for n in notes[t - STEPS_PER_BAR + 1 : t + 1] if n is not None}
        if len(pitches) >= 4:
            score += taste.varied_bar
        elif len(pitches) < 3:
            score += taste.dull_bar
        if t >= 2 * STEPS_PER_BAR - 1 and bar == history[t - 2 * STEPS_PER_BAR + 1 : t - 7]:
            score += taste.repeated_bar
    if t % STEPS_PER_BAR == 3 and t >= STEPS_PER_BAR:
        this = _opening(history[t - 3 : t + 1])
        last = _opening(history[t - STEPS_PER_BAR - 3 : t - STEPS_PER_BAR + 1])
        if this is not None and this == last:
            score += taste.motif
    return float(score)


def _opening(choices: list[int]) -> tuple[Any, ...] | None:
    """A bar's first four steps as a shape: the steps of the scale between its notes (a
    motif played again from another note, a sequence, has the same shape), holds and rests
    kept; ``None`` if it has fewer than two notes."""
    if sum(1 for c in choices if c < PITCHES) < 2:
        return None
    shape: list[Any] = []
    previous = None
    for c in choices:
        if c >= PITCHES:
            shape.append("rest" if c == REST else "hold")
        else:
            shape.append(0 if previous is None else c - previous)
            previous = c
    return tuple(shape)


def taste(melody: list[int] | np.ndarray, start: int = 0, stop: int | None = None) -> float:
    """The taste score of the steps ``start`` to ``stop`` of a melody (the choices from its
    first step on: the rules look back at what came before ``start``)."""
    history = [int(c) for c in melody]
    stop = len(history) if stop is None else stop
    return float(sum(step_score(history, t) for t in range(start, stop)))


# -- sound and pictures ---------------------------------------------------------------------


def synthesise(notes: list[int | None], onsets: list[bool]) -> np.ndarray:
    """Mono samples in [-1, 1] of notes a step each: ``None`` is silence, a step that is not an
    onset goes on with the note before (no new attack)."""
    n = int(round(STEP_SECONDS * SAMPLE_RATE))
    out = np.zeros(n * len(notes), dtype=np.float64)
    t = np.arange(n * len(notes)) / SAMPLE_RATE
    start = 0
    while start < len(notes):
        if notes[start] is None:
            start += 1
            continue
        end = start + 1
        while end < len(notes) and notes[end] == notes[start] and not onsets[end]:
            end += 1
        span = slice(start * n, end * n)
        tt = t[span] - t[span][0]
        f = frequency(float(notes[start]))  # type: ignore[arg-type]
        tone = sum(a * np.sin(2 * np.pi * k * f * tt) for k, a in ((1, 1.0), (2, 0.35), (3, 0.15)))
        attack = np.minimum(1.0, tt / 0.01)
        release = np.minimum(1.0, (tt[-1] - tt) / 0.02)
        out[span] = 0.5 * tone * attack * np.exp(-1.5 * tt) * release
        start = end
    return np.clip(out / 1.5, -1.0, 1.0)


def piano_roll(
    choices: list[int], cursor: int | None = None, size: tuple[int, int] = (256, 128)
) -> np.ndarray:
    """An RGB picture of the choices as a piano roll: time to the right, the scale's notes up
    (a row each, the Cs shaded), bar lines grey, the step at ``cursor`` marked."""
    width, height = size
    image = np.full((height, width, 3), 250, dtype=np.uint8)
    n = max(len(choices), 1)
    cols = np.linspace(0, width, n + 1).round().astype(int)
    rows = np.linspace(height, 0, PITCHES + 1).round().astype(int)
    for p in range(0, PITCHES, len(SCALE)):  # the C rows
        image[rows[p + 1] : rows[p], :] = (232, 236, 244)
    for k in range(0, n + 1, STEPS_PER_BAR):
        x = min(cols[k], width - 1)
        image[:, x] = (180, 180, 180)
    if cursor is not None and 0 <= cursor < n:
        image[:, cols[cursor] : cols[cursor + 1]] = (255, 238, 200)
    for k, c in enumerate(choices):
        now = sounding_choice([int(x) for x in choices[: k + 1]])
        if now is None:
            continue
        x0, x1 = cols[k] + (1 if c != HOLD else 0), cols[k + 1]
        y0, y1 = rows[now + 1] + 1, rows[now] - 1
        image[y0:y1, x0:x1] = (40, 90, 200)
    return image


# -- the env ----------------------------------------------------------------------------------


class MelodyEnv(gym.Env):
    """Write a melody of :data:`LENGTH` eighth notes; the reward is the taste of each new note.

    ``info["rule_score"]`` repeats the reward (the taste score of the step). The state to replay
    a clip from (:meth:`get_render_state`) is the melody so far; :meth:`render_sound` gives the
    sound of a span of steps.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(1 / STEP_SECONDS)}
    dt = STEP_SECONDS

    def __init__(self, render_mode: str | None = None, width: int = 256, height: int = 128):
        self.render_mode = render_mode
        self.size = (int(width), int(height))
        self.action_space = gym.spaces.Discrete(CHOICES)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (OBS_SIZE,), np.float32)
        self.choices: list[int] = []  # the notes of the scale, rests and holds made so far
        self.actions: list[int] = []  # the moves that made them

    def _obs(self) -> np.ndarray:
        obs = np.zeros(OBS_SIZE, dtype=np.float32)
        recent = self.actions[-WINDOW:]
        for k, c in enumerate(recent):  # the oldest of the window first, missing ones at 0
            obs[(WINDOW - len(recent) + k) * CHOICES + c] = 1.0
        at = WINDOW * CHOICES
        onsets = [c for c in self.choices if c < PITCHES]
        before = onsets[-2] if len(onsets) >= 2 else None
        for choice in (sounding_choice(self.choices), before):
            obs[at + (PITCHES if choice is None else choice)] = 1.0
            at += PITCHES + 1
        t = len(self.choices) % LENGTH
        obs[at + t % STEPS_PER_BAR] = 1.0
        obs[at + STEPS_PER_BAR + t // STEPS_PER_BAR] = 1.0
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.choices, self.actions = [], []
        return self._obs(), {}

    def step(self, action: Any):
        move = int(np.asarray(action).reshape(-1)[0])
        if not 0 <= move < CHOICES:
            raise ValueError(f"a melody step is 0..{CHOICES - 1}, not {move}")
        self.actions.append(move)
        self.choices.append(note_of_move(self.choices, move))
        t = len(self.choices) - 1
        reward = step_score(self.choices, t) if t < LENGTH else 0.0
        done = len(self.choices) >= LENGTH
        return self._obs(), reward, False, done, {"rule_score": reward}

    def render(self) -> np.ndarray:
        cursor = len(self.choices) - 1 if self.choices else None
        return piano_roll(self.choices + [REST] * (LENGTH - len(self.choices)), cursor, self.size)

    # -- what rlhp replays a clip from -------------------------------------------------------

    def get_render_state(self) -> np.ndarray:
        """The melody so far: the :data:`LENGTH` choices (notes of the scale, rests, holds), -1
        where none is made yet, then the moves that made them."""
        state = np.full(2 * LENGTH, -1.0)
        n = min(len(self.choices), LENGTH)
        state[:n] = self.choices[:n]
        state[LENGTH : LENGTH + n] = self.actions[:n]
        return state

    def set_render_state(self, state: np.ndarray) -> None:
        state = np.asarray(state).reshape(-1)
        made = [int(c) for c in state[:LENGTH] if c >= 0]
        moves = [int(c) for c in state[LENGTH:] if c >= 0]
        if any(not 0 <= c < CHOICES for c in made + moves) or len(moves) != len(made):
            raise ValueError("not a melody state")
        self.choices, self.actions = made, moves

    def render_sound(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, int]:
        """The sound of the steps whose states (before each step) and actions are given: mono
        samples in [-1, 1] and the sample rate. A hold at the first step goes on with the note
        that sounded before it."""
        before = melody_before(states[0])
        choices = notes_of_moves(before, actions)
        notes = sounding(choices, sounding(before)[-1] if before else None)
        onsets = [c not in (HOLD, REST) for c in choices]
        return synthesise(notes, onsets), SAMPLE_RATE

    def render_span(self, states: np.ndarray, actions: np.ndarray, cursor: int) -> np.ndarray:
        """The piano roll of a span of steps with the step ``cursor`` marked (a clip's frame)."""
        before = melody_before(states[0])
        choices = notes_of_moves(before, actions)
        if choices and choices[0] == HOLD:  # a note held on into the clip: drawn from its start
            held = sounding_choice(before)
            choices[0] = REST if held is None else held
        return piano_roll(choices, cursor, self.size)


def melody_before(state: np.ndarray) -> list[int]:
    """The choices made before a step, from the state (:meth:`MelodyEnv.get_render_state`)."""
    return [int(c) for c in np.asarray(state).reshape(-1)[:LENGTH] if c >= 0]


# -- a scripted teacher of taste --------------------------------------------------------------

_JUDGE_RNG = np.random.default_rng(0)


def clip_taste(segment: Any) -> float:
    """The taste score of a clip (a :class:`~rlhp.core.segments.Segment` of this env): the
    melody before it comes from its first state, its own notes from its actions."""
    before = melody_before(segment.states[0])
    return taste(before + notes_of_moves(before, segment.actions), start=len(before))


def judge(left: Any, right: Any, beta: float = 1.0) -> float:
    """A listener of taste as a ``python:`` teacher (``--teacher python:rlhp.envs.melody:judge``):
    prefers the clip the rules score higher, with B-Pref's stochastic noise (the better clip is
    chosen with probability ``sigmoid(beta * difference)``, so close calls are often lost).
    Returns ``1`` for left, ``-1`` for right."""
    difference = clip_taste(left) - clip_taste(right)
    p_left = 1.0 / (1.0 + np.exp(-np.clip(beta * difference, -50, 50)))
    return 1.0 if _JUDGE_RNG.random() < p_left else -1.0


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point="rlhp.envs.melody:MelodyEnv", max_episode_steps=LENGTH)


register()
