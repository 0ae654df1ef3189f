"""The progress line of a run: a tqdm bar on a terminal, a plain line now and then in a log.

A bar redrawn in place is unreadable in a log file (``nohup``, a scheduler, ``rlhp sweep``): tqdm
writes it only at the start and the end there. When stderr is not a terminal, one line is written
every ``log_every`` seconds instead (``RLHP_PROGRESS_SECONDS``, default 30), with the steps, the
steps per second, the labels, the reward version and the last true return.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from tqdm import tqdm

from rlhp.core.options import ENVIRONMENT, environment

PROGRESS_LOG_SECONDS = float(ENVIRONMENT["RLHP_PROGRESS_SECONDS"][0])


class ProgressBar:
    """A progress bar over env steps with the run's latest figures beside it.

    Args:
        total: the step budget.
        desc: what the run is (shown first).
        enabled: show progress at all.
        log_every: seconds between progress lines when ``stream`` is not a terminal
            (default ``RLHP_PROGRESS_SECONDS`` or 30).
        stream: where progress goes (stderr).
    """

    def __init__(
        self,
        total: int,
        desc: str,
        enabled: bool,
        log_every: float | None = None,
        stream: TextIO | None = None,
    ) -> None:
        self.total, self.desc, self.enabled = total, desc, enabled
        if log_every is None:
            log_every = float(environment("RLHP_PROGRESS_SECONDS"))
        self.log_every = log_every
        self.stream = stream
        self._bar: tqdm | None = None
        self._fields: dict[str, Any] = {}
        self._lines = False  # plain lines rather than a bar
        self._n = 0
        self._start_n = 0
        self._start_t = self._last_t = 0.0

    def open(self, initial: int) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        self._lines = self.enabled and not _is_terminal(stream)
        self._n = self._start_n = initial
        self._start_t = self._last_t = time.monotonic()
        self._bar = tqdm(
            total=self.total,
            initial=initial,
            unit="step",
            disable=not self.enabled or self._lines,
            desc=self.desc,
            dynamic_ncols=True,
            mininterval=1.0,
            file=stream,
        )

    def steps(self, n: int) -> None:
        self._n = n
        if self._bar is not None:
            self._bar.n = n
        self._maybe_line()

    def update(self, **fields: Any) -> None:
        """Show these figures (others stay as they were)."""
        self._fields.update(fields)
        if self._bar is not None:
            self._bar.set_postfix(self._fields, refresh=False)
        self._maybe_line()

    def waiting(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(text)
        self._maybe_line(text)

    def close(self) -> None:
        if self._lines:
            self._line()
        if self._bar is not None:
            self._bar.close()

    # -- lines for a log ----------------------------------------------------------------------

    def _maybe_line(self, note: str | None = None) -> None:
        if self._lines and time.monotonic() - self._last_t >= self.log_every:
            self._line(note)

    def _line(self, note: str | None = None) -> None:
        now = time.monotonic()
        rate = (self._n - self._start_n) / max(now - self._start_t, 1e-9)
        pct = 100.0 * self._n / self.total if self.total else 100.0
        parts = [f"{self.desc}: {self._n}/{self.total} steps ({pct:.0f}%)", f"{rate:.0f} steps/s"]
        names = {"labels": "labels", "reward_v": "reward v", "true_return": "true return"}
        for key, label in names.items():
            if self._fields.get(key) is not None:
                parts.append(f"{label} {self._fields[key]}")
        parts.extend(f"{k} {v}" for k, v in self._fields.items() if k not in names)
        if note:
            parts.append(note)
        stream = self.stream if self.stream is not None else sys.stderr
        print("progress: " + ", ".join(parts), file=stream, flush=True)
        self._last_t = now


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
