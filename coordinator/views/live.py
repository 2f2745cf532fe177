"""Live views over Foxglove's WebSocket protocol: the channels of ``run.mcap``
(:mod:`common.io.recording`) served while a run goes on — from the coordinator's recorder
(``rendezvous run --live``) or from a pair's Zenoh keys heard as a plain subscriber
(``rendezvous view``, :mod:`coordinator.views.viewer`)."""

from __future__ import annotations

import time

import numpy as np

from common.io.recording import Row, RunLog, row

__all__ = ["LiveServer"]

BACKLOG = 1024  # messages buffered per client (foxglove-sdk's default); the oldest dropped
STATIC_EVERY = 2.0  # s of wall time: the description and the base's body, for new clients
PATHS_EVERY = 0.5  # s of wall time: the paths so far


class LiveServer:
    """A Foxglove WebSocket server on ``host:port`` (0: any free port, see :attr:`port`)
    with the run's channels; :meth:`publish` one row at a time, or :meth:`listener`
    as a :class:`~common.sim.recorder.Recorder`'s. ``backlog``: the messages buffered for
    each client; a client that falls further behind loses the oldest (a live view stays
    live rather than late; run.mcap keeps every tick)."""

    def __init__(
        self, sc, arm, port: int = 8765, host: str = "127.0.0.1", name="rendezvous",
        backlog: int = BACKLOG,
    ):  # fmt: skip
        import foxglove

        from coordinator.views.gate import OriginGate

        self.ctx = foxglove.Context()
        try:  # on loopback, behind the gate that decides who may watch
            self.server = foxglove.start_server(name=name, host="127.0.0.1", port=0,
                                                context=self.ctx,
                                                message_backlog_size=int(backlog))  # fmt: skip
        except RuntimeError as exc:  # foxglove-sdk: a port in use, an address not ours
            raise OSError(0, f"cannot serve Foxglove's WebSocket on {host}:{port}: {exc}") from None
        try:
            self.gate = OriginGate(host, port, self.server.port)
        except OSError as exc:
            self.server.stop()
            raise OSError(0, f"cannot serve Foxglove's WebSocket on {host}:{port}: "
                          f"{exc.strerror or exc}") from None  # fmt: skip
        self.host = host
        self.log = RunLog(self.ctx, arm, sc)
        self._static_at = self._paths_at = -1e9
        self.published = 0
        self.new_session()

    def new_session(self) -> None:
        """A new run on the same server: its paths and its switch start afresh."""
        self._ee: list = []
        self._base: list = []
        self._switched = False

    @property
    def port(self) -> int:
        return self.gate.port

    @property
    def url(self) -> str:
        """Where to connect, with the token that opens it from anywhere."""
        return self.gate.url("ws")

    def publish(self, r: Row) -> None:
        """One row live, with the static scene and the paths now and then, and the
        meeting point (the end effector's xy) from the row the scheme switched."""
        switched = bool(r.phase == 2)
        meeting = np.asarray(r.p_e, float)[:2] if switched and not self._switched else None
        self._switched = switched
        now = time.monotonic()
        if now - self._static_at >= STATIC_EVERY:
            self.log.static(float(r.t))
            self._static_at = now
        self.log.tick(r, switched)
        self._ee.append(np.asarray(r.p_e, float))
        self._base.append(np.asarray(r.base, float))
        if now - self._paths_at >= PATHS_EVERY or meeting is not None:
            self.log.paths(float(r.t), np.array(self._ee), np.array(self._base), meeting)
            self._paths_at = now
        self.published += 1

    def listener(self, T, i: int) -> None:
        """For a recorder: row ``i`` of ``T`` is complete."""
        self.publish(row(T, i))

    def close(self) -> None:
        self.gate.close()
        self.server.stop()
