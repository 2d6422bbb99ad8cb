"""Locate the URDF files installed by PyPI ``example-robot-data``.

The wheel installs its robots under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots/<name>_description/urdf/``
and ships no Python loader, so the files are found through the distribution's own file
list (`importlib.metadata`); nothing about this machine's layout is assumed.
"""

from __future__ import annotations

import difflib
import importlib.metadata
from pathlib import Path

from ..errors import ModelError

__all__ = ["example_robot_names", "example_robot_urdf"]

_DISTRIBUTION = "example-robot-data"


def _urdf_files() -> list[importlib.metadata.PackagePath]:
    try:
        dist = importlib.metadata.distribution(_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise ModelError(
            "example-robot-data is not installed; install it with "
            "pip install 'hopfield-id[robots]' or give the path of a URDF file"
        ) from None
    files = dist.files or []
    return [f for f in files if f.suffix == ".urdf" and "/robots/" in f.as_posix()]


def _robot_of(file: importlib.metadata.PackagePath) -> str:
    # .../robots/<name>_description/urdf/<file>.urdf
    parts = file.parts
    description = parts[parts.index("robots") + 1]
    return description.removesuffix("_description")


def example_robot_names() -> tuple[str, ...]:
    """Names of the robots whose URDFs example-robot-data installed (``panda``, ``ur``...)."""
    return tuple(sorted({_robot_of(f) for f in _urdf_files()}))


def example_robot_urdf(robot: str, variant: str | None = None) -> Path:
    """Path of an installed example-robot-data URDF.

    Parameters
    ----------
    robot : str
        Robot folder name without ``_description``, e.g. ``"panda"``, ``"double_pendulum"``.
    variant : str, optional
        File name without ``.urdf`` (default: the file named like the robot), e.g.
        ``"double_pendulum_continuous"`` or ``"ur5_robot"``.

    Returns
    -------
    pathlib.Path
        Absolute path of the file.

    Raises
    ------
    ModelError
        If the package is missing or the robot or variant does not exist (the message lists
        what does).
    """
    files = _urdf_files()
    mine = [f for f in files if _robot_of(f) == robot]
    if not mine:
        names = sorted({_robot_of(f) for f in files})
        close = difflib.get_close_matches(robot, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ModelError(
            f"robot={robot!r} is not in example-robot-data{hint} Known robots: "
            f"{', '.join(names)}"
        )
    stem = robot if variant is None else variant
    match = [f for f in mine if f.stem == stem]
    if not match:
        raise ModelError(
            f"robot {robot!r} has no URDF named {stem!r}.urdf; pass variant= one of "
            f"{', '.join(sorted(f.stem for f in mine))}"
        )
    dist = importlib.metadata.distribution(_DISTRIBUTION)
    return Path(str(dist.locate_file(match[0]))).resolve()
