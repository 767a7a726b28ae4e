"""The docs as a reference: every relative link of the README and of docs/ points at a file
that exists and, with an anchor, at one of its headings (GitHub's slugs); no page outgrows
its limit (README 10,000 characters, a docs page 12,000)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md"] + sorted(p for p in (ROOT / "docs").rglob("*.md") if "data" not in p.relative_to(ROOT / "docs").parts)
LINK = re.compile(r"\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    in_code = False
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            in_code = not in_code
        if in_code or not line.startswith("#"):
            continue
        base = slug(line.lstrip("#"))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def test_slugs_follow_github():
    assert slug("## E1: the bonus's share (the choice, and its dose-response)".lstrip("#")) == "e1-the-bonuss-share-the-choice-and-its-dose-response"
    assert slug(" `make test` and agent.n_step") == "make-test-and-agentn_step"
    assert anchors(ROOT / "docs" / "RESULTS.md") >= {"pre-registered-analysis", "what-the-study-finds"}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    broken = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue  # a URL
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target} (no file)")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{target} (no heading)")
    assert not broken, broken


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_pages_keep_their_length(page):
    limit = 10_000 if page.name == "README.md" else 12_000
    assert len(page.read_text()) <= limit, f"{page.name}: {len(page.read_text())} characters, the limit is {limit}"
