"""Checks of a URDF file made before Pinocchio reads it.

Pinocchio's URDF parser is native code: a closing joint (a link that is the child of two
joints) crashes the process, a NaN inertia is reported and then built as 0, a ``<mimic>``
joint is read as an independent joint, and a long chain exhausts memory in
``createData``. `check_urdf` reads the file with the standard library's XML parser
(DTDs and entities refused, so nothing expands) and refuses, in one line naming the
element and the attribute, what the native code would mishandle:

* a file above `MAX_URDF_BYTES`, or with more than `MAX_URDF_JOINTS` movable
  joints, `MAX_URDF_ALL_JOINTS` joints or `MAX_URDF_ELEMENTS` elements;
* a ``<!DOCTYPE>`` or ``<!ENTITY>`` declaration, malformed XML, a root that is not
  ``<robot>``;
* duplicate link or joint names, a joint naming a link that does not exist, a link that
  is the child of two joints, a cycle, more than one root link;
* a number that does not parse, is not finite, or (mass, inertia, origins, axes) whose
  magnitude exceeds `MAX_URDF_MAGNITUDE`;
* a negative mass, an inertia matrix with a negative eigenvalue, a zero joint axis.

``<mimic>`` joints are reported (`UrdfSummary.mimic`) so that the loader refuses
them unless they are locked.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ModelError

__all__ = [
    "MAX_URDF_ALL_JOINTS",
    "MAX_URDF_BYTES",
    "MAX_URDF_ELEMENTS",
    "MAX_URDF_JOINTS",
    "MAX_URDF_MAGNITUDE",
    "UrdfSummary",
    "check_urdf",
]

#: Largest URDF file read, in bytes.
MAX_URDF_BYTES = 16 << 20
#: Most movable (not ``fixed``) joints of a file, and of a robot model once joints are
#: locked; Pinocchio's data grows faster than the joint count (128 take 1.3 s and
#: 0.2 GiB, 256 take 12 s and 1.1 GiB, 1000 exhaust memory).
MAX_URDF_JOINTS = 128
#: Most ``<joint>`` elements, fixed ones included (merged by Pinocchio as frames).
MAX_URDF_ALL_JOINTS = 1_000
#: Most XML elements in the file.
MAX_URDF_ELEMENTS = 200_000
#: Largest magnitude of a mass, inertia, origin or axis value: beyond it products of
#: these overflow in the regressor and its scales.
MAX_URDF_MAGNITUDE = 1e12

_NUMERIC: dict[str, tuple[str, ...]] = {
    "origin": ("xyz", "rpy"),
    "axis": ("xyz",),
    "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "limit": ("lower", "upper", "effort", "velocity"),
    "dynamics": ("damping", "friction"),
    "safety_controller": ("soft_lower_limit", "soft_upper_limit", "k_position",
                          "k_velocity"),
    "calibration": ("rising", "falling"),
    "mimic": ("multiplier", "offset"),
}
_BOUNDED = {"origin", "axis", "mass", "inertia"}
_DECLARATION = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)
_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_SPECIAL = re.compile(r"[+-]?(nan|inf|infinity)", re.IGNORECASE)


@dataclass(frozen=True)
class UrdfSummary:
    """What `check_urdf` found in a valid file.

    Attributes
    ----------
    name : str
        The robot's name.
    joints : int
        Number of ``<joint>`` elements.
    mimic : tuple of str
        Joints with a ``<mimic>`` element.
    """

    name: str
    joints: int
    mimic: tuple[str, ...]


def _refuse(path: Path, reason: str) -> ModelError:
    return ModelError(f"URDF {path.name}: {reason}")


def _numbers(path: Path, where: str, attr: str, text: str, bounded: bool) -> list[float]:
    values = []
    for token in text.split():
        # Only the decimal syntax the URDF parser reads: Python's float() also takes
        # "1_000", hex floats and "infinity", which the native parser reads differently.
        if _SPECIAL.fullmatch(token):
            raise _refuse(path, f"{where} {attr}={text!r} is not finite; give a number")
        if not _DECIMAL.fullmatch(token):
            raise _refuse(path, f"{where} {attr}={text!r}: {token!r} is not a number")
        v = float(token)
        if not math.isfinite(v):
            raise _refuse(path, f"{where} {attr}={text!r} is not finite; give a number")
        if bounded and abs(v) > MAX_URDF_MAGNITUDE:
            raise _refuse(path, f"{where} {attr}={text!r}: magnitude above "
                          f"{MAX_URDF_MAGNITUDE:g} (the unit should be SI: m, kg, kg m^2)")
        values.append(v)
    return values


def _check_numbers(path: Path, owner: str, element: ET.Element) -> None:
    for child in element.iter():
        attrs = _NUMERIC.get(child.tag)
        if attrs is None:
            continue
        for attr in attrs:
            text = child.get(attr)
            if text is not None:
                _numbers(path, f"{owner} <{child.tag}>", attr, text, child.tag in _BOUNDED)


def _check_inertial(path: Path, link: ET.Element, name: str) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    mass = inertial.find("mass")
    if mass is not None and mass.get("value") is not None:
        m = float(mass.get("value", "0"))
        if m < 0:
            raise _refuse(path, f"link {name!r} <mass> value={m:g} is negative")
    inertia = inertial.find("inertia")
    if inertia is None:
        return
    get = {k: float(inertia.get(k, "0")) for k in _NUMERIC["inertia"]}
    matrix = np.array([[get["ixx"], get["ixy"], get["ixz"]],
                       [get["ixy"], get["iyy"], get["iyz"]],
                       [get["ixz"], get["iyz"], get["izz"]]])
    eig = np.linalg.eigvalsh(matrix)
    scale = float(np.max(np.abs(eig))) if eig.size else 0.0
    if eig[0] < -(1e-9 * scale + 1e-12):  # rounding of a (near) zero matrix passes
        raise _refuse(path, f"link {name!r} <inertia> is not positive semi-definite "
                      f"(eigenvalues {', '.join(f'{e:.3g}' for e in eig)}); a rotational "
                      "inertia matrix has eigenvalues >= 0")


def check_urdf(path: str | Path) -> UrdfSummary:
    """Validate a URDF file before Pinocchio reads it (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    UrdfSummary

    Raises
    ------
    ModelError
        One line naming the file, the element, the attribute and what is wrong.
    """
    path = Path(path)
    with open(path, "rb") as f:
        data = f.read(MAX_URDF_BYTES + 1)
    if len(data) > MAX_URDF_BYTES:
        raise _refuse(path, f"the file is larger than {MAX_URDF_BYTES >> 20} MiB")
    if _DECLARATION.search(data):
        raise _refuse(path, "DOCTYPE and ENTITY declarations are not accepted (entities "
                      "could expand without bound); remove them")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        line, column = exc.position
        raise _refuse(path, f"not well-formed XML at line {line}, column {column + 1}"
                      ) from None
    if root.tag != "robot":
        raise _refuse(path, f"the root element is <{root.tag}>, not <robot>")
    count = 0
    for _ in root.iter():
        count += 1
        if count > MAX_URDF_ELEMENTS:
            raise _refuse(path, f"more than {MAX_URDF_ELEMENTS} XML elements")
    links = root.findall("link")
    joints = root.findall("joint")
    movable = sum(1 for j in joints if j.get("type") != "fixed")
    if movable > MAX_URDF_JOINTS or len(joints) > MAX_URDF_ALL_JOINTS:
        raise _refuse(path, f"{movable} movable joints of {len(joints)}, more than the "
                      f"{MAX_URDF_JOINTS} movable and {MAX_URDF_ALL_JOINTS} in all supported")
    link_names: set[str] = set()
    for link_element in links:
        name = link_element.get("name")
        if not name:
            raise _refuse(path, "a <link> without a name")
        if name in link_names:
            raise _refuse(path, f"link {name!r} is defined twice")
        link_names.add(name)
        _check_numbers(path, f"link {name!r}", link_element)
        _check_inertial(path, link_element, name)
    parent_of: dict[str, str] = {}
    parent_link: dict[str, str] = {}
    joint_names: set[str] = set()
    mimic: list[str] = []
    for joint in joints:
        name = joint.get("name")
        if not name:
            raise _refuse(path, "a <joint> without a name")
        if name in joint_names:
            raise _refuse(path, f"joint {name!r} is defined twice")
        joint_names.add(name)
        _check_numbers(path, f"joint {name!r}", joint)
        ends = {}
        for end in ("parent", "child"):
            element = joint.find(end)
            link = element.get("link") if element is not None else None
            if not link:
                raise _refuse(path, f"joint {name!r} has no <{end} link=...>")
            if link not in link_names:
                raise _refuse(path, f"joint {name!r} <{end}> names link {link!r}, which "
                              "is not defined")
            ends[end] = link
        child = ends["child"]
        if child in parent_of:
            raise _refuse(path, f"link {child!r} is the child of joints "
                          f"{parent_of[child]!r} and {name!r}: a closed kinematic loop, "
                          "which is not supported (a URDF describes a tree)")
        parent_of[child] = name
        parent_link[name] = ends["parent"]
        axis = joint.find("axis")
        if axis is not None and joint.get("type") not in ("fixed", "floating"):
            xyz = _numbers(path, f"joint {name!r} <axis>", "xyz", axis.get("xyz", "1 0 0"),
                           True)
            if len(xyz) != 3 or math.hypot(*xyz) < 1e-6:
                raise _refuse(path, f"joint {name!r} <axis> xyz={axis.get('xyz')!r}: an "
                              "axis needs three numbers, not all zero (a length of at "
                              "least 1e-6)")
        if joint.find("mimic") is not None:
            mimic.append(name)
    roots = sorted(link_names - set(parent_of))
    if len(roots) != 1 and links:
        if not roots:
            raise _refuse(path, "every link is the child of a joint: the joints form a "
                          "cycle, which is not supported (a URDF describes a tree)")
        raise _refuse(path, f"{len(roots)} root links ({', '.join(roots[:5])}): the links "
                      "must form one tree")
    # With one parent per link and one root, a link that cannot reach the root is on a
    # cycle.
    reaches: set[str] = set(roots)
    for start in link_names:
        seen: list[str] = []
        link = start
        while link not in reaches:
            if link in seen:
                cycle = ", ".join(sorted(parent_of[k] for k in seen))
                raise _refuse(path, f"the joints {cycle} form a cycle, which is not "
                              "supported (a URDF describes a tree)")
            seen.append(link)
            link = parent_link[parent_of[link]]
        reaches.update(seen)
    return UrdfSummary(name=root.get("name", ""), joints=len(joints), mimic=tuple(mimic))
