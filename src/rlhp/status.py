"""The progress line of a run (tqdm)."""

from __future__ import annotations

from typing import Any

from tqdm import tqdm


class StatusLine:
    """A progress bar over env steps with the run's latest figures beside it."""

    def __init__(self, total: int, desc: str, enabled: bool) -> None:
        self.total, self.desc, self.enabled = total, desc, enabled
        self._bar: tqdm | None = None
        self._fields: dict[str, Any] = {}

    def open(self, initial: int) -> None:
        self._bar = tqdm(
            total=self.total,
            initial=initial,
            unit="step",
            disable=not self.enabled,
            desc=self.desc,
            dynamic_ncols=True,
            mininterval=1.0,
        )

    def steps(self, n: int) -> None:
        if self._bar is not None:
            self._bar.n = n

    def update(self, **fields: Any) -> None:
        """Show these figures (others stay as they were)."""
        self._fields.update(fields)
        if self._bar is not None:
            self._bar.set_postfix(self._fields, refresh=False)

    def waiting(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
