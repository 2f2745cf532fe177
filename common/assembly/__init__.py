"""The assembly wing: the only code of ``common`` that reads a scenario.

It resolves what a run is (:mod:`~common.assembly.spec`), builds each behaviour from its
own section of the scenario — the arm once, the objective, the plan
(:mod:`~common.assembly.factory`), the network (:mod:`~common.assembly.network`) — and
hands the drivers one typed :class:`~common.control.run.Setup`
(:mod:`~common.assembly.setup`); :mod:`~common.assembly.run` runs one in process.
"""
