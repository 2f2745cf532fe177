"""``rendezvous view``: a pair's robots seen from its Zenoh keys by a plain subscriber —
a run started anywhere on the network — served live over Foxglove's WebSocket protocol
(:class:`~coordinator.views.live.LiveServer`). The viewer only subscribes: it declares no
publisher, no token, no queryable on the robots' keys (and the hub's access control
lets the ``viewer`` identity do nothing else).

A row is published once both robots' states of the same tick are heard (the base's
command in the components of the scenario's ``base.model``). Each state carries the
velocities its robot applied during the last tick, so the commands shown
are the applied ones (and the base's, the phase its last command belonged to: the switch
shows one tick after the coordinator's record of it); the task errors are to the final
targets (``z_f``, ``φ_d``) — the coordinator's profile ``z_d(t)`` is not on the network.
"""

from __future__ import annotations

import threading

import numpy as np

from common.arm.task import task_state
from common.base.kinematics import diff_drive_wheels
from common.core.keys import Keys
from common.io.recording import Row
from common.net.messages import ArmState, BaseState, DecodeError, decode
from common.security.auth import SecureBus

__all__ = ["PairViewer"]

WINDOW = 256  # ticks kept waiting for the other robot's state of the same tick


class PairViewer:
    """Hear pair ``pair`` on ``bus`` and publish its rows on ``live``. ``secret``: the
    pair's message key when the operator has it (then forged or replayed messages are
    dropped as the robots drop them); None: envelopes are read unverified."""

    def __init__(self, bus, pair: str, sc, arm, objective, live, secret: bytes | None = None):
        self.keys, self.sc, self.arm, self.objective, self.live = (
            Keys(pair),
            sc,
            arm,
            objective,
            live,
        )
        # authenticity and freshness as the robots check them (unverified without the key)
        self.secure = SecureBus(bus, secret, verify=secret is not None)
        self.dt = float(sc.sim.dt)
        self.z_f, self.phi_d = float(sc.task.z_f), float(sc.task.phi_d)
        from common.base import base_model

        self.base = base_model(sc.base.model)  # whose command the base's states carry
        self.lock = threading.Lock()
        from common.compiled.fastsim import StateKernel

        self.kernel = StateKernel.maybe(sc.sim.compiled, arm, objective)
        self.pending: dict = {"arm": {}, "base": {}}
        self.epoch = None
        self.heard = self.published = 0
        self.last_tick = -1  # the newest tick published: older or re-sent states are not
        self.overtaken = 0
        self.unpaired = 0  # states dropped unshown: a newer tick of both robots came first
        self.sessions = 0  # epochs seen (a new one starts over)
        self.malformed: dict = {}  # 'malformed: why' -> count
        for role, cls in (("arm", ArmState), ("base", BaseState)):
            bus.subscribe(self.keys.state(role), self._on(role, cls))

    @property
    def waiting(self) -> int:
        """States heard whose other robot's state of the same tick has not come yet."""
        with self.lock:
            return sum(len(p) for p in self.pending.values())

    @property
    def rejected(self) -> dict:
        """What was dropped, by reason."""
        return {**self.secure.rejected, **self.malformed}

    def _on(self, role: str, cls):
        nq = self.arm.nq if role == "arm" else len(self.base.command)

        def callback(key: str, payload: bytes) -> None:
            with self.lock:
                opened = self.secure.open(key, payload, any_epoch=True)
                if opened is None:
                    return
                epoch, body = opened
                try:
                    msg = decode(body, cls, nq)
                except DecodeError as exc:
                    why = f"malformed: {exc}"
                    self.malformed[why] = self.malformed.get(why, 0) + 1
                    return
                if epoch != self.epoch:  # a new session: start over
                    self.epoch = epoch
                    self.sessions += 1
                    self.unpaired += sum(len(p) for p in self.pending.values())
                    self.pending = {"arm": {}, "base": {}}
                    self.last_tick = -1
                    self.live.new_session()
                self.heard += 1
                if msg.tick <= self.last_tick:  # a re-sent state, or one overtaken: shown
                    self.overtaken += 1
                    return
                mine, other = self.pending[role], self.pending["base" if role == "arm" else "arm"]
                if msg.tick in other:
                    pair = {role: msg, ("base" if role == "arm" else "arm"): other.pop(msg.tick)}
                    self.last_tick = msg.tick
                    for pending in (mine, other):  # older ticks will never be shown now
                        for old in [t for t in pending if t < msg.tick]:
                            del pending[old]
                            self.unpaired += 1
                    self._publish(pair["arm"], pair["base"])
                else:
                    if msg.tick in mine:  # re-sent while its pair is awaited: the newest kept
                        self.overtaken += 1
                    mine[msg.tick] = msg
                    while len(mine) > WINDOW:
                        mine.pop(min(mine))
                        self.unpaired += 1

        return callback

    def _publish(self, a: ArmState, b: BaseState) -> None:
        q = np.array(a.q, float)
        if self.kernel is not None:  # the row as the run's recorder computes it
            p_e, a_e, phi, H = self.kernel.state(q)
            z = float(p_e[2])
        else:
            ts = task_state(self.arm, q)
            p_e, a_e, phi, z = ts.p, ts.ae, ts.phi, ts.z
            H = self.objective.value(self.arm, ts)
        v, vy, w = (float(x) for x in self.base.twist(b.u))
        wheels = diff_drive_wheels(v, w, self.sc.base.wheel_radius, self.sc.base.track)
        r = Row(
            t=a.tick * self.dt,
            q=q,
            qdot=np.array(a.qdot, float),
            p_e=p_e,
            a_e=a_e,
            H=float(H),
            base=np.array(b.pose, float),
            v=v,
            vy=vy,
            omega=w,
            u=np.array(b.u, float),
            wheels=np.asarray(wheels, float),
            z_error=self.z_f - z,
            phi_error=self.phi_d - phi,
            phase=int(b.phase),
        )
        self.live.publish(r)
        self.published += 1
