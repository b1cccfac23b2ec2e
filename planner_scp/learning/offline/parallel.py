"""Run independent tasks on local cores (joblib/loky) or on a Dask distributed cluster.

Dataset generation and evaluation both hand out self-contained tasks (a shard of sample
indices) and write the results in the driver as they come back, in completion order. Workers
therefore need the package but no shared file system; the driver alone touches the disk.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

T = TypeVar("T")


def map_unordered(func: Callable[..., Any], tasks: Sequence[T], args: tuple = (), jobs: int = -1,
                  scheduler: str | None = None) -> Iterator[tuple[T, Any]]:
    """Yield ``(task, func(task, *args))`` as each finishes.

    ``jobs``: local worker processes (-1: all cores, 1: in this process); ``scheduler``: address
    of a running Dask scheduler (``tcp://host:port``), which replaces the local pool.
    """
    if scheduler:
        yield from _dask(func, tasks, args, scheduler)
    elif jobs == 1 or len(tasks) <= 1:
        for task in tasks:
            yield task, func(task, *args)
    else:
        yield from _loky(func, tasks, args, jobs)


def _pair(func: Callable[..., Any], task: Any, *args: Any) -> tuple[Any, Any]:
    return task, func(task, *args)


def _loky(func: Callable[..., Any], tasks: Sequence[T], args: tuple, jobs: int) -> Iterator[tuple[T, Any]]:
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
    yield from parallel(delayed(_pair)(func, t, *args) for t in tasks)


def _dask(func: Callable[..., Any], tasks: Sequence[T], args: tuple, scheduler: str) -> Iterator[tuple[T, Any]]:
    from dask.distributed import Client, as_completed

    with Client(scheduler, timeout="30s") as client:
        futures = {client.submit(func, t, *args, pure=False, key=f"{func.__name__}-{i}-{os.getpid()}"): t
                   for i, t in enumerate(tasks)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
            fut.release()
