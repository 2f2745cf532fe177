"""One rclpy node in a context of its own, spun by a background thread: how the agents'
ROS 2 plants, the simulated robots and the bridge each hold their node without touching
the process's signal handlers (the agent's own SIGINT/SIGTERM handling stays in charge).

Fast DDS's shared-memory transport leaves ``/dev/shm/fastdds_*`` segments behind when a
process exits, readable by every user of the machine and holding the samples they carried
(joint states, odometry, commands). The project's nodes speak UDP only
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, unless the environment says otherwise): nothing of
theirs is left in ``/dev/shm``."""

from __future__ import annotations

import os
import threading

from common.core.errors import RendezvousError
from common.ros2 import require_rclpy

__all__ = ["OwnNode"]


def _first_line(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


class OwnNode:
    """A node named ``name`` in ``namespace`` (empty: the root), in its own rclpy context
    (domain: ``ROS_DOMAIN_ID``, as every ROS 2 process). With ``spin=True`` a daemon
    thread runs its callbacks until :meth:`close`; otherwise the owner calls
    :meth:`spin_once`."""

    def __init__(self, name: str, namespace: str = "", spin: bool = True):
        rclpy = require_rclpy()
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        # no shared-memory segments (see the module's docstring); set before the first
        # participant of the process exists, as Fast DDS reads it then
        os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
        self.context = Context()
        try:  # rcl's own errors (a bad ROS_DOMAIN_ID, a bad name) in one line
            rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:
            raise RendezvousError(f"ROS 2 did not start: {_first_line(exc)}") from None
        try:
            self.node = rclpy.create_node(
                name,
                namespace=namespace.strip("/") and "/" + namespace.strip("/"),
                context=self.context,
                start_parameter_services=False,
                enable_rosout=False,
            )
        except Exception as exc:
            self.context.shutdown()
            raise RendezvousError(f"ROS 2 node {name!r}: {_first_line(exc)}") from None
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._closed = threading.Event()
        self._thread = None
        if spin:
            self._thread = threading.Thread(target=self._spin, name=f"rclpy-{name}", daemon=True)
            self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        while not self._closed.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except ExternalShutdownException:
                return
            except Exception:  # a context shut down under the spin: closing
                if self._closed.is_set() or not self.context.ok():
                    return
                raise

    def spin_once(self, timeout: float) -> None:
        """Run the callbacks that are ready, waiting at most ``timeout`` seconds."""
        self.executor.spin_once(timeout_sec=max(timeout, 0.0))

    def close(self) -> None:
        """Stop the spin thread, destroy the node, shut the context down (idempotent)."""
        if self._closed.is_set():
            return
        self._closed.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            if self.context.ok():
                self.context.shutdown()
