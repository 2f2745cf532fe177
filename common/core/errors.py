"""The project's exception tree.

Every error a user can cause (bad scenario, unreachable target, a planner that did
not converge) is one of these; the command line turns them into one clear line and
a non-zero exit code instead of a traceback.
"""

__all__ = [
    "ConfigError",
    "InfeasibleError",
    "ModelError",
    "NotConvergedError",
    "RendezvousError",
    "TransportError",
    "clip",
]


class RendezvousError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(RendezvousError):
    """A scenario file, an override or a parameter is invalid (exit code 2)."""


class ModelError(RendezvousError):
    """A robot model cannot be loaded or does not fit the request."""


class InfeasibleError(RendezvousError):
    """The requested meeting configuration cannot be reached by the arm."""


class NotConvergedError(RendezvousError):
    """An iterative method stopped without satisfying its constraints."""


class TransportError(RendezvousError):
    """The Zenoh session cannot be opened or used (a hub not up yet: retried)."""


MAX_SHOWN = 200  # characters of a user's value an error line quotes


def clip(text: str, limit: int = MAX_SHOWN) -> str:
    """``text`` as an error line quotes it: at most ``limit`` characters, the rest counted
    (a 100 KB value is named by its start and its size, not echoed whole)."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}… ({len(text) - limit} more characters)"
