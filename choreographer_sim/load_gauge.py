"""The mission runner's measure of the machine's load, taken where the planner would feel it.

A fixed workload (a sparse LU factorisation and solves, of the planner's kind) runs in a worker process
of its own, started with the runner at the planner's priority, and the gauge reports how much longer it
takes now than when the session started. In the stack's own process the workload measured the wrong
thing: SuperLU holds the interpreter lock, so beside the simulator's and executors' threads one run
took ten times as long on an idle machine (false "load" that lowered the pushed limits), and while it
ran it starved that process's subscriptions.
"""

from __future__ import annotations

import subprocess
import sys
import time

_MATRIX = None


def _workload() -> float:
    """Seconds for one run of the workload in this (worker) process; the matrix is built once."""
    global _MATRIX
    import numpy as np
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    if _MATRIX is None:
        rng = np.random.default_rng(0)
        n = 1500
        a = sp.random(n, n, density=2e-3, random_state=rng, format="csc")
        _MATRIX = ((a @ a.T + sp.identity(n) * n * 1e-3).tocsc(), rng.normal(size=n))
    matrix, rhs = _MATRIX
    t0 = time.perf_counter()
    lu = spla.splu(matrix)
    for _ in range(10):
        lu.solve(rhs)
    return time.perf_counter() - t0


def serve() -> None:
    """The worker: one line in, one run of the workload, its seconds out as a line; until stdin closes."""
    _workload()  # build the matrix before the first request
    print("ready", flush=True)
    for _ in sys.stdin:
        print(repr(_workload()), flush=True)


class LoadGauge:
    """Slowdown of the machine since :meth:`calibrate`: the fastest of ``repeats`` runs now over the
    fastest of ``repeats`` then (so a blip does not count). Close it (or use ``with``) to end its worker."""

    def __init__(self, repeats: int = 3) -> None:
        self.repeats = repeats
        self.reference: float | None = None
        self._worker = subprocess.Popen(  # started now, at this process's priority
            [sys.executable, "-c", "from choreographer_sim.load_gauge import serve; serve()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        if self._worker.stdout.readline().strip() != "ready":
            self.close()
            raise RuntimeError("the load gauge's worker did not start")

    def _run(self) -> float:
        self._worker.stdin.write("\n")
        self._worker.stdin.flush()
        return float(self._worker.stdout.readline())

    def _best(self) -> float:
        return min(self._run() for _ in range(self.repeats))

    def calibrate(self) -> None:
        self.reference = self._best()

    def slowdown(self) -> float:
        """Now over the calibration (1 without one)."""
        if not self.reference:
            return 1.0
        return self._best() / self.reference

    def close(self) -> None:
        if self._worker.poll() is None:
            self._worker.stdin.close()
            try:
                self._worker.wait(10)
            except subprocess.TimeoutExpired:
                self._worker.kill()
                self._worker.wait(10)
        self._worker.stdout.close()

    def __enter__(self) -> LoadGauge:  # noqa: PYI034 - typing.Self needs Python 3.11
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
