"""Declared state: frozen dataclasses hold only the fields their class declares.

What a controller, a reference or a structure derives while it is built is an internal
field (``internal_field``: not an argument, not in ``repr``, equality or hashing), stored
by ``set_field``, which refuses an undeclared name; and the source keeps at most a few
``type: ignore`` comments, each with its error code and the reason it is needed.
"""

from __future__ import annotations

import dataclasses
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hopfield_id.control import ComputedTorque, MechanicalStructure, MultisineReference, SlotineLi
from hopfield_id.estimators.base import internal_field, set_field
from hopfield_id.studies.scenarios import ManipulatorSetup

SRC = Path(__file__).resolve().parents[1] / "src"
#: The ceiling on ``type: ignore`` comments in the package.
MAX_TYPE_IGNORES = 10

SETUP = ManipulatorSetup()
MODEL = SETUP.model()
REF = MultisineReference(frequencies_hz=(0.15, 0.4, 0.9), amplitudes=(0.6, 0.3, 0.15),
                         phases=(0.0, 1.0, 2.0))


def _objects() -> dict[str, Any]:
    nominal = np.asarray(SETUP.theta_nominal, dtype=float)
    return {
        "reference": REF,
        "structure": MechanicalStructure.of(MODEL),
        "ce": ComputedTorque(MODEL, REF, bandwidth=10.0, damping=1.0),
        "fixed": ComputedTorque(MODEL, REF, kp=100.0, kd=20.0, theta=nominal),
        "scheduled": ComputedTorque(MODEL, REF, bandwidth=10.0, damping=1.0,
                                    theta=lambda t: nominal),
        "slotine_li": SlotineLi(model=MODEL, trajectory=REF, bandwidth=10.0, damping=1.0,
                                adaptation_gain=(100.0, 10.0, 10.0), theta0=nominal),
    }


OBJECTS = _objects()


@pytest.mark.parametrize("name", OBJECTS)
def test_an_instance_holds_only_its_declared_fields(name: str) -> None:
    obj = OBJECTS[name]
    fields = dataclasses.fields(obj)
    assert set(vars(obj)) <= {f.name for f in fields}
    # A field without a default exists only once __post_init__ has set it.
    no_default = {f.name for f in fields if f.default is dataclasses.MISSING
                  and f.default_factory is dataclasses.MISSING}
    assert no_default <= set(vars(obj))


@pytest.mark.parametrize("name", OBJECTS)
def test_internal_fields_are_not_arguments_nor_repr_nor_compared(name: str) -> None:
    obj = OBJECTS[name]
    internal = [f for f in dataclasses.fields(obj) if f.name.startswith("_")]
    assert internal, f"{name} declares no internal field"
    for f in internal:
        assert f.metadata.get("internal") is True, f.name
        assert (f.init, f.repr, f.compare) == (False, False, False), f.name
        assert f"{f.name}=" not in repr(obj)


def test_controllers_survive_pickling_bit_for_bit() -> None:
    x = np.array([0.3, -0.2])
    theta_hat = np.asarray(SETUP.theta_nominal, dtype=float) * 1.1
    for name in ("ce", "fixed", "slotine_li"):  # a lambda schedule does not pickle
        obj = OBJECTS[name]
        copy = pickle.loads(pickle.dumps(obj))
        assert repr(copy) == repr(obj)
        u, s = obj.command(obj.init(), 0.7, x, theta_hat, 1e-3)
        u2, s2 = copy.command(copy.init(), 0.7, x, theta_hat, 1e-3)
        assert u.tobytes() == u2.tobytes() and s.tobytes() == s2.tobytes(), name


def test_set_field_refuses_an_undeclared_name() -> None:
    with pytest.raises(AttributeError, match="MultisineReference declares no field '_w2'"):
        set_field(REF, "_w2", 1.0)


def test_an_internal_field_is_never_an_argument() -> None:
    flags: dict[str, Any] = {"init": True}
    with pytest.raises(TypeError, match="never an argument"):
        internal_field(0.0, **flags)


def test_type_ignores_are_few_and_explained() -> None:
    found = []
    for path in sorted((SRC / "hopfield_id").rglob("*.py")):
        for k, line in enumerate(path.read_text().splitlines(), 1):
            if "type: ignore" in line:
                found.append((path.relative_to(SRC), k, line))
    assert len(found) <= MAX_TYPE_IGNORES, "\n".join(f"{p}:{k}" for p, k, _ in found)
    explained = re.compile(r"# type: ignore\[[a-z-]+(,[a-z-]+)*\]  # \S")
    for path, k, line in found:
        assert explained.search(line), (f"{path}:{k}: a type: ignore names its error code "
                                        "and says why it is needed (# type: ignore[code]  "
                                        "# reason)")
