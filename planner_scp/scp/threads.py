"""BLAS threads while plans run (threadpoolctl).

A plan's dense BLAS calls are small (SuperLU's supernodes in the Newton starts, batched 13 x 13
products), too small to gain from a second thread, and where another busy process or thread shares
the cores (the planner beside the simulator and the choreographer, a ROS executor) OpenBLAS's
threads wait on each other and a plan takes about twice as long. :func:`blas_threads` limits every
BLAS library the process has loaded to the given count for the duration of a ``with`` block and
restores the previous setting after the last block that is still open (plans in several threads
share the one setting). threadpoolctl does this for each BLAS build and symbol prefix that numpy and
scipy ship, which environment variables cannot once the libraries are loaded.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from threadpoolctl import ThreadpoolController

_lock = threading.Lock()
_open = 0
_controller: ThreadpoolController | None = None
_restore: Any = None


@contextmanager
def blas_threads(count: int) -> Iterator[None]:
    """At most ``count`` BLAS threads inside the block (``count`` <= 0: leave them as they are)."""
    global _open, _controller, _restore
    if count <= 0:
        yield
        return
    with _lock:
        if _open == 0:
            if _controller is None:
                _controller = ThreadpoolController()
            _restore = _controller.limit(limits=count, user_api="blas")
        _open += 1
    try:
        yield
    finally:
        with _lock:
            _open -= 1
            if _open == 0 and _restore is not None:
                _restore.restore_original_limits()
                _restore = None
