"""Every relative link of README.md and docs/*.md names a file that exists and, with a
``#fragment``, a heading of that page (GitHub's anchor for it). Links inside code blocks and code
spans are not links; ``http(s):`` and ``mailto:`` links are not checked (no network)."""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

FENCE = re.compile(r"^(`{3,}|~{3,})")
#: ``[text](target)`` and ``![alt](target)``, with an optional "title"
LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
#: a code span: a run of backticks, anything but that run, the same run
CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1")


def outside_fences(text: str) -> list[str]:
    """The page's lines outside fenced code blocks."""
    out: list[str] = []
    fence: str | None = None
    for line in text.split("\n"):
        m = FENCE.match(line.lstrip())
        if fence is None and m:
            fence = m.group(1)[0] * len(m.group(1))
            continue
        if fence is not None:
            if line.lstrip().startswith(fence) and line.strip().strip(fence[0]) == "":
                fence = None
            continue
        out.append(line)
    return out


def prose_lines(text: str) -> list[str]:
    """The page's lines outside fenced code blocks, with code spans blanked."""
    return [CODE_SPAN.sub("", line) for line in outside_fences(text)]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: markdown markup and punctuation dropped, lower case,
    spaces to hyphens (letters of any script, digits, ``_`` and ``-`` kept)."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    text = text.replace("`", "").replace("*", "")
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


@cache
def anchors(page: Path) -> frozenset[str]:
    seen: dict[str, int] = {}
    found: set[str] = set()
    for line in outside_fences(page.read_text(encoding="utf-8")):
        h = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if h:
            base = slug(h.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            found.add(base if n == 0 else f"{base}-{n}")
    return frozenset(found)


def links(page: Path) -> list[str]:
    return [t for line in prose_lines(page.read_text(encoding="utf-8"))
            for t in LINK.findall(line)]


def broken(page: Path) -> list[str]:
    bad: list[str] = []
    for target in links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, frag = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif frag and dest.suffix == ".md" and frag not in anchors(dest):
            bad.append(f"{target}: no heading with anchor #{frag} in {dest.name}")
    return bad


def test_the_pages_have_links() -> None:
    assert len(PAGES) >= 2
    assert sum(len(links(p)) for p in PAGES) >= 20


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_relative_link_resolves(page: Path) -> None:
    assert broken(page) == [], f"{page.relative_to(ROOT)}: broken links"


def test_slug_is_githubs() -> None:
    assert slug("Gain conditions: `teleop check`") == "gain-conditions-teleop-check"
    assert slug("What `teleop demo --json` reports") == "what-teleop-demo---json-reports"
    assert slug("Study 3: lost waves (`--study loss`)") == "study-3-lost-waves---study-loss"
    assert slug("A site's background threads") == "a-sites-background-threads"
