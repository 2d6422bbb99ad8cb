"""One way to write an output file: never through a symbolic link, never half a file.

Every file the package writes (tables, JSON, reports, figures, checkpoints, sweep parts,
generated modules) goes through `open_output` or one of its shorthands. The data
go to a fresh temporary file in the destination folder (a random name created with
``O_EXCL | O_NOFOLLOW``, so nobody can plant a link at it in advance) that is renamed
over the destination once complete. Refused, with an
[`OutputPathError`][hopfield_id.errors.OutputPathError] naming the
path: a destination that is a symbolic link (whose target someone else chose), a folder
or a special file (device, FIFO, socket), and a symbolic link among the folders between
``root`` and the destination (folders planted inside an output folder are not followed;
``root`` itself is the caller's choice and may be a link).

Where the platform offers it (Linux, macOS) the folders are opened one component at a
time with ``O_NOFOLLOW | O_DIRECTORY`` and every later step works relative to that
descriptor, so a folder swapped for a link between the check and the write is not
followed either.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from .errors import OutputPathError

__all__ = ["make_output_dirs", "open_output", "remove_stale_temporaries", "save_figure",
           "write_bytes", "write_text"]

_O_DIRECTORY = getattr(os, "O_DIRECTORY", 0)
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_O_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_O_BINARY = getattr(os, "O_BINARY", 0)
# Relative operations on a folder descriptor (openat, renameat...); absent on Windows.
_DIR_FD = (os.open in os.supports_dir_fd and os.rename in os.supports_dir_fd
           and os.stat in os.supports_dir_fd and os.mkdir in os.supports_dir_fd
           and os.unlink in os.supports_dir_fd and bool(_O_DIRECTORY and _O_NOFOLLOW))
#: Permission bits of a new file before the umask (the usual 0o644 for umask 022).
FILE_MODE = 0o644


def _kind(mode: int) -> str | None:
    """What a non-regular file is, in words (None for a regular file)."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "a special file"


def _refuse(path: Path, kind: str, what: str = "output file") -> OutputPathError:
    return OutputPathError(f"{str(path)!r} is {kind}, not a regular file; refusing to write "
                           f"the {what} through it: remove it or choose another output "
                           "folder")


def _relative_parts(folder: Path, root: Path | None) -> tuple[Path, tuple[str, ...]]:
    if root is None:
        return folder, ()
    root = Path(root)
    try:
        rel = folder.relative_to(root)
    except ValueError:
        raise ValueError(f"{folder} is not inside the output root {root}") from None
    if ".." in rel.parts:
        raise ValueError(f"{folder}: '..' is not allowed below the output root {root}")
    return root, rel.parts


def _open_dir(folder: Path, root: Path | None, create: bool) -> int:
    """A descriptor of ``folder``, each component below ``root`` opened without following
    a link (and created when ``create``)."""
    base, parts = _relative_parts(folder, root)
    if create:
        base.mkdir(parents=True, exist_ok=True)
    fd = os.open(base, os.O_RDONLY | _O_DIRECTORY | _O_CLOEXEC)
    here = base
    try:
        for part in parts:
            here = here / part
            if create:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(part, 0o777, dir_fd=fd)
            try:
                nfd = os.open(part, os.O_RDONLY | _O_DIRECTORY | _O_NOFOLLOW | _O_CLOEXEC,
                              dir_fd=fd)
            except OSError as exc:
                if exc.errno in (errno.ELOOP, errno.ENOTDIR, errno.EMLINK):
                    st = os.stat(part, dir_fd=fd, follow_symlinks=False)
                    raise OutputPathError(
                        f"{str(here)!r} is {_kind(st.st_mode) or 'a file'}, not a folder; "
                        "refusing to write through it: remove it or choose another output "
                        "folder") from None
                raise
            os.close(fd)
            fd = nfd
    except BaseException:
        os.close(fd)
        raise
    return fd


def _check_path_components(folder: Path, root: Path | None, create: bool) -> None:
    """Without folder descriptors: the same refusals by ``lstat`` (a race remains)."""
    base, parts = _relative_parts(folder, root)
    if create:
        base.mkdir(parents=True, exist_ok=True)
    here = base
    for part in parts:
        here = here / part
        try:
            st = os.lstat(here)
        except FileNotFoundError:
            if not create:
                raise
            os.mkdir(here)
            continue
        if not stat.S_ISDIR(st.st_mode):
            raise OutputPathError(f"{str(here)!r} is {_kind(st.st_mode) or 'a file'}, not "
                                  "a folder; refusing to write through it: remove it or "
                                  "choose another output folder")


def make_output_dirs(folder: str | Path, *, root: str | Path) -> Path:
    """Create ``folder`` and the folders between ``root`` and it, refusing a link or a
    file planted among them ([`OutputPathError`][hopfield_id.errors.OutputPathError]); ``root`` is
    created as given."""
    folder = Path(folder)
    if _DIR_FD:
        os.close(_open_dir(folder, Path(root), create=True))
    else:
        _check_path_components(folder, Path(root), create=True)
    return folder


