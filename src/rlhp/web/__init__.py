"""The labelling web page: people compare clips of the agent and the run learns from them.

:class:`~rlhp.web.server.LabelServer` serves the page and its JSON API from a run directory;
:mod:`rlhp.web.clips` renders the clips it shows.
"""

from __future__ import annotations

from typing import Any

__all__ = ["LabelServer"]


def __getattr__(name: str) -> Any:
    # Imported on first use, so that ``rlhp.web.clips`` does not pull in the server.
    if name == "LabelServer":
        from rlhp.web.server import LabelServer

        return LabelServer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
