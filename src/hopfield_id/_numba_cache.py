"""Keep Numba's on-disk cache honest across edits and upgrades.

Numba keys a cached function on the source file that defines it, not on the files of
the functions it calls. A loop in ``_engine.py`` that inlines kernels from
``_kernels.py`` would therefore keep running stale machine code after ``_kernels.py``
changes (an upgrade, an edit). `invalidate_if_changed` stores a digest of every
file a cached module depends on, plus the Numba version, next to that module's cache
entries, and deletes those entries when the digest differs, before anything is loaded
from them.

The entries live where Numba's cache locators put them, the first of these that can be
written: ``$NUMBA_CACHE_DIR/<dir>_<hash>`` when that variable is set, ``__pycache__``
next to the source file, else (a read-only install, e.g. a system site-packages) the
user-wide ``~/.cache/numba/<dir>_<hash>`` (``$XDG_CACHE_HOME`` honoured).
``NUMBA_CACHE_LOCATOR_CLASSES`` reorders or restricts them, as it does for Numba.

When none of those can be written (a read-only install and an unwritable home), the
package's own functions are cached in a private folder of the user,
``$TMPDIR/hopfield_id-<uid>/numba`` (`private_directory`: created with mode 0700
and used only if it is a real folder owned by this user that nobody else can write, since
Numba's cache index is a pickle and loading it runs code). Without such a folder they run
uncached, with a one-line note on standard error, instead of failing at import with
Numba's ``cannot cache function``.
"""

from __future__ import annotations

import hashlib
import os
import stat
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numba
from numba.core import caching as _caching
from numba.core import dispatcher as _dispatcher
from numba.core.caching import _CacheLocator, _SourceFileBackedLocatorMixin
from numba.misc.appdirs import AppDirs

from ._safe_write import write_text

__all__ = ["cache_directory", "invalidate_if_changed", "invalidate_with_siblings",
           "note_once", "private_directory", "trusted_directory"]

_PACKAGE = Path(__file__).resolve().parent
_NOTED: set[str] = set()


def _uid() -> int:
    # Windows has no user ids; a folder per process is private there too.
    return os.getuid() if hasattr(os, "getuid") else os.getpid()


def note_once(text: str) -> None:
    """Print ``hopfield-id: <text>`` on standard error, once per process."""
    if text not in _NOTED:
        _NOTED.add(text)
        print(f"hopfield-id: {text}", file=sys.stderr)


def trusted_directory(path: Path) -> str | None:
    """Why ``path`` may not hold code this process will load (None: it may).

    It must be a real folder (not a symbolic link), owned by the current user and not
    writable by the group or others: anyone else who can write there can make this
    process run their code (a generated module, a pickled Numba cache index).
    """
    try:
        st = os.lstat(path)
    except OSError as exc:
        return f"cannot inspect it ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a folder"
    uid = getattr(os, "getuid", None)
    if uid is not None and st.st_uid != uid():
        return f"it is owned by uid {st.st_uid}, not by this user (uid {uid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return (f"others can write to it (mode {stat.S_IMODE(st.st_mode):o}; "
                "`chmod go-w` it if that is a mistake)")
    return None


def private_directory(sub: str | None = None) -> Path | None:
    """``$TMPDIR/hopfield_id-<uid>`` (or its ``sub`` folder), created with mode 0700, or
    None with a one-line note when it is not a private folder of this user."""
    base = Path(tempfile.gettempdir()) / f"hopfield_id-{_uid()}"
    path = base if sub is None else base / sub
    for folder in (base, path):
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
        except OSError as exc:
            note_once(f"cannot create the private cache folder {folder} ({exc.strerror}); "
                      "compiled code and generated modules are not cached on disk")
            return None
        why = trusted_directory(folder)
        if why is not None:
            note_once(f"not using the cache folder {folder}: {why}; compiled code and "
                      "generated modules are not cached on disk (remove it to cache again)")
            return None
    return path


def _ours(py_file: str) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(_PACKAGE)
    except (OSError, ValueError):
        return False


class PrivateCacheLocator(_SourceFileBackedLocatorMixin, _CacheLocator):
    """Numba cache locator of last resort for this package's files: the private folder
    ``$TMPDIR/hopfield_id-<uid>/numba`` (see `private_directory`)."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        base = private_directory("numba")
        assert base is not None  # from_function checked it
        self._cache_path = str(base / self.get_suitable_cache_subpath(py_file))

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> PrivateCacheLocator | None:
        if not _ours(py_file) or private_directory("numba") is None:
            return None
        locator: PrivateCacheLocator | None = super().from_function(py_func, py_file)
        return locator


if PrivateCacheLocator not in _caching.CacheImpl._locator_classes:
    _caching.CacheImpl._locator_classes.append(PrivateCacheLocator)

_enable_caching = _dispatcher.Dispatcher.enable_caching


def _enable_caching_or_run_uncached(self: Any) -> None:
    """Numba's ``enable_caching``; for this package's functions with nowhere to cache,
    run them uncached with a note instead of failing at import."""
    try:
        _enable_caching(self)
    except RuntimeError as exc:
        module = getattr(self.py_func, "__module__", "") or ""
        # This package and its generated modules (hopfield_id_generated_*) only.
        if not module.startswith("hopfield_id") or "cannot cache function" not in str(exc):
            raise
        if not _NOTED:  # one line: a refused private folder has said it already
            note_once("no folder to cache compiled code in (home, install and temporary "
                      "folders unusable); running uncached, every start compiles again")
        self._cache = _caching.NullCache()


if getattr(_dispatcher.Dispatcher.enable_caching, "__name__", "") != \
        _enable_caching_or_run_uncached.__name__:
    _dispatcher.Dispatcher.enable_caching = _enable_caching_or_run_uncached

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
    if not override and _ours(module_file):
        dirs.append(Path(tempfile.gettempdir()) / f"hopfield_id-{_uid()}" / "numba" / subpath)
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
    private = Path(tempfile.gettempdir()) / f"hopfield_id-{_uid()}"
    for path in _candidates(str(module_file)):
        if path.is_relative_to(private) and private_directory("numba") is None:
            continue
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
        write_text(stamp, stamp_value)
        return removed
    except OSError:
        # Another process may be cleaning the same directory; what is left is either
        # deleted or fresh, and the stamp is rewritten by the next import.
        return False


def invalidate_with_siblings(module_file: str, pattern: str = "_*.py") -> bool:
    """`invalidate_if_changed` with every file next to ``module_file`` that matches
    ``pattern`` as a dependency.

    The one rule of the compiled estimators: each of their cached modules depends on all
    of them (``estimators/_*.py``), so no list of what calls what can go stale when a
    kernel starts calling another file (``_stream.py`` inlines the steps of every
    ``_kernels*.py`` through ``_engine.py``). An edit recompiles them all, once.
    """
    siblings = sorted(str(p) for p in Path(module_file).parent.glob(pattern))
    return invalidate_if_changed(module_file, siblings)
