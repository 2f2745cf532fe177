"""``rendezvous scenarios``: the shipped scenarios, or every scenario key."""

from __future__ import annotations

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "scenarios",
        help="list the shipped scenarios",
        description="List the scenarios shipped with the package (use with --scenario NAME), "
        "or with --keys every scenario key with its type, default and meaning.",
    )
    p.add_argument("--keys", action="store_true", help="list every scenario key instead")
    p.set_defaults(func=run)


def _walk(schema, prefix=""):
    for key, spec in schema.items():
        if isinstance(spec, dict):
            yield from _walk(spec, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", spec


def run(args) -> int:
    from common.scenario import SCHEMA, list_scenarios, load_scenario

    if args.keys:
        rows = list(_walk(SCHEMA))
        width = max(len(k) for k, _ in rows)
        for key, spec in rows:
            choices = f" ({' | '.join(spec.choices)})" if spec.choices else ""
            print(
                f"{key:<{width}}  {spec.kind:<6}  default {spec.default!r:<22} {spec.doc}{choices}"
            )
        return 0
    for name in list_scenarios():
        print(f"{name:<18} {load_scenario(name).description}")
    return 0
