"""Keeping numba's on-disk cache of the compiled kernels consistent with the sources.

numba's ``cache=True`` checks only the source file of each compiled function:
a kernel that inlines a function or a layout constant from another module is
*not* recompiled when that other module changes, and would run stale code
(silently wrong numbers) in a checkout being edited. Before the first kernel is
compiled or loaded, :func:`purge_stale` hashes the sources of ``pf_gym`` and
``baselines`` and, when the hash differs from the one recorded with the cache,
deletes the cached kernels so that they are compiled afresh. An installed,
read-only package (whose sources do not change) is left alone.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_STAMP = "pf_gym_sources.sha256"
_done = False


def _roots() -> list[Path]:
    here = Path(__file__).resolve().parent
    roots = [here]
    sibling = here.parent / "baselines"
    if sibling.is_dir():
        roots.append(sibling)
    return roots


def sources_hash() -> str:
    """sha256 over the relative paths and contents of every ``.py`` file of ``pf_gym`` and ``baselines``."""
    h = hashlib.sha256()
    for root in _roots():
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root.parent)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def purge_stale() -> None:
    """Delete numba's cached kernels of this package if any source changed since they were written (once per process)."""
    global _done
    if _done:
        return
    _done = True
    try:
        stamp = _roots()[0] / "__pycache__" / _STAMP
        digest = sources_hash()
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return
        for root in _roots():
            for pattern in ("*.nbi", "*.nbc"):
                for f in root.rglob(pattern):
                    f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest + "\n")
    except OSError:  # a read-only installation: its sources cannot have changed
        return
