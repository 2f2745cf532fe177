"""The base agent: ``rendezvous agent base`` or ``python -m agents.base``."""

from __future__ import annotations

import sys

from agents.adapters import BaseAdapter
from agents.main import main as _main
from common.sim.robots import make_base_plant

__all__ = ["main", "make_adapter"]


def make_adapter(sc, args) -> BaseAdapter:
    """The vehicle of the scenario (``sim.plant``: kinematic or its MuJoCo physics),
    starting at ``base.start``; its driver enforces the ``[safety]`` limits whatever it
    is told."""
    from common.base import base_model

    name = getattr(args, "base", None) or sc.base.model
    return BaseAdapter(make_base_plant(sc, name), base_model(name))


def main(argv=None) -> int:
    return _main("base", make_adapter, argv)


if __name__ == "__main__":
    sys.exit(main())