def _check_destination(name: str, shown: Path, dir_fd: int | None, what: str) -> None:
    try:
        st = (os.stat(name, dir_fd=dir_fd, follow_symlinks=False) if dir_fd is not None
              else os.lstat(shown))
    except FileNotFoundError:
        return
    kind = _kind(st.st_mode)
    if kind is not None:
        raise _refuse(shown, kind, what)


@contextlib.contextmanager
def open_output(path: str | Path, mode: str = "w", *, root: str | Path | None = None,
                encoding: str = "utf-8", newline: str | None = None, durable: bool = False,
                what: str = "output file") -> Iterator[IO[Any]]:
    """A file object whose content replaces ``path`` when the ``with`` block succeeds.

    Parameters
    ----------
    path : path
        The destination.
    mode : ``"w"`` or ``"wb"``
        Text or binary.
    root : path, optional
        The output folder ``path`` lies in (default: its own folder). Folders between
        ``root`` and ``path`` must be real folders; ``root`` may be a link.
    encoding, newline : str
        Of a text file.
    durable : bool
        ``fsync`` the file before the rename (checkpoints: the old one stays until the
        new one is on disk).
    what : str
        The kind of file, for messages ("checkpoint").

    Yields
    ------
    file object
        On an exception in the block the temporary file is removed and ``path`` is left
        as it was.

    Raises
    ------
    OutputPathError
        ``path`` is a symbolic link, a folder or a special file, or a folder on the way
        is a link or a file.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb'; got {mode!r}")
    path = Path(path)
    folder, name = path.parent, path.name
    if name in ("", ".", ".."):
        raise ValueError(f"{path}: not a file name")
    dir_fd = _open_dir(folder, None if root is None else Path(root), create=False) \
        if _DIR_FD else None
    if dir_fd is None:
        _check_path_components(folder, None if root is None else Path(root), create=False)
    try:
        _check_destination(name, path, dir_fd, what)
        # A fresh unpredictable name, created exclusively and never through a link.
        tmp = f".{name}.{os.getpid()}-{secrets.token_hex(8)}.tmp"
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_NOFOLLOW | _O_CLOEXEC | _O_BINARY
        fd = (os.open(tmp, flags, FILE_MODE, dir_fd=dir_fd) if dir_fd is not None
              else os.open(folder / tmp, flags, FILE_MODE))
        try:
            raw = os.fdopen(fd, "wb")
        except BaseException:
            os.close(fd)
            raise
        try:
            with raw:
                if mode == "w":
                    text = io.TextIOWrapper(raw, encoding=encoding, newline=newline)
                    try:
                        yield text
                        text.flush()
                    finally:
                        text.detach()
                else:
                    yield raw
                raw.flush()
                if durable:
                    os.fsync(raw.fileno())
            # Checked again: a link planted meanwhile is replaced, never followed, but
            # refusing it keeps the rule the same whatever the timing.
            _check_destination(name, path, dir_fd, what)
            if dir_fd is not None:
                os.rename(tmp, name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
            else:
                os.replace(folder / tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                if dir_fd is not None:
                    os.unlink(tmp, dir_fd=dir_fd)
                else:
                    os.unlink(folder / tmp)
            raise
    finally:
        if dir_fd is not None:
            os.close(dir_fd)


def write_text(path: str | Path, text: str, *, root: str | Path | None = None,
               what: str = "output file") -> None:
    """Write ``text`` (UTF-8) to ``path`` through `open_output`."""
    with open_output(path, "w", root=root, what=what) as f:
        f.write(text)


def write_bytes(path: str | Path, data: bytes, *, root: str | Path | None = None,
                durable: bool = False, what: str = "output file") -> None:
    """Write ``data`` to ``path`` through `open_output`."""
    with open_output(path, "wb", root=root, durable=durable, what=what) as f:
        f.write(data)


def save_figure(fig: Any, path: str | Path, *, root: str | Path | None = None,
                **kwargs: Any) -> None:
    """``fig.savefig`` into a file object from `open_output` (the format from the
    suffix of ``path``, ``png`` without one)."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".").lower() or "png")
    with open_output(path, "wb", root=root, what="figure") as f:
        fig.savefig(f, **kwargs)


def remove_stale_temporaries(path: str | Path) -> None:
    """Remove the temporary files `open_output` left for ``path`` in processes that
    were killed mid-write (``.<name>.<pid>-<hex>.tmp`` whose process no longer runs).

    Only regular files are removed (a link of that name is removed, never followed).
    """
    path = Path(path)
    prefix = f".{path.name}."
    try:
        names = os.listdir(path.parent)
    except OSError:
        return
    for name in names:
        if not (name.startswith(prefix) and name.endswith(".tmp")):
            continue
        pid_text, _, token = name[len(prefix):-len(".tmp")].partition("-")
        if not (pid_text.isdigit() and len(token) == 16) or int(pid_text) == os.getpid():
            continue
        try:
            os.kill(int(pid_text), 0)
        except ProcessLookupError:
            with contextlib.suppress(OSError):
                os.unlink(path.parent / name)
        except (PermissionError, OverflowError):
            continue  # another user's live process, or not a process id
