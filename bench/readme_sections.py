"""One place that rewrites a benchmark's section of ``bench/README.md``.

The benchmark scripts (run as ``python bench/<script>.py``, so this folder is on ``sys.path``)
each own one ``## ...`` section; regenerating it replaces exactly that section and leaves the
others as they are.
"""

from __future__ import annotations

from pathlib import Path


def replace_section(path: Path, heading: str, section: str) -> None:
    """Replace the section that starts with ``heading`` by ``section`` (or append it)."""
    path = Path(path)
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    start = text.find(heading)
    if start < 0:
        text = text.rstrip("\n") + "\n\n" + section
    else:
        nxt = text.find("\n## ", start + len(heading))
        text = text[:start] + section + ("\n" + text[nxt + 1:] if nxt >= 0 else "")
    path.write_text(text)
