"""A run folder read back with its scenario validated as a file is (the io layer reads
the files, :func:`~common.io.output.read_run`; the scenario is the assembly's)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from common.config.scenario import scenario_from_dict
from common.core.errors import RendezvousError
from common.io.output import SavedRun, read_run

__all__ = ["load_run"]


def load_run(path: Path) -> SavedRun:
    """Read back a run folder written by ``simulate``, ``run`` or ``demo``.

    Args:
        path: the folder.

    Returns:
        The :class:`~common.io.output.SavedRun`: trajectory, summary, scenario (a validated
        :class:`~common.config.scenario.Scenario`; keys of before read as their new ones)
        and plan history.

    Raises:
        RendezvousError: a missing or unreadable file, or a scenario the schema refuses,
            named.
    """
    saved = read_run(path)
    table = saved.scenario
    try:
        sc = scenario_from_dict(table["scenario"], str(table["source"]))
    except RendezvousError as exc:
        raise RendezvousError(f"{saved.path}: cannot read the run's scenario: {exc}") from None
    return replace(saved, scenario=sc)
