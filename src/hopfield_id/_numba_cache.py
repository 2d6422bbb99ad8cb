"""Keep Numba's on-disk cache honest across edits and upgrades.

Numba keys a cached function on the source file that defines it, not on the files of
the functions it calls. A loop in ``_engine.py`` that inlines kernels from
``_kernels.py`` would therefore keep running stale machine code after ``_kernels.py``
changes (an upgrade, an edit). :func:`invalidate_if_changed` stores a digest of every
file a cached module depends on, plus the Numba version, and deletes that module's cache
entries when the digest differs, before anything is loaded from them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

import numba

__all__ = ["invalidate_if_changed"]


def invalidate_if_changed(module_file: str, dependencies: Iterable[str]) -> bool:
    """Delete the cache entries of ``module_file`` if its dependencies changed.

    Parameters
    ----------
    module_file : str
        ``__file__`` of the module whose jitted functions use ``cache=True``.
    dependencies : iterable of str
        Source files whose code those functions call.

    Returns
    -------
    bool
        Whether stale entries were removed.
    """
    src = Path(module_file)
    digest = hashlib.sha256(numba.__version__.encode())
    for dep in sorted({str(Path(d)) for d in [module_file, *dependencies]}):
        try:
            digest.update(Path(dep).read_bytes())
        except OSError:
            digest.update(dep.encode())
    stamp_value = digest.hexdigest()
    cache_dir = src.parent / "__pycache__"
    stamp = cache_dir / f"{src.stem}.deps-stamp"
    try:
        if stamp.exists() and stamp.read_text() == stamp_value:
            return False
        removed = False
        if cache_dir.is_dir():
            for entry in cache_dir.glob(f"{src.stem}.*.nb[ic]"):
                entry.unlink(missing_ok=True)
                removed = True
        cache_dir.mkdir(exist_ok=True)
        stamp.write_text(stamp_value)
        return removed
    except OSError:
        # A read-only install cannot be cleaned; Numba then falls back to its own
        # user-wide cache directory, which it also keys on the defining file only.
        return False
