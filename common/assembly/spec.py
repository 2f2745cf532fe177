"""What a run is — its scheme and every choice that selects behaviour — resolved once
from the scenario and the options, validated, and passed down as one object."""

from __future__ import annotations

from dataclasses import dataclass

from common.core.errors import ConfigError
from common.core.registry import SCHEMES, VARIANTS

__all__ = ["RunSpec"]


@dataclass(frozen=True)
class RunSpec:
    """The choices of one run.

    Attributes:
        scheme: ``offline`` (a meeting point planned in advance) or ``online``.
        arm_law: the offline arm law (a name of :mod:`common.control.laws`); online the
            scheme's own law, ``redundancy`` (4.46).
        base_model: a name of :mod:`common.base` (``unicycle``, ``diff-drive``, ``car``).
        planner: the offline meeting-point planner (``planner.method`` by default).
        variant: the online variant, ``thesis`` or ``improved``.
        sensing: how the decentralized base learns of the end effector (``network``,
            ``camera``).
        plant: the robots' plants (``kinematic``, ``mujoco``).
    """

    scheme: str
    arm_law: str
    base_model: str
    planner: str
    variant: str
    sensing: str
    plant: str

    @classmethod
    def of(cls, sc, scheme: str, arm_law: str | None = None, base_model: str | None = None,
           planner: str | None = None, variant: str = "thesis") -> RunSpec:  # fmt: skip
        """The run of scenario ``sc`` with the given options (None: the scenario's
        choice). An option that does not apply to the scheme is refused, not ignored;
        every choice is checked against its table."""
        from common.control.laws import arm_law as law_named

        if scheme not in SCHEMES:
            raise ConfigError(f"scheme must be offline or online; got {scheme!r}")
        if scheme == "online":
            given = [n for n, v in (("--arm-law", arm_law), ("--planner", planner)) if v]
            if given:
                raise ConfigError(
                    f"{' and '.join(given)}: for the offline scheme; the online scheme has "
                    "its own arm law (4.46) and no meeting-point planner"
                )
        from common.base import TABLE as BASES

        base_model = base_model or sc.base.model
        model = BASES.get(base_model)  # a ConfigError naming the choices when unknown
        if variant not in VARIANTS:
            raise ConfigError(
                f"online variant must be one of {', '.join(VARIANTS)}; got {variant!r}"
            )
        from common.planning.methods import TABLE as PLANNERS

        planner = planner or sc.planner.method
        PLANNERS.get(planner)  # a ConfigError naming the choices when unknown
        if scheme == "online" and not model.online:
            online = " or ".join(n for n, m in BASES.items() if m.online)
            raise ConfigError(
                f"the online scheme drives a {online} base; base.model = {base_model} is not one"
            )
        from common.sim.plants import plant as plant_named

        plant = plant_named(sc.sim.plant)
        plant.check_base(model)
        if not plant.decentralized and sc.network.mode != "centralized":
            raise ConfigError(
                f"sim.plant = {plant.name} runs the centralized schemes (network.mode = "
                "centralized): a decentralized robot would plan from the scenario's start, "
                "not from where its robot stands"
            )
        from common.perception.sensing import sensing_mode

        sensing = sc.network.sensing
        if sensing_mode(sensing).decentralized_online_only and (
            scheme != "online" or sc.network.mode != "decentralized"
        ):
            raise ConfigError(
                f"network.sensing = {sensing} is for the decentralized online scheme "
                "(--mode decentralized, online)"
            )
        law = arm_law or sc.arm_control.law
        if scheme == "offline":
            law_named(law)  # a ConfigError naming the choices when unknown
        return cls(scheme, law, base_model, planner, variant, sensing, sc.sim.plant)

    @property
    def online(self) -> bool:
        return self.scheme == "online"
