"""The reference pages of ``docs/``, generated from what the program itself holds — the
command line from its parsers, the scenario keys from the schema — so they cannot
drift: ``python -m coordinator.cli.reference docs/`` writes them, and a test compares
the committed pages with a fresh generation."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["PAGES", "cli_page", "keys_page", "write_pages"]


def _help(parser: argparse.ArgumentParser) -> str:
    import os

    os.environ["COLUMNS"] = "100"  # the same wrapping on every terminal
    return parser.format_help().rstrip()


def cli_page() -> str:
    """Every command's ``--help``, in the order ``rendezvous --help`` lists them."""
    from coordinator.cli import build_parser

    parser = build_parser()
    out = ["# Command-line reference", "",
           "Generated from the parsers (`python -m coordinator.cli.reference docs/`); "
           "`rendezvous COMMAND --help` prints the same. What each command is for, with "
           "examples and results: [commands.md](commands.md).", "",
           "```text", _help(parser), "```"]  # fmt: skip
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        out += ["", f"## `rendezvous {name}`", "", "```text", _help(p), "```"]
        nested = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        for a in nested:
            for sname, sp in a.choices.items():
                out += ["", f"### `rendezvous {name} {sname}`", "", "```text", _help(sp), "```"]
    from agents.main import agent_parser

    for role in ("arm", "base"):
        out += ["", f"## `rendezvous agent {role}` (its own options)", "", "```text",
                _help(agent_parser(role)), "```"]  # fmt: skip
    return "\n".join(out) + "\n"


def keys_page() -> str:
    """Every scenario key: type, default, bounds or choices, meaning."""
    from common.config.schema import schema_keys
    from coordinator.cli.scenarios import bounds_of

    out = ["# Scenario keys", "",
           "Generated from the schema (`python -m coordinator.cli.reference docs/`); "
           "`rendezvous scenarios --keys` prints the same. How scenarios are written and "
           "chosen: [scenarios.md](scenarios.md).", "",
           "| key | type | default | accepts | meaning |",
           "| --- | --- | --- | --- | --- |"]  # fmt: skip
    for key, f in schema_keys():
        accepts = " \\| ".join(f.choices) if f.choices else bounds_of(f).strip() or "—"
        doc = f.doc.replace("|", "\\|")
        default = repr(f.default).replace("|", "\\|")
        out.append(f"| `{key}` | {f.kind} | `{default}` | {accepts} | {doc} |")
    return "\n".join(out) + "\n"


PAGES = {"cli.md": cli_page, "scenario-keys.md": keys_page}


def write_pages(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, make in PAGES.items():
        (folder / name).write_text(make())
        written.append(folder / name)
    return written


if __name__ == "__main__":
    for p in write_pages(Path(sys.argv[1] if len(sys.argv) > 1 else "docs")):
        print(p)
