"""Where compiled code and generated modules are cached, when the home folder cannot be
written: a private folder of the user, checked before anything in it is loaded.

Numba's cache index is a pickle and generated modules are imported, so a cache folder
someone else can write is a way to run code as the user. Each case runs a fresh
interpreter on a copy of the package whose ``__pycache__`` folders are files (a read-only
install, even for root), with ``HOME`` under a file (unwritable) and ``TMPDIR`` a test
folder, and checks the outcome, the note on standard error and what was written where.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

import hopfield_id

PROBE = """
from hopfield_id.model import get_model
from hopfield_id.estimators import _kernels
import hopfield_id.simulation.online
reg = get_model("manipulator").linear_regression()
print("phi", _kernels.phi_gain(1.0, 0.1))
"""


@pytest.fixture(scope="module")
def read_only_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    site = tmp_path_factory.mktemp("site")
    shutil.copytree(Path(hopfield_id.__file__).parent, site / "hopfield_id",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [p for p in (site / "hopfield_id").rglob("*") if p.is_dir()] + [
            site / "hopfield_id"]:
        (folder / "__pycache__").write_text("")  # neither Python nor Numba can write here
    return site


def _run(site: Path, tmp: Path, tmpdir: Path) -> subprocess.CompletedProcess[str]:
    (tmp / "homefile").write_text("")
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "PYTHONPATH": str(site),
           "HOME": str(tmp / "homefile" / "home"), "TMPDIR": str(tmpdir)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                          text=True, timeout=240, cwd=tmp)
    assert time.perf_counter() - t0 < 240
    return proc


def _private(tmpdir: Path) -> Path:
    return tmpdir / f"hopfield_id-{os.getuid()}"


def test_an_unwritable_home_caches_in_a_private_folder(read_only_install: Path,
                                                        tmp_path: Path) -> None:
    tmpdir = tmp_path / "t"
    tmpdir.mkdir()
    proc = _run(read_only_install, tmp_path, tmpdir)
    assert proc.returncode == 0 and "phi 0.0951" in proc.stdout, proc.stderr
    assert "Traceback" not in proc.stderr and "cannot cache" not in proc.stderr
    private = _private(tmpdir)
    st = os.lstat(private)
    assert stat.S_ISDIR(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o700
    assert st.st_uid == os.getuid()
    assert list((private / "generated").glob("hopfield_id_generated_*.py"))
    assert list((private / "numba").rglob("*.nbi"))  # Numba's index: cached
    assert not (tmpdir / "hopfield_id_generated").exists()
    again = _run(read_only_install, tmp_path, tmpdir)
    assert again.returncode == 0 and again.stderr.strip() == "", again.stderr


def _attacked(kind: str, private: Path, elsewhere: Path) -> None:
    if kind == "owned by another user":
        private.mkdir(mode=0o700)
        os.chown(private, 65534, 65534)
    elif kind == "writable by others":
        private.mkdir()
        private.chmod(0o777)
    else:
        private.symlink_to(elsewhere, target_is_directory=True)


@pytest.mark.parametrize("kind", ["owned by another user", "writable by others",
                                  "a symbolic link"])
def test_a_planted_cache_folder_is_not_used(kind: str, read_only_install: Path,
                                            tmp_path: Path) -> None:
    if kind == "owned by another user" and os.geteuid() != 0:
        pytest.skip("giving a folder to another user needs root")
    tmpdir = tmp_path / "t"
    tmpdir.mkdir()
    elsewhere = tmp_path / "attacker"
    elsewhere.mkdir(mode=0o700)
    private = _private(tmpdir)
    _attacked(kind, private, elsewhere)
    proc = _run(read_only_install, tmp_path, tmpdir)
    assert proc.returncode == 0 and "phi 0.0951" in proc.stdout, proc.stderr
    notes = proc.stderr.strip().splitlines()
    assert len(notes) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(private) in notes[0] and "not cached on disk" in notes[0]
    written = [*private.rglob("*")] if not private.is_symlink() else [*elsewhere.rglob("*")]
    assert written == []  # nothing cached where someone else can write


def test_the_old_shared_folder_is_never_loaded(read_only_install: Path,
                                               tmp_path: Path) -> None:
    tmpdir = tmp_path / "t"
    tmpdir.mkdir()
    first = _run(read_only_install, tmp_path, tmpdir)
    assert first.returncode == 0, first.stderr
    names = [p.name for p in (_private(tmpdir) / "generated").glob("*.py")]
    shutil.rmtree(_private(tmpdir))
    shared = tmpdir / "hopfield_id_generated"
    shared.mkdir()
    marker = tmp_path / "pwned"
    for name in names:  # the module an attacker can predict, with a payload
        (shared / name).write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    proc = _run(read_only_install, tmp_path, tmpdir)
    assert proc.returncode == 0 and not marker.exists(), proc.stderr
