"""Helpers for the tests that run real rclpy: loopback DDS, a domain id per test, hard timeouts.

Every ROS test does::

    with hard_timeout(60), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        ...

* :func:`hard_timeout` raises TimeoutError in the test (SIGALRM) when it runs too long, and if the
  process is stuck in C code past a grace period, dumps every thread's stack and exits, so a test
  can fail but never hang CI.
* :class:`Collector` is a node that records what arrives on some topics.
"""

from __future__ import annotations

import contextlib
import faulthandler
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from planner_scp.ros.env import configure_loopback

configure_loopback(0, export_domain=False)  # loopback profile for every participant of the test process

#: (position, orientation) of the node tests' goals: a start, a near goal and a farther one (ISS)
START = ((10.9, -7.0, 4.9), (0.0, 0.0, 0.0, 1.0))
GOAL = ((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))
FAR_GOAL = ((11.4, -6.0, 5.2), (0.0, 0.0, 0.258819, 0.9659258))


@contextlib.contextmanager
def hard_timeout(seconds: float, grace_s: float = 30.0) -> Iterator[None]:
    """TimeoutError after ``seconds``; hard exit with stack dumps ``grace_s`` later."""

    def on_alarm(signum: int, frame: Any) -> None:
        raise TimeoutError(f"test exceeded its hard timeout of {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    faulthandler.dump_traceback_later(seconds + grace_s, exit=True, file=sys.stderr)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        faulthandler.cancel_dump_traceback_later()


def wait_for(predicate: Callable[[], Any], timeout_s: float, what: str, period_s: float = 0.01) -> Any:
    """Poll ``predicate`` until truthy; its value, or AssertionError naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(period_s)


def make_collector(context: Any, topics: dict[str, tuple[type, Any]], name: str = "collector") -> Any:
    """A node subscribed to ``topics`` {name: (msg type, qos)}; ``node.messages[topic]`` fills up."""
    from rclpy.node import Node

    class Collector(Node):
        def __init__(self) -> None:
            super().__init__(name, context=context)
            self.lock = threading.Lock()
            self.messages: dict[str, list] = {t: [] for t in topics}
            self.subs = {topic: self.create_subscription(msg_type, topic, self._cb(topic), qos)
                         for topic, (msg_type, qos) in topics.items()}

        def matched(self) -> bool:
            """Every topic has at least one publisher matched."""
            return all(sub.get_publisher_count() > 0 for sub in self.subs.values())

        def _cb(self, topic: str) -> Callable[[Any], None]:
            def cb(msg: Any) -> None:
                with self.lock:
                    self.messages[topic].append(msg)
            return cb

        def get(self, topic: str) -> list:
            with self.lock:
                return list(self.messages[topic])

    return Collector()
