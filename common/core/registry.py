"""The names of every choice the project offers, in one place: the scenario schema, the
command line, the agents' parsers and the math modules all take them from here (this
module imports nothing, so a parser does not pay for the math).

Choices that are behaviours registered in their own table give their names from it:
``ARM_LAWS`` is the names of :mod:`common.control.laws` (its modules import no math at
module level), read when it is first asked for.
"""

__all__ = [  # and ARM_LAWS, given by __getattr__ below
    "BASE_MODELS",
    "CLOCKS",
    "ESTIMATORS",
    "GRADIENTS",
    "JOINT_LIMITS",
    "KERNELS",
    "LOCAL_PLANNERS",
    "NETWORK_MODES",
    "OBJECTIVE_KINDS",
    "PLANNERS",
    "PLANTS",
    "SCHEMES",
    "TERMINATIONS",
    "VARIANTS",
]

SCHEMES = ("offline", "online")
PLANNERS = ("redundancy", "lagrange", "global")
LOCAL_PLANNERS = ("redundancy", "lagrange")
TERMINATIONS = ("fixed", "adaptive")
KERNELS = ("auto", "numpy", "compiled")
BASE_MODELS = ("unicycle", "diff-drive", "car")
VARIANTS = ("thesis", "improved")
JOINT_LIMITS = ("none", "clamp", "barrier")
NETWORK_MODES = ("centralized", "decentralized")
SENSING = ("network", "camera")  # how the decentralized base learns of the end effector
ESTIMATORS = ("none", "kf")
CLOCKS = ("sim", "wall")
PLANTS = ("kinematic", "mujoco")
OBJECTIVE_KINDS = (
    "manipulability",
    "joint-limit-barrier",
    "joint-limit-penalty",
    "obstacle-barrier",
    "task-manipulability",
)
GRADIENTS = ("exact", "finite-difference")


def __getattr__(name: str):
    if name == "ARM_LAWS":
        from common.control.laws import names

        return names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
