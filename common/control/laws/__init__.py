"""The arm laws of the offline scheme, one object each in its own module, registered in
one table that the schema, the command line, the controllers, the agents and the
compiled path read (:data:`TABLE`).

Adding a law is one new module here (a subclass of :class:`~common.control.laws.law.ArmLaw`
with ``@register``) plus its import below; a law from outside the package registers
through the entry-point group ``rendezvous.arm_laws`` (each entry point names an
:class:`ArmLaw` subclass or instance). A law module imports no math at module level,
so a command-line parser that reads the names does not pay for it.
"""

from __future__ import annotations

# the project's laws (listed by their ``order``: the thesis's laws 1-4), one line each;
# importing a law's module registers it
from common.control.laws import (
    joint_tracking,  # noqa: F401
    redundancy,  # noqa: F401
    task_space,  # noqa: F401
    z_nullspace,  # noqa: F401
)
from common.control.laws.law import TABLE, ArmLaw, LawInput, arm_law, names, register

__all__ = ["TABLE", "ArmLaw", "LawInput", "arm_law", "load_plugins", "names", "register"]

ENTRY_POINTS = TABLE.group
load_plugins = TABLE.load_plugins  # the table calls it when first asked
