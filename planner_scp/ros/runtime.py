"""Run ROS 2 nodes in a background thread of this process, on their own context.

Used by choreographer_sim's one-process system, the tests and the benchmark::

    with RosRuntime(domain_id=lease.domain_id) as rt:
        node = rt.add(PlannerNode(context=rt.context))
        ...

Shutdown order matters with the pip ROS 2 wheels (a spinning executor thread that outlives
``rclpy.shutdown`` aborts the interpreter): executor shutdown -> join the spin thread -> destroy
the nodes (newest first) -> shut the context down. :meth:`close` does exactly that.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import TypeVar

from planner_scp.ros.env import configure_node_environment

N = TypeVar("N")


class RosRuntime:
    """A context plus a multi-threaded executor spinning in a daemon thread."""

    def __init__(self, domain_id: int | None = None, args: Sequence[str] | None = None, threads: int = 4) -> None:
        # a node's environment: the user's ROS settings, loopback-only where none (planner_scp.ros.env);
        # domain_id (the tests' private ones) wins over ROS_DOMAIN_ID
        resolved = configure_node_environment()
        self.domain_id = resolved.domain_id if domain_id is None else int(domain_id)
        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id, args=list(args) if args else None)
        self.executor = MultiThreadedExecutor(num_threads=threads, context=self.context)
        self.nodes: list = []
        self._thread: threading.Thread | None = None
        self._own: list[tuple[object, object, threading.Thread]] = []  # (node, executor, thread)
        self._closed = False

    def add(self, node: N, own_thread: bool = False) -> N:
        """Spin ``node`` (created with ``context=self.context``) from now on; returns it.

        ``own_thread``: in a single-threaded executor of its own, in a thread of its own, for a node whose
        callbacks must not queue behind the others' (the recorder, a client watching telemetry): the shared
        executor rebuilds its wait set from every node's entities for each batch it dispatches, and beside
        a simulator running faster than real time it fell seconds behind its subscriptions' queues.
        """
        self.nodes.append(node)
        if own_thread:
            from rclpy.executors import SingleThreadedExecutor

            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(node)
            thread = threading.Thread(target=self._spin, args=(executor,), name=f"ros-{node.get_name()}",
                                      daemon=True)
            self._own.append((node, executor, thread))
            thread.start()
            return node
        self.executor.add_node(node)
        if self._thread is None:
            self._thread = threading.Thread(target=self._spin, args=(self.executor,), name="ros-executor",
                                            daemon=True)
            self._thread.start()
        return node

    @staticmethod
    def _spin(executor) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            executor.spin()
        except ExternalShutdownException:
            pass

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` ran."""
        return self._closed

    def close(self, timeout_s: float = 10.0) -> None:
        """Stop spinning, destroy the nodes, shut the context down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        import rclpy

        # Stop dispatching first and let in-flight callbacks end: rclpy's MultiThreadedExecutor.shutdown
        # destroys its guard condition before joining its threads, so a callback still running would
        # then fail in gc.trigger() ("cannot use Destroyable ...", printed as a never-retrieved error).
        own = {id(node) for node, _, _ in self._own}
        for node in self.nodes:
            if id(node) not in own:
                self.executor.remove_node(node)
        for node, executor, _ in self._own:
            executor.remove_node(node)
        time.sleep(0.1)
        self.executor.shutdown(timeout_sec=timeout_s)
        if self._thread is not None:
            self._thread.join(timeout_s)
        for _, executor, thread in self._own:
            executor.shutdown(timeout_sec=timeout_s)
            thread.join(timeout_s)
        for node in reversed(self.nodes):
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001, S110 - keep tearing down the others
                pass
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> RosRuntime:  # noqa: PYI034 - typing.Self needs Python 3.11
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
