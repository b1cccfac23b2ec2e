"""Atomic file writes: a crash or kill leaves the old file or the whole new one, never half.

Every file the package writes (solution files, dataset shards and manifests, model weights and
sidecars, evaluation results, OOD detectors) goes through :func:`atomic_open`. The temporary file
is ``.<name>.<random>.tmp`` beside the target (dataset resumption removes leftovers of that form)
and gets the usual 0644 mode before it replaces the target.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any


@contextmanager
def atomic_open(path: str | Path, mode: str = "w", durable: bool = False, **kwargs: Any) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on a clean exit it replaces ``path``.

    ``durable`` also fsyncs the data before the rename (dataset shards: hours of compute).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
