"""A changed kernel file never runs stale cached machine code, wherever Numba caches.

Each test builds a two-file package in a temporary directory: ``kern.py`` defines a
jitted ``f`` and ``loop.py`` a cached ``g`` that calls it, guarded by
:func:`hopfield_id._numba_cache.invalidate_if_changed` as ``_engine.py`` is. A first
process fills the cache, ``kern.py`` is edited, and a second process must see the edit.
Without the guard the second process loads ``g`` from the cache with the old ``f``
inlined (Numba checks only the file that defines ``g``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

KERN = '''
import numba

@numba.njit(cache=True)
def f():
    return {value}
'''

LOOP = '''
from pathlib import Path

import numba

from hopfield_id._numba_cache import invalidate_if_changed

invalidate_if_changed(__file__, [str(Path(__file__).with_name("kern.py"))])

from kern import f  # noqa: E402

@numba.njit(cache=True)
def g():
    return f() + 0.5
'''

SRC = str(Path(__file__).resolve().parents[1] / "src")


def _run(pkg: Path, env: dict[str, str]) -> float:
    out = subprocess.run([sys.executable, "-c", "import loop; print(loop.g())"], cwd=pkg,
                         env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def _edit_and_rerun(tmp_path: Path, env_extra: dict[str, str], readonly: bool = False
                    ) -> tuple[float, float, list[Path]]:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "kern.py").write_text(KERN.format(value=1.0))
    (pkg / "loop.py").write_text(LOOP)
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "NUMBA_CACHE_LOCATOR_CLASSES")}
    env.update({"PYTHONPATH": os.pathsep.join([str(pkg), SRC]),
                "XDG_CACHE_HOME": str(tmp_path / "xdg"), "PYTHONDONTWRITEBYTECODE": "1"})
    env.update(env_extra)
    if readonly:
        pkg.chmod(0o555)
    try:
        first = _run(pkg, env)
        entries = sorted(p for p in tmp_path.rglob("loop.g-*.nbi"))
        if readonly:
            pkg.chmod(0o755)
        (pkg / "kern.py").write_text(KERN.format(value=2.0))
        if readonly:
            pkg.chmod(0o555)
        second = _run(pkg, env)
    finally:
        pkg.chmod(0o755)
    return first, second, entries


def test_in_tree_cache(tmp_path: Path):
    first, second, entries = _edit_and_rerun(tmp_path, {})
    assert (first, second) == (1.5, 2.5)
    assert [p.parent.name for p in entries] == ["__pycache__"]


def test_numba_cache_dir(tmp_path: Path):
    first, second, entries = _edit_and_rerun(tmp_path, {"NUMBA_CACHE_DIR": str(tmp_path / "nc")})
    assert (first, second) == (1.5, 2.5)
    assert len(entries) == 1 and (tmp_path / "nc") in entries[0].parents


def test_user_wide_fallback(tmp_path: Path):
    # What Numba does when the package directory cannot be written (a system-wide
    # install): as root every directory is writable, so the fallback is selected with
    # Numba's own locator override.
    first, second, entries = _edit_and_rerun(
        tmp_path, {"NUMBA_CACHE_LOCATOR_CLASSES": "UserWideCacheLocator"})
    assert (first, second) == (1.5, 2.5)
    assert len(entries) == 1 and (tmp_path / "xdg" / "numba") in entries[0].parents


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs a directory this user cannot write (root writes anywhere)")
def test_read_only_package_falls_back_to_the_user_wide_cache(tmp_path: Path):
    first, second, entries = _edit_and_rerun(tmp_path, {}, readonly=True)
    assert (first, second) == (1.5, 2.5)
    assert len(entries) == 1 and (tmp_path / "xdg" / "numba") in entries[0].parents


def test_a_sibling_rule_covers_a_kernel_it_was_not_told_about(tmp_path: Path):
    # invalidate_with_siblings needs no list of what calls what: the same edit of kern.py
    # reaches g through the rule "every sibling file is a dependency".
    loop = LOOP.replace(
        'from hopfield_id._numba_cache import invalidate_if_changed\n\n'
        'invalidate_if_changed(__file__, [str(Path(__file__).with_name("kern.py"))])',
        'from hopfield_id._numba_cache import invalidate_with_siblings\n\n'
        'invalidate_with_siblings(__file__, "*.py")')
    assert loop != LOOP
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "kern.py").write_text(KERN.format(value=1.0))
    (pkg / "loop.py").write_text(loop)
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "NUMBA_CACHE_LOCATOR_CLASSES")}
    env.update({"PYTHONPATH": os.pathsep.join([str(pkg), SRC]),
                "XDG_CACHE_HOME": str(tmp_path / "xdg"), "PYTHONDONTWRITEBYTECODE": "1"})
    assert _run(pkg, env) == 1.5
    (pkg / "kern.py").write_text(KERN.format(value=2.0))
    assert _run(pkg, env) == 2.5


def test_every_cached_estimator_module_follows_the_sibling_rule():
    # A cached module that inlines another file's kernels without the rule keeps stale
    # machine code after that file changes (seen: the streaming loops of _stream.py ran an
    # old recommended_step). _signal_kernels caches nothing itself: its generated modules
    # are named by a hash of their source and of _numerics.py.
    folder = Path(SRC) / "hopfield_id" / "estimators"
    cached = [p for p in sorted(folder.glob("_*.py"))
              if "cache=True" in p.read_text() and p.name != "_signal_kernels.py"]
    assert len(cached) >= 9
    for path in cached:
        assert "\ninvalidate_with_siblings(__file__)\n" in path.read_text(), path.name
