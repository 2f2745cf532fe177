"""``rendezvous scenarios``: the shipped scenarios, or every scenario key."""

from __future__ import annotations

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "scenarios",
        help="list the shipped scenarios or their keys, or copy one as a template",
        description="List the scenarios shipped with the package (use with --scenario NAME) "
        "and the folder they are in, or with --keys every scenario key with its type, default, "
        "bounds and meaning, or with --write NAME FILE copy a shipped scenario to FILE as the "
        "start of your own (use with --config FILE).",
    )
    p.add_argument("--keys", action="store_true", help="list every scenario key instead")
    p.add_argument(
        "--write",
        nargs=2,
        metavar=("NAME", "FILE"),
        help="write the shipped scenario NAME to FILE, a template to edit (an existing FILE "
        "is refused unless --force)",
    )
    p.add_argument("--force", action="store_true", help="--write: replace an existing FILE")
    p.set_defaults(func=run)


def bounds_of(spec) -> str:
    """The range a numeric key accepts (every number is bounded: LIMIT by default)."""
    from common.config.schema import INT_LIMIT, LIMIT

    if spec.kind not in ("float", "int", "floats", "ints", "vec3s", "mount"):
        return ""
    top = spec.maximum if spec.maximum is not None else (
        INT_LIMIT if spec.kind in ("int", "ints") else LIMIT)  # fmt: skip
    if spec.kind in ("float", "int"):
        if spec.minimum is None:
            return f" [{-top:g}, {top:g}]"
        return f" {'(' if spec.exclusive_minimum else '['}{spec.minimum:g}, {top:g}]"
    return f" [each within ±{top:g}]"


def _write(name: str, dest: str, force: bool) -> int:
    from pathlib import Path

    from common.config.scenario import list_scenarios, scenario_dir
    from common.core.errors import ConfigError, RendezvousError

    src = scenario_dir() / f"{name}.toml"
    if not src.is_file():
        raise ConfigError(f"unknown scenario {name!r} (shipped: {', '.join(list_scenarios())})")
    out = Path(dest)
    if not dest.strip() or out.is_dir():
        raise ConfigError(f"--write {name} {dest!r}: give a file name")
    if out.exists() and not force:
        raise ConfigError(f"{out}: exists (--force replaces it)")
    try:
        out.write_text(src.read_text())
    except OSError as exc:
        raise RendezvousError(f"cannot write {out}: {exc.strerror}") from None
    print(f"{out}: the {name} scenario; edit it and run it with --config {out}")
    return 0


def run(args) -> int:
    from common.config.scenario import list_scenarios, load_scenario, scenario_dir
    from common.config.schema import schema_keys

    if args.write:
        return _write(*args.write, args.force)
    if args.keys:
        rows = list(schema_keys())
        width = max(len(k) for k, _ in rows)
        for key, spec in rows:
            choices = f" ({' | '.join(spec.choices)})" if spec.choices else ""
            print(
                f"{key:<{width}}  {spec.kind:<6}  default {spec.default!r:<22} {spec.doc}{choices}"
                f"{bounds_of(spec)}"
            )
        return 0
    for name in list_scenarios():
        print(f"{name:<18} {load_scenario(name).description}")
    print(f"(shipped in {scenario_dir()}; 'rendezvous scenarios --write NAME FILE' copies one)")
    return 0
