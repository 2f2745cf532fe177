"""What an agent applies each tick: the agent-side drivers of :mod:`common.control.policies`.

Every policy answers ``lockstep(k, cmd, dt)`` (the coordinator's message of tick ``k``
under the sim clock) and ``wall(cmds, now, k)`` (every message since the last tick,
under the wall clock) with the values to apply, or None for zero velocity.

- :class:`DirectPolicy`: the command as it came (no network in the loop);
- :class:`InboxPolicy`: the command stream through its faulted link
  (:class:`~common.control.policies.CommandInbox`);
- the decentralized mode's :class:`~agents.local.ArmLocalPolicy` and
  :class:`~agents.local.BaseLocalPolicy`.

This module imports nothing heavy: an agent of a plain run starts without the
estimators' and controllers' imports.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DirectPolicy", "InboxPolicy", "payload"]


def payload(role: str, cmd):
    """What a command asks to apply: the arm's q̇; the base's ``(*u, phase)`` (``u``: its
    model's own components)."""
    if role == "arm":
        return np.array(cmd.qdot)
    return (*cmd.u, cmd.phase)


class DirectPolicy:
    """Apply the command of the tick as it came; under the wall clock the newest one."""

    inline = True  # lockstep: computed from the command alone (stepped in the callback)

    def __init__(self, role: str):
        self.role = role
        self.latest = None

    def lockstep(self, k: int, cmd, dt: float):
        return payload(self.role, cmd)

    def wall(self, cmds: list, now: float, k: int):
        for cmd in cmds:
            if self.latest is None or cmd.seq > self.latest.seq:
                self.latest = cmd
        if self.latest is None or self.latest.mode != "run":
            return None
        return payload(self.role, self.latest)

    def stats(self) -> dict:
        return {}


class InboxPolicy:
    """The command stream through its faulted link (see :class:`CommandInbox`)."""

    inline = True

    def __init__(self, role: str, cfg):
        from common.control.policies import CommandInbox
        from common.net.netconfig import make_link

        self.role = role
        self.inbox = CommandInbox(make_link(cfg, f"{role}_cmd"), cfg.watchdog)

    def lockstep(self, k: int, cmd, dt: float):
        self.inbox.offer(payload(self.role, cmd), cmd.tick * dt)
        return self.inbox.current(k * dt)

    def wall(self, cmds: list, now: float, k: int):
        """Real time: every command that arrived since the last tick enters the link."""
        for cmd in cmds:
            if cmd.mode == "run":
                self.inbox.offer(payload(self.role, cmd), cmd.stamp * 1e-9)
        return self.inbox.current(now)

    def stats(self) -> dict:
        return {"link": self.inbox.stats()}
