"""The docs' relative links: every linked file exists, and every ``#anchor`` names a heading there.

Anchors follow GitHub's rule for heading ids: the heading's text without markup, lower-cased,
punctuation dropped, spaces turned into hyphens, and ``-1``, ``-2``, ... on repeats.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# A fenced block, also one indented inside a list item.
FENCE = re.compile(r"^[ \t]*```.*?^[ \t]*```", re.S | re.M)
LINK = re.compile(r"\]\(([^)\s]+)\)")
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*$", re.M)


def heading_ids(markdown: str) -> set[str]:
    ids: set[str] = set()
    repeats: dict[str, int] = {}
    for text in HEADING.findall(FENCE.sub("", markdown)):
        text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text).replace("`", "").replace("*", "")
        slug = re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")
        n = repeats.get(slug, 0)
        repeats[slug] = n + 1
        ids.add(slug if n == 0 else f"{slug}-{n}")
    return ids


@functools.cache
def file_heading_ids(path: Path) -> frozenset[str]:
    return frozenset(heading_ids(path.read_text()))


def broken_links(page: Path) -> list[str]:
    broken = []
    for target in LINK.findall(FENCE.sub("", page.read_text())):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, ...
            continue
        path, _, anchor = target.partition("#")
        linked = (page.parent / path) if path else page
        if not linked.exists():
            broken.append(f"{target}: no such file")
        elif anchor and linked.suffix == ".md" and anchor not in file_heading_ids(linked.resolve()):
            broken.append(f"{target}: no such heading")
    return broken


PAGES = [
    ROOT / "README.md",
    *sorted((ROOT / "docs").rglob("*.md")),
    *sorted((ROOT / "benchmarks").glob("*.md")),
]


def test_heading_ids_follow_githubs_rule() -> None:
    page = (
        "# Top\n## SpaceInvaders: the game's end (2026-12-21)\n```\n# not a heading\n```\n## Top\n"
    )
    assert heading_ids(page) == {"top", "spaceinvaders-the-games-end-2026-12-21", "top-1"}


def test_a_broken_anchor_is_found(tmp_path: Path) -> None:
    (tmp_path / "a.md").write_text(
        "# A\n[ok](b.md#b-part) [bad](b.md#b) [gone](c.md)\n"
        "- in a list item's code, not a link:\n  ```python\n  x[i](nowhere.md)\n  ```\n"
    )
    (tmp_path / "b.md").write_text("# B part\n")
    assert broken_links(tmp_path / "a.md") == ["b.md#b: no such heading", "c.md: no such file"]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_the_docs_links_lead_somewhere(page: Path) -> None:
    assert broken_links(page) == []
