"""One robot's process (``rendezvous agent ROLE``, ``python -m agents.ROLE``)."""

import common  # noqa: F401  (first: what native libraries read when they load, common/__init__)
