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


API = (
    "common.assembly.factory",
    "common.arm.objectives",
    "common.arm.task",
    "common.base.control",
    "common.base.kinematics",
    "common.config.scenario",
    "common.control.arm_laws",
    "common.assembly.setup",
    "common.assembly.run",
    "common.assembly.network",
    "common.planning.methods",
    "common.control.estimators",
    "common.io.output",
    "common.net.faults.link",
    "common.planning.plan",
    "common.planning.planners",
    "common.sim.simulate",
)
"""The modules whose functions a user of the math calls: each public one documents its
arguments and what it returns (Google style, with units)."""


@pytest.mark.parametrize("name", API)
def test_the_public_api_documents_its_arguments_and_results(name):
    import importlib
    import inspect

    mod = importlib.import_module(name)
    undocumented = []
    for attr in mod.__all__:
        fn = getattr(mod, attr)
        if not inspect.isfunction(fn) or fn.__module__ != name:
            continue
        doc, sig = fn.__doc__ or "", inspect.signature(fn)
        if any(p not in ("self", "cls") for p in sig.parameters) and "Args:" not in doc:
            undocumented.append(f"{attr}: no Args")
        returns = sig.return_annotation not in ("None", None)
        if returns and "Returns:" not in doc:
            undocumented.append(f"{attr}: no Returns")
    assert not undocumented, undocumented
