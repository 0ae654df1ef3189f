"""Where each part of a composite observation lies in the flat rows rlhp keeps of it.

The layout is plain data (:meth:`ObsLayout.to_json`), kept beside the rows in the store's meta
and in an export's manifest, so that rows read back into their parts without the env
(:meth:`ObsLayout.unflatten`). :mod:`rlhp.envs.observations` makes composite spaces into the
flat ``Dict`` a layout describes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlhp.core.errors import RlhpError

KINDS = ("vector", "image", "discrete")
# The store's meta key (and the export manifest's) that holds a composite run's layout.
LAYOUT_KEY = "obs_layout"
# The most numbers a layout read from a file may put in one step's row (4M).
MAX_ROW = 1 << 22


def _gym() -> Any:
    import gymnasium as gym  # only where a layout is read off a space

    return gym


def _numeric() -> tuple[type, ...]:
    s = _gym().spaces
    return (s.Box, s.Discrete, s.MultiBinary, s.MultiDiscrete)


def is_pixels(space: Any) -> bool:
    """A picture: a 3-D uint8 Box of 0..255, the parts SB3's ``MultiInputPolicy`` gives a CNN
    (its ``is_image_space``), so that r̂, ``VecNormalize`` and the policy agree on them."""
    if not (
        isinstance(space, _gym().spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3
    ):
        return False
    return bool(np.all(space.low == 0) and np.all(space.high == 255))


@dataclass(frozen=True)
class Part:
    """One part of a composite observation: its key, its shape in the env and how r̂ reads it
    (``vector``: its numbers; ``image``: a picture, channels first in r̂'s CNN; ``discrete``:
    an index of ``n`` categories, one-hot)."""

    key: str
    shape: tuple[int, ...]
    kind: str
    n: int = 0

    @property
    def width(self) -> int:
        """Numbers the part takes in a flat row."""
        return 1 if self.kind == "discrete" else math.prod(self.shape)

    @property
    def channels_last(self) -> bool:
        """SB3's rule (``is_image_space_channels_first``): the channels are the smallest axis."""
        return self.kind == "image" and int(np.argmin(self.shape)) != 0

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """An image's ``(C, H, W)``."""
        s = self.shape
        return (s[2], s[0], s[1]) if self.channels_last else (s[0], s[1], s[2])


class ObsLayout:
    """Where each part of a composite observation lies in rlhp's flat float32 row."""

    def __init__(self, parts: list[Part]) -> None:
        if not parts:
            raise ValueError("an observation layout needs at least one part")
        self.parts = parts
        self.slices: dict[str, slice] = {}
        start = 0
        for p in parts:
            self.slices[p.key] = slice(start, start + p.width)
            start += p.width
        self.size = start

    @classmethod
    def of(cls, space: Any) -> ObsLayout | None:
        """The layout of a flat ``Dict`` of numeric parts (see :func:`composite_obs`); ``None``
        for any other space (a Box or a Discrete, which rlhp keeps as they are)."""
        gym = _gym()
        if not isinstance(space, gym.spaces.Dict):
            return None
        parts: list[Part] = []
        sub: Any
        for key, sub in space.spaces.items():
            if isinstance(sub, gym.spaces.Discrete):
                parts.append(Part(key, (), "discrete", int(sub.n)))
            elif isinstance(sub, _numeric()):
                kind = "image" if is_pixels(sub) else "vector"
                shape: Any = getattr(sub, "shape", None) or ()
                parts.append(Part(key, tuple(int(d) for d in shape), kind))
            else:
                raise RlhpError(f"unsupported part {key!r} of the observation space: {sub}")
        return cls(parts)

    @property
    def images(self) -> list[Part]:
        return [p for p in self.parts if p.kind == "image"]

    def flatten(self, obs: Any) -> np.ndarray:
        """Observations ``{key: (..., *shape)}`` as rows ``(..., size)``; rows pass as they are."""
        if not isinstance(obs, Mapping):
            return np.asarray(obs, dtype=np.float32)
        columns = []
        lead: tuple[int, ...] | None = None
        for p in self.parts:
            a = np.asarray(obs[p.key])
            here = a.shape[: a.ndim - len(p.shape)]
            if a.shape[len(here) :] != p.shape or (lead is not None and here != lead):
                raise ValueError(f"part {p.key!r} has shape {a.shape}, not (..., {p.shape})")
            lead = here
            columns.append(a.reshape(*here, p.width).astype(np.float32, copy=False))
        return np.concatenate(columns, axis=-1)

    def unflatten(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Rows ``(..., size)`` back as ``{key: (..., *shape)}`` (a discrete part as int64)."""
        rows = np.asarray(rows)
        lead = rows.shape[:-1]
        out: dict[str, np.ndarray] = {}
        for p in self.parts:
            a = rows[..., self.slices[p.key]]
            out[p.key] = a.reshape(lead) if p.kind == "discrete" else a.reshape(*lead, *p.shape)
            if p.kind == "discrete":
                out[p.key] = np.rint(out[p.key]).astype(np.int64)
        return out

    def to_json(self) -> list[dict[str, Any]]:
        return [
            {"key": p.key, "shape": list(p.shape), "kind": p.kind, "n": p.n} for p in self.parts
        ]

    @classmethod
    def from_json(cls, data: Any) -> ObsLayout:
        """A layout from :meth:`to_json`'s form; ``ValueError`` for anything else (it is read
        from files that may come from anywhere)."""
        if not isinstance(data, list) or not data or len(data) > 1000:
            raise ValueError("an observation layout is a non-empty list of parts")
        parts = []
        for item in data:
            if not isinstance(item, dict) or set(item) != {"key", "shape", "kind", "n"}:
                raise ValueError("each part of an observation layout has key, shape, kind and n")
            key, shape, kind, n = item["key"], item["shape"], item["kind"], item["n"]
            if not isinstance(key, str) or not key or len(key) > 200:
                raise ValueError("a part's key is a non-empty string")
            if (
                not isinstance(shape, list)
                or len(shape) > 4
                or not all(
                    isinstance(d, int) and not isinstance(d, bool) and 0 < d <= 1 << 16
                    for d in shape
                )
            ):
                raise ValueError(f"part {key!r}: shape must be a list of up to 4 positive sizes")
            if (
                kind not in KINDS
                or not isinstance(n, int)
                or isinstance(n, bool)
                or not 0 <= n <= 1 << 16
            ):
                raise ValueError(f"part {key!r}: kind must be one of {KINDS} and n a count")
            if math.prod(shape) > MAX_ROW:
                raise ValueError(f"part {key!r}: more than {MAX_ROW:,} numbers a step")
            if kind == "discrete" and (shape or n < 1):
                raise ValueError(f"part {key!r}: a discrete part has no shape and n ≥ 1")
            if kind == "image" and len(shape) != 3:
                raise ValueError(f"part {key!r}: an image has 3 dimensions")
            parts.append(Part(key, tuple(shape), kind, n))
        if len({p.key for p in parts}) != len(parts):
            raise ValueError("an observation layout names each part once")
        layout = cls(parts)
        if layout.size > MAX_ROW:
            raise ValueError(f"an observation layout of more than {MAX_ROW:,} numbers a step")
        return layout

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ObsLayout) and self.parts == other.parts

    def __hash__(self) -> int:
        return hash(tuple(self.parts))

    def __repr__(self) -> str:
        return f"ObsLayout({', '.join(f'{p.key}:{p.kind}{list(p.shape)}' for p in self.parts)})"
