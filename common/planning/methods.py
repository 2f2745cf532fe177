"""The meeting-point planners as one table (:data:`TABLE`): each entry declares its own
parameters — the scenario's ``[planner.NAME]`` — and plans from them.

Adding a planner is one entry here (a subclass of :class:`Planner` with ``@register``),
or one from another package through the entry-point group ``rendezvous.planners``. This
module imports no math at module level, so a parser that lists the names does not pay
for it; an entry imports its planner when it plans.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from common.core.fields import NONNEG, POS, SEED_LIMIT, F, Params
from common.core.registry import KERNELS, Table

__all__ = ["TABLE", "PlanJob", "Planner", "local_names", "names", "planner", "register"]


@dataclass(frozen=True)
class PlanJob:
    """One request for a meeting point, the same for every planner.

    Attributes:
        arm: the arm (:class:`~common.arm.model.ArmModel`).
        objective: the objective H (:class:`~common.arm.objectives.Objective`).
        target: the task target (:class:`~common.arm.task.TaskTarget`).
        stop: the termination rule (:class:`~common.planning.plan.Termination`).
        params: ``{planner name: Params}``: every planner's own section (a planner that
            runs another, as ``global`` does, reads that one's too).
        progress: ``progress(done, total)`` for a long search, or None.
        kernel: the redundancy planner's kernel override, or None.
    """

    arm: Any
    objective: Any
    target: Any
    stop: Any
    params: dict
    progress: Any = None
    kernel: str | None = None


class Planner:
    """A meeting-point planner.

    Class attributes:
        name: the name users choose it by (``planner.method``, ``--planner``).
        order: where it is listed.
        local: it refines one start (the global planner compares its result against a
            local planner's: ``planner.global.local`` names one of these).
        params: its own parameters, ``{key: Field}``: the scenario's ``[planner.NAME]``.
    """

    name: ClassVar[str] = ""
    order: ClassVar[int] = 100
    local: ClassVar[bool] = False
    params: ClassVar[dict] = {}

    def plan(self, job: PlanJob, own: Params):
        """The :class:`~common.planning.plan.PlanResult` of ``job`` with this planner's own
        parameters ``own``."""
        raise NotImplementedError


TABLE = Table("planner", "planner.method", Planner, group="rendezvous.planners",
              section="planner")  # fmt: skip
"""The planners, by name (:class:`~common.core.registry.Table`)."""

register = TABLE.register
names = TABLE.names
planner = TABLE.get


def local_names() -> tuple[str, ...]:
    """The planners that refine one start.

    Returns:
        Their names: the choices of ``planner.global.local``.
    """
    return tuple(n for n, p in TABLE.items() if p.local)


@register
class Redundancy(Planner):
    """The null-space iteration (4.24)–(4.26), the thesis's planner."""

    name = "redundancy"
    order = 1
    local = True
    params: ClassVar[dict] = {
        "K": F("floats", [2.0, 2.0], "gains on the z and φ errors (1/s)", length=2),
        "k_H": F("float", 2.0, "gain on the gradient of H", **NONNEG),
        "alpha": F("float", 0.01, "step α (s), thesis α = dt", **POS, maximum=1.0),
        "steps": F("int", 1800, "fixed: number of iterations (thesis 1800)", minimum=1),
        "dls_threshold": F(
            "float", 1e-3, "smallest singular value of J_zφ below which DLS damps", **NONNEG
        ),
        "dls_damping": F("float", 1e-2, "maximum DLS damping k (4.26)", **NONNEG),
        "kernel": F(
            "str",
            "auto",
            "auto: the compiled kernel where it applies (manipulability, exact gradient, "
            "serial revolute chain), else numpy; numpy: always the numpy path",
            choices=KERNELS,
        ),
    }

    def plan(self, job: PlanJob, own: Params):
        from common.planning.plan import RedundancyParams
        from common.planning.planners import plan_redundancy

        p = RedundancyParams(**own)
        if job.kernel is not None:
            p = p.replace(kernel=job.kernel)
        return plan_redundancy(job.arm, job.objective, job.target, p, job.stop)


@register
class Lagrange(Planner):
    """Lagrange multipliers (4.11)–(4.12), Appendix A.1."""

    name = "lagrange"
    order = 2
    local = True
    params: ClassVar[dict] = {
        "alpha": F("float", 0.03, "step α", **POS, maximum=1.0),
        "iterations": F("int", 3000, "fixed: number of iterations (thesis 3000)", minimum=1),
        "lambda0": F("floats", [0.1, -0.1], "initial multipliers", length=2),
        "k_z": F("float", 1.0, "weight of the height constraint", **POS),
        "k_a": F("float", 1.0, "weight of the angle constraint", **POS),
        "k_a_small_phi": F("float", 7.0, "k_a used when φd < small_phi", **POS),
        "small_phi": F("float", 0.1, "φd below which k_a_small_phi applies (rad)", **NONNEG),
        "settle_window": F(
            "float", 0.05, "fraction of final iterations that must meet the tolerance", **POS
        ),
    }

    def plan(self, job: PlanJob, own: Params):
        from common.planning.plan import LagrangeParams
        from common.planning.planners import plan_lagrange

        return plan_lagrange(job.arm, job.objective, job.target, LagrangeParams(**own), job.stop)


@register
class Global(Planner):
    """Multi-start SLSQP against a local planner's result."""

    name = "global"
    order = 3
    _params: ClassVar[dict] = {
        "starts": F(
            "int", 16, "random starts besides the local result and q0", minimum=0, maximum=1000
        ),
        "seed": F("int", 0, "seed of the random starts", minimum=0, maximum=SEED_LIMIT),
        "joint_limits": F("bool", True, "search within the joint limits"),
        "max_iterations": F("int", 200, "SLSQP iterations per start", minimum=1),
        "local": F(
            "str",
            "redundancy",
            "local planner compared against (a planner that refines one start)",
        ),
    }

    @property
    def params(self) -> dict:
        """Its parameters; ``local``'s choices are the table's local planners."""
        from dataclasses import replace

        return {**self._params, "local": replace(self._params["local"], choices=local_names())}

    def plan(self, job: PlanJob, own: Params):
        from common.planning.plan import GlobalParams
        from common.planning.planners import plan_global

        g = GlobalParams(**own)
        inner = planner(g.local)
        if not inner.local:
            from common.core.errors import ConfigError

            raise ConfigError(
                f"planner.global.local must be one of {', '.join(local_names())}; got {g.local!r}"
            )
        local = inner.plan(PlanJob(job.arm, job.objective, job.target, job.stop, job.params),
                           job.params[g.local])  # fmt: skip
        return plan_global(job.arm, job.objective, job.target, g, job.stop.tolerance,
                           local=local, progress=job.progress)  # fmt: skip
