"""Keep Numba's on-disk cache honest across edits and upgrades.

Numba keys a cached function on the source file that defines it, not on the files of
the functions it calls. A loop in ``_engine.py`` that inlines kernels from
``_kernels.py`` would therefore keep running stale machine code after ``_kernels.py``
changes (an upgrade, an edit). :func:`invalidate_if_changed` stores a digest of every
file a cached module depends on, plus the Numba version, next to that module's cache
entries, and deletes those entries when the digest differs, before anything is loaded
from them.

The entries live where Numba's cache locators put them, the first of these that can be
written: ``$NUMBA_CACHE_DIR/<dir>_<hash>`` when that variable is set, ``__pycache__``
next to the source file, else (a read-only install, e.g. a system site-packages) the
user-wide ``~/.cache/numba/<dir>_<hash>`` (``$XDG_CACHE_HOME`` honoured).
``NUMBA_CACHE_LOCATOR_CLASSES`` reorders or restricts them, as it does for Numba.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numba
from numba.core.caching import _CacheLocator
from numba.misc.appdirs import AppDirs

__all__ = ["cache_directory", "invalidate_if_changed", "invalidate_with_siblings"]

# Numba's own locator order (numba.core.caching._CacheImpl._locator_classes).
_DEFAULT_LOCATORS = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")


def _candidates(module_file: str) -> list[Path]:
    """The directories Numba would try for ``module_file``, in its order."""
    subpath = _CacheLocator.get_suitable_cache_subpath(module_file)
    where = {
        "UserProvidedCacheLocator": (Path(numba.config.CACHE_DIR) / subpath
                                     if numba.config.CACHE_DIR else None),
        "InTreeCacheLocator": Path(module_file).parent / "__pycache__",
        "UserWideCacheLocator": Path(AppDirs(appname="numba", appauthor=False)
                                     .user_cache_dir) / subpath,
    }
    override = [c.strip().rsplit(".", 1)[-1]
                for c in (numba.config.CACHE_LOCATOR_CLASSES or "").split(",") if c.strip()]
    names = override or list(_DEFAULT_LOCATORS)
    dirs = [where[name] for name in names if where.get(name) is not None]
    # An unfamiliar locator class in the override: keep every known directory honest.
    if override and any(name not in where for name in override):
        dirs += [d for d in where.values() if d is not None and d not in dirs]
    return dirs


def _writable(path: Path) -> bool:
    """What Numba's ``ensure_cache_path`` demands of a cache directory."""
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def cache_directory(module_file: str) -> Path | None:
    """The directory Numba keeps the cache of ``module_file`` in (None: nowhere
    writable, so nothing is cached)."""
    for path in _candidates(str(module_file)):
        if _writable(path):
            return path
    return None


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
    cache_dir = cache_directory(str(module_file))
    if cache_dir is None:
        return False  # Numba cannot cache this module anywhere: nothing can be stale
    stamp = cache_dir / f"{src.stem}.deps-stamp"
    try:
        if stamp.exists() and stamp.read_text() == stamp_value:
            return False
        removed = False
        for entry in cache_dir.glob(f"{src.stem}.*.nb[ic]"):
            entry.unlink(missing_ok=True)
            removed = True
        stamp.write_text(stamp_value)
        return removed
    except OSError:
        # Another process may be cleaning the same directory; what is left is either
        # deleted or fresh, and the stamp is rewritten by the next import.
        return False


def invalidate_with_siblings(module_file: str, pattern: str = "_*.py") -> bool:
    """:func:`invalidate_if_changed` with every file next to ``module_file`` that matches
    ``pattern`` as a dependency.

    The one rule of the compiled estimators: each of their cached modules depends on all
    of them (``estimators/_*.py``), so no list of what calls what can go stale when a
    kernel starts calling another file (``_stream.py`` inlines the steps of every
    ``_kernels*.py`` through ``_engine.py``). An edit recompiles them all, once.
    """
    siblings = sorted(str(p) for p in Path(module_file).parent.glob(pattern))
    return invalidate_if_changed(module_file, siblings)
