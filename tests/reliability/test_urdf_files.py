"""Hostile URDF files are refused in one line before Pinocchio reads them, within bounds.

Pinocchio's parser is native code: a closing joint crashed the process, a NaN inertia
was built as 0 and a 1000-joint chain exhausted memory. Every case runs in a forked child
(:func:`~._guard.run_guarded`), so a crash is seen as one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hopfield_id.errors import ModelError, SettingError

from ._guard import MEMORY_LIMIT, TIME_LIMIT, run_guarded

pytest.importorskip("pinocchio")

from hopfield_id.robots import RobotModel
from hopfield_id.robots.urdf_checks import MAX_URDF_JOINTS, check_urdf

INERTIA = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"'


def _link(name: str, mass: str = "1", inertia: str = INERTIA) -> str:
    return (f'<link name="{name}"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/>'
            f'<mass value="{mass}"/><inertia {inertia}/></inertial></link>')


def _joint(name: str, parent: str, child: str, *, axis: str = "0 1 0", extra: str = "",
           kind: str = "revolute") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 0.2" rpy="0 0 0"/>'
            f'<axis xyz="{axis}"/><limit lower="-3" upper="3" effort="10" velocity="5"/>'
            f'<dynamics damping="0.1" friction="0.2"/>{extra}</joint>')


def _robot(*parts: str, head: str = "") -> str:
    return head + '<robot name="r">' + "".join(parts) + "</robot>"


def _chain(n: int) -> str:
    parts = ['<link name="l0"/>']
    for k in range(1, n + 1):
        parts += [_link(f"l{k}"), _joint(f"j{k}", f"l{k - 1}", f"l{k}")]
    return _robot(*parts)


TWO = ['<link name="base"/>', _link("a"), _link("b"),
       _joint("j1", "base", "a"), _joint("j2", "a", "b")]

#: id -> (file text, regex of the one-line refusal)
REFUSED: dict[str, tuple[str, str]] = {
    "a closing joint (a link with two parents)": (
        _robot(*TWO, _joint("close", "base", "b")),
        r"link 'b' is the child of joints 'j2' and 'close': a closed kinematic loop"),
    "a cycle without a root": (
        _robot(_link("a"), _link("b"), _joint("j1", "a", "b"), _joint("j2", "b", "a")),
        r"form a cycle|every link is the child of a joint"),
    "two trees": (
        _robot(*TWO, '<link name="other"/>'), r"2 root links \(base, other\)"),
    "a joint to a missing link": (
        _robot(*TWO, _joint("j3", "b", "nowhere")), r"names link 'nowhere'"),
    "iyy = nan": (_robot('<link name="base"/>', _link("a", inertia=INERTIA.replace(
        'iyy="0.01"', 'iyy="nan"')), _joint("j1", "base", "a")),
        r"link 'a' <inertia> iyy='nan' is not finite"),
    "mass = inf": (_robot('<link name="base"/>', _link("a", mass="inf"),
                          _joint("j1", "base", "a")), r"<mass> value='inf' is not finite"),
    "origin = 1e400": (_robot(*TWO).replace('xyz="0 0 0.2"', 'xyz="0 0 1e400"', 1),
                       r"joint 'j1' <origin> xyz='0 0 1e400' is not finite"),
    "a text number": (_robot(*TWO).replace('damping="0.1"', 'damping="lots"', 1),
                      r"joint 'j1' <dynamics> damping='lots': 'lots' is not a number"),
    "a limit of nan": (_robot(*TWO).replace('upper="3"', 'upper="nan"', 1),
                       r"<limit> upper='nan' is not finite"),
    "a mass of 1e300": (_robot('<link name="base"/>', _link("a", mass="1e300"),
                               _joint("j1", "base", "a")), r"magnitude above 1e\+12"),
    "a negative mass": (_robot('<link name="base"/>', _link("a", mass="-1"),
                               _joint("j1", "base", "a")), r"<mass> value=-1 is negative"),
    "an inertia that is not positive semi-definite": (
        _robot('<link name="base"/>', _link("a", inertia=INERTIA.replace(
            'ixy="0"', 'ixy="0.5"')), _joint("j1", "base", "a")),
        r"link 'a' <inertia> is not positive semi-definite \(eigenvalues -0\.49"),
    "a zero axis": (_robot('<link name="base"/>', _link("a"),
                           _joint("j1", "base", "a", axis="0 0 0")),
                    r"joint 'j1' <axis> xyz='0 0 0': an axis needs three numbers, not all zero"),
    "a mimic joint that is kept": (
        _robot(*TWO[:4], _joint("j2", "a", "b", extra='<mimic joint="j1" multiplier="1"/>')),
        r"joint 'j2' of r.urdf is a mimic joint, which is not supported"),
    "an entity declaration": (
        _robot(*TWO, head='<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY a "aaaa">]>'),
        r"DOCTYPE and ENTITY declarations are not accepted"),
    "a billion laughs": (
        _robot(*TWO, head='<!DOCTYPE r [<!ENTITY l "lol"><!ENTITY l2 "&l;&l;&l;&l;">]>'),
        r"DOCTYPE and ENTITY declarations are not accepted"),
    "malformed XML": (_robot(*TWO)[:-10], r"not well-formed XML at line 1"),
    "another root element": ("<sdf/>", r"the root element is <sdf>, not <robot>"),
    "a duplicate link": (_robot(*TWO, _link("a")), r"link 'a' is defined twice"),
    "a closing fixed joint": (_robot(*TWO, _joint("close", "base", "b", kind="fixed")),
                              r"link 'b' is the child of joints 'j2' and 'close'"),
    "an axis of length 1e-300": (_robot('<link name="base"/>', _link("a"),
                                        _joint("j1", "base", "a", axis="1e-300 0 0")),
                                 r"an axis needs three numbers, not all zero"),
    "a mass of 1_000 (Python syntax)": (
        _robot('<link name="base"/>', _link("a", mass="1_000"), _joint("j1", "base", "a")),
        r"'1_000' is not a number"),
    "a hex float": (
        _robot('<link name="base"/>', _link("a", mass="0x1p3"), _joint("j1", "base", "a")),
        r"'0x1p3' is not a number"),
    "Infinity": (
        _robot('<link name="base"/>', _link("a", mass="Infinity"), _joint("j1", "base", "a")),
        r"value='Infinity' is not finite"),
    "an external entity": (
        _robot(*TWO, head='<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>'),
        r"DOCTYPE and ENTITY declarations are not accepted"),
    "a 1000-joint chain": (_chain(1000), rf"1000 movable joints of 1000, more than the "
                                         rf"{MAX_URDF_JOINTS} movable"),
}


def _load(path: Path) -> int:
    return RobotModel.from_urdf(path, margin=0.5).n_joints


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_hostile_urdf_is_refused_in_one_line_before_pinocchio(case: str,
                                                                tmp_path: Path) -> None:
    text, pattern = REFUSED[case]
    path = tmp_path / "r.urdf"
    path.write_text(text)
    outcome = run_guarded(_load, path)
    assert outcome.kind == "raised", outcome.describe()
    assert outcome.error_type is ModelError, outcome.describe()
    assert "\n" not in outcome.message
    import re

    assert re.search(pattern, outcome.message), outcome.message
    assert outcome.seconds <= 2.0 and outcome.peak_bytes <= MEMORY_LIMIT // 8


def test_a_mimic_joint_that_is_locked_is_accepted(tmp_path: Path) -> None:
    text = _robot(*TWO[:4], _joint("j2", "a", "b", extra='<mimic joint="j1"/>'))
    path = tmp_path / "r.urdf"
    path.write_text(text)
    assert check_urdf(path).mimic == ("j2",)
    model = RobotModel.from_urdf(path, margin=0.5, joints=["j1"])
    assert model.joint_names == ("j1",)


def _chain_model(path: Path) -> tuple[int, float]:
    model = RobotModel.from_urdf(path, margin=0.5, joints=["j1", "j2", "j3"])
    q = np.zeros(3)
    return model.n_joints, float(np.abs(model.full_regressor(q, q, np.ones(3))).sum())


def test_a_long_chain_with_its_joints_locked_loads_within_bounds(tmp_path: Path) -> None:
    path = tmp_path / "chain.urdf"
    path.write_text(_chain(MAX_URDF_JOINTS))
    outcome = run_guarded(_chain_model, path)
    assert outcome.kind == "returned", outcome.describe()
    assert outcome.value[0] == 3 and outcome.value[1] > 0
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


def _states(path: Path, states: int) -> int:
    return RobotModel.from_urdf(path, margin=0.5, identification_states=states).n_joints


@pytest.mark.parametrize("states", [100_000_000, 10**18])
def test_too_many_identification_states_are_refused(states: int, tmp_path: Path) -> None:
    path = tmp_path / "r.urdf"
    path.write_text(_robot(*TWO))
    outcome = run_guarded(_states, path, states)
    assert outcome.kind == "raised" and outcome.error_type is SettingError, \
        outcome.describe()
    assert "identification_states" in outcome.message and "at most" in outcome.message
    assert outcome.seconds <= 2.0


def test_every_shipped_example_robot_but_the_inconsistent_ones_passes() -> None:
    import glob

    from hopfield_id.robots.urdfs import example_robot_urdf

    root = example_robot_urdf("panda").parents[2]
    refused = []
    for f in sorted(glob.glob(str(root / "**" / "*.urdf"), recursive=True)):
        try:
            check_urdf(f)
        except ModelError as exc:
            refused.append(str(exc).split(":")[0])
    # tiago's antenna and romeo_laas_small's body have inertias with a negative
    # eigenvalue.
    assert set(refused) <= {"URDF tiago.urdf", "URDF tiago_no_hand.urdf",
                            "URDF tiago_dual.urdf", "URDF romeo_laas_small.urdf"}, refused


@pytest.mark.parametrize("margin", [1e300, 1e7])
def test_a_margin_beyond_any_box_is_refused(margin: float, tmp_path: Path) -> None:
    path = tmp_path / "r.urdf"
    path.write_text(_robot(*TWO))
    with pytest.raises(SettingError, match="margin must be at most"):
        RobotModel.from_urdf(path, margin=margin)
    assert RobotModel.from_urdf(path, margin=1e3).n_joints == 2


def _three_links(path: Path) -> Path:
    path.write_text(_robot(_link("base"), _link("l1"), _link("l2"),
                           _joint("j1", "base", "l1"), _joint("j2", "l1", "l2")))
    return path


def _without(path: Path, without: object, joints: object) -> int:
    return RobotModel.from_urdf(path, margin=0.5, without=without, joints=joints).n_joints


#: id -> (without=, joints=, error class, text of the message)
WITHOUT_CASES = {
    "the root link": (("base",), None, ModelError,
                      "without: 'base' is the root link of robot.urdf; removing it would "
                      "remove the whole robot"),
    "a joint name instead of a link": (("j2",), None, ModelError,
                                       "without: 'j2' is not a link of robot.urdf"),
    "a number": (3, None, SettingError, "without must be a sequence of link names, got 3"),
    "a kept joint below a removed link": (("l2",), ("j1", "j2"), ModelError,
                                          "joints: 'j2' lies below a link removed by "
                                          "without=('l2',)"),
    "every movable joint": (("l1",), None, ModelError, "the robot has no movable joint"),
}


@pytest.mark.parametrize("case", list(WITHOUT_CASES))
def test_a_hostile_without_names_the_argument(case: str, tmp_path: Path) -> None:
    without, joints, error, text = WITHOUT_CASES[case]
    outcome = run_guarded(_without, _three_links(tmp_path / "robot.urdf"), without, joints)
    assert outcome.kind == "raised", outcome.describe()
    assert outcome.error_type is not None and issubclass(outcome.error_type, error), (
        outcome.describe())
    assert text in outcome.message and "could not read URDF" not in outcome.message
    assert outcome.seconds <= TIME_LIMIT and outcome.peak_bytes <= MEMORY_LIMIT


def test_without_a_leaf_link_keeps_the_others(tmp_path: Path) -> None:
    assert _without(_three_links(tmp_path / "robot.urdf"), ("l2",), None) == 1
