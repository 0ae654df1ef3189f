"""What a person's time buys: the seconds a run's labels cost the people who gave them.

The labelling page times every answer, from the clips being shown to the answer (a label's
``seconds`` in the store). Where nobody timed an answer (a simulated teacher, a script, a label
from before answers were timed) it is costed by a model:

* a pair: :data:`SECONDS_PER_PAIR`, 4 s. Christiano et al. (2017, §3.2) taught the Hopper
  backflip from 900 queries in under an hour of a person's time, under 4 s a query;
* a ranking of K clips: :func:`effort_in_pairs` pairs' worth, 1 + 0.75 (K − 2): a ranking of 4
  as 2.5 pairs (a person compares a new clip with the ones placed, about two to three
  comparisons' work), growing by three quarters of a pair per further clip;
* moments: :data:`SECONDS_PER_MARKED_CLIP`, 2 s more for each clip of a query that asks for
  them (a clip asking for moments plays at most 20 steps a second, 1.5 to 3 s for the
  MuJoCo tasks' clips, and is watched once with a finger on the keys);
* ratings: :data:`SECONDS_PER_RATED_CLIP`, 2 s for each clip (one look and a number key:
  rating both clips of a pair costs what comparing them does);
* corrections: :data:`SECONDS_PER_CORRECTED_CLIP`, 5 s for each clip (stop it at a step,
  pick an action from a list or more/less of one joint).

A query is costed by what it asks for, whether or not the labeller gave every kind.

Runs report both how long their labels took and how much of it was measured.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path

from rlhp.store.rundir import DB_NAME

SECONDS_PER_PAIR = 4.0
SECONDS_PER_MARKED_CLIP = 2.0
SECONDS_PER_RATED_CLIP = 2.0
SECONDS_PER_CORRECTED_CLIP = 5.0


def effort_in_pairs(clips: int) -> float:
    """A judgement of ``clips`` clips in pairs' worth of a person's effort."""
    return 1.0 + 0.75 * (max(int(clips), 2) - 2)


def answer_seconds(clips: int, asks: tuple[str, ...] | list[str] = ("pairs",)) -> float:
    """The cost model's seconds for an answer to a query of ``clips`` clips that asks for the
    kinds ``asks``."""
    seconds = SECONDS_PER_PAIR * effort_in_pairs(clips) if "pairs" in asks else 0.0
    if "moments" in asks:
        seconds += SECONDS_PER_MARKED_CLIP * clips
    if "ratings" in asks:
        seconds += SECONDS_PER_RATED_CLIP * clips
    if "corrections" in asks:
        seconds += SECONDS_PER_CORRECTED_CLIP * clips
    return seconds


@dataclass(frozen=True)
class HumanTime:
    """A run's labels in a person's time: ``seconds`` in all, of which ``measured_seconds``
    the page timed (``measured`` answers) and the rest the cost model gave (``modelled``)."""

    seconds: float
    measured_seconds: float
    measured: int
    modelled: int

    @property
    def minutes(self) -> float:
        return self.seconds / 60


def run_human_time(run_dir: str | Path) -> HumanTime | None:
    """The person's time of every label in ``run_dir``'s store; for a run kept without its
    store (``rlhp archive``), its labels costed by the model from its config and summary;
    ``None`` where neither says.

    Read-only: the store is not opened for writing (nor migrated), so a report never changes
    a run it reads; a store from before answers were timed is costed by the model alone."""
    path = Path(run_dir) / DB_NAME
    if not path.is_file():
        return _archived_human_time(Path(run_dir))
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=60.0)
    try:
        columns = {row[1] for row in con.execute("PRAGMA table_info(labels)")}
        timed = "seconds" in columns
        asking = "asks" in {row[1] for row in con.execute("PRAGMA table_info(queries)")}
        seconds = "b.seconds" if timed else "NULL"
        asks = "q.asks" if asking else "'pairs'"
        rows = con.execute(
            f"SELECT b.tiers, {seconds}, {asks} FROM labels b JOIN queries q ON q.id = b.query_id"
        ).fetchall()
    except sqlite3.Error:
        return None
    finally:
        con.close()
    total = measured_total = 0.0
    measured = modelled = 0
    for tiers, seconds, asks in rows:
        if seconds is not None:
            total += float(seconds)
            measured_total += float(seconds)
            measured += 1
            continue
        try:
            clips = int(json.loads(tiers)["n"])
        except (TypeError, ValueError, KeyError):
            clips = 2
        total += answer_seconds(clips, str(asks).split(","))
        modelled += 1
    return HumanTime(total, measured_total, measured, modelled)


def _archived_human_time(run_dir: Path) -> HumanTime | None:
    """The cost model's time for an archived run's labels: its summary's ``labels_used``
    answers to queries of its config's ``clips_per_query`` clips asking for its ``feedback``."""
    try:
        labels = json.loads((run_dir / "summary.json").read_text())["labels_used"]
        config = json.loads((run_dir / "config.json").read_text())
        clips = config.get("clips_per_query") or 2
        feedback = config.get("feedback") or "pairs"
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if not (isinstance(labels, int) and isinstance(clips, int) and isinstance(feedback, str)):
        return None
    seconds = labels * answer_seconds(clips, feedback.split(","))
    return HumanTime(seconds, 0.0, 0, labels)
