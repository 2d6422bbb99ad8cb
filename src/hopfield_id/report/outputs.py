"""Where a command writes: an output folder checked before any work is done."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import SettingError

__all__ = ["prepare_output_dir", "refuse_linked_default"]


def refuse_linked_default(path: str | Path, flag: str = "--out") -> None:
    """Refuse (``SettingError``) a default output folder with a symbolic link among its
    components: the user did not choose it, so someone else may have planted the link to
    send the results elsewhere."""
    out = Path(path)
    for parent in [out, *out.parents]:
        if parent.is_symlink():
            raise SettingError(f"{str(parent)!r} is a symbolic link; refusing to write the "
                               f"default output folder {str(out)!r} through it: remove it "
                               f"or give {flag} DIR")


def prepare_output_dir(path: str | Path, *, overwrite: bool, flag: str = "--out",
                       follow_links: bool = True) -> Path:
    """Create ``path`` (and its parents) for a command's outputs, or refuse clearly.

    Refused: a path that is a file or lies under a file, a folder that cannot be written,
    and a folder that already holds files unless ``overwrite`` (results are never replaced
    without a word). With ``follow_links=False`` (a default folder the user did not name,
    relative to the working folder) a symbolic link among its components is refused too:
    someone else may have planted it to send the results elsewhere.

    Raises
    ------
    SettingError
        Naming ``flag`` and the fix.
    """
    out = Path(path)
    if not follow_links:
        refuse_linked_default(out, flag)
    for parent in [out, *out.parents]:
        if parent.exists() and not parent.is_dir():
            raise SettingError(f"{flag} {str(out)!r}: {str(parent)!r} is a file, not a folder; "
                               "choose another output folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise SettingError(f"{flag} {str(out)!r} already holds results; pass --overwrite to "
                           "replace them or choose another output folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SettingError(f"{flag} {str(out)!r}: cannot create it ({exc.strerror}); choose a "
                           "folder you can write to") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise SettingError(f"{flag} {str(out)!r} is not writable; choose a folder you can "
                           "write to")
    return out
