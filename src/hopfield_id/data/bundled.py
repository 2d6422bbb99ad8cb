"""Measured benchmark data shipped with hopfield-id ([`data_path`][hopfield_id.data.data_path]).

The files and their citations are listed in ``SOURCE.md`` next to this module:

* ``DATA_EMPS.mat``, ``DATA_EMPS_PULSES.mat`` -- EMPS positioning system
  (Janot, Gautier and Brunot, 2019);
* ``dataBenchmark.csv`` -- cascaded tanks (Schoukens, Mattsson, Wigren and Noël, 2016).
"""

from __future__ import annotations

import pathlib
from importlib import resources

from ..errors import DataError

__all__ = ["data_path"]


def _available() -> list[str]:
    root = resources.files("hopfield_id.data")
    return sorted(
        entry.name
        for entry in root.iterdir()
        if entry.is_file() and not entry.name.endswith((".py", ".pyc"))
    )


def data_path(name: str) -> pathlib.Path:
    """Return the filesystem path of a bundled data file.

    Parameters
    ----------
    name : str
        File name inside the package data folder, e.g. ``"DATA_EMPS.mat"``.

    Returns
    -------
    pathlib.Path
        Absolute path of the file.

    Raises
    ------
    DataError
        If ``name`` is not a bundled file (the message lists the available ones), or if the
        package is installed in a form (e.g. a zip archive) that has no real file to point at.

    Examples
    --------
    >>> data_path("DATA_EMPS.mat").name
    'DATA_EMPS.mat'
    """
    # A bare file name only: anything with separators could escape the package folder.
    if not isinstance(name, str) or not name or pathlib.PurePath(name).name != name:
        raise DataError(f"data file name must be a bare file name, got {name!r}")
    resource = resources.files("hopfield_id.data").joinpath(name)
    if not resource.is_file():
        raise DataError(f"no bundled data file {name!r}; available: {', '.join(_available())}")
    if not isinstance(resource, pathlib.Path):
        raise DataError(
            f"bundled data file {name!r} is not on the filesystem (package installed as an "
            "archive?); install hopfield-id unpacked to use data_path"
        )
    return resource.resolve()
