"""The names of every choice the project offers, in one place: the scenario schema, the
command line, the agents' parsers and the math modules all take them from here (this
module imports nothing, so a parser does not pay for the math).

Choices that are behaviours registered in their own table give their names from it
instead: the arm laws are ``common.control.laws.names()`` (its modules import no math at
module level).
"""

__all__ = [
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
