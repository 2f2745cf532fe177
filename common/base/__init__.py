"""The mobile base: its kinematics (:mod:`~common.base.kinematics`), its controllers
(:mod:`~common.base.control`) and its models, one module each, registered in one table
(:data:`TABLE`, :mod:`~common.base.model`).

Adding a model is one new module here (a subclass of
:class:`~common.base.model.BaseModel` with ``@register``) plus its import below; a model
from outside the package registers through the entry-point group
``rendezvous.base_models``. The model modules import only the kinematics (the standard
library's math) at module level, so a command-line parser that reads the names does not
pay for the controllers' math.
"""

from __future__ import annotations

# the project's models, one line each; importing a model's module registers it
from common.base import car, diff_drive, unicycle  # noqa: F401
from common.base.model import TABLE, BaseController, BaseModel, base_model, names, register

__all__ = ["TABLE", "BaseController", "BaseModel", "base_model", "names", "register"]
