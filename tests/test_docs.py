"""The docs cannot drift: the reference pages equal a fresh generation from the parsers
and the schema; the README stays a front page and every page it or the docs link to is
there."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from coordinator.cli.reference import PAGES

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(PAGES))
def test_the_reference_pages_are_generated(name):
    committed = (ROOT / "docs" / name).read_text()
    assert committed == PAGES[name](), (
        f"docs/{name} is stale: regenerate it with 'python -m coordinator.cli.reference docs/'"
    )


def test_the_readme_is_a_front_page_and_every_link_resolves():
    readme = (ROOT / "README.md").read_text()
    assert readme.count("\n") <= 200
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)\)", page.read_text()):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), f"{page.name} links to a missing {target}"
