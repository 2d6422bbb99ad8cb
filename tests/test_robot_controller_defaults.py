"""A robot controller drives its plant on parameters consistent with it, or says which
differ: the Z1 block of ``docs/robots.md`` runs as printed (the page itself is in the slow
set of ``test_docs_pages.py``), and the trap it warns about is named when it springs."""

from __future__ import annotations

import importlib.metadata
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pinocchio")
try:  # the example-robot-data wheel has URDF files but no importable module
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

from hopfield_id import ComputedTorque, simulate_robot
from hopfield_id.errors import DataError

ROOT = Path(__file__).resolve().parents[1]


def _z1_block() -> str:
    text = (ROOT / "docs" / "robots.md").read_text(encoding="utf-8")
    found = [b for b in re.findall(r"^```python\n(.*?)^```", text, re.M | re.S)
             if 'example_robot_urdf("z1")' in b]
    assert len(found) == 1, "docs/robots.md has one Z1 block"
    return found[0]


@pytest.fixture(scope="module")
def z1_page(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The namespace of the Z1 block, run as printed in a fresh folder."""
    import os

    folder = tmp_path_factory.mktemp("z1")
    here = Path.cwd()
    os.chdir(folder)
    try:
        namespace: dict[str, Any] = {}
        exec(compile(_z1_block(), "docs/robots.md (Z1 block)", "exec"), namespace)
    finally:
        os.chdir(here)
    return namespace


def test_the_z1_block_runs_and_tracks(z1_page: dict[str, Any]) -> None:
    rec, ex = z1_page["z1_rec"], z1_page["z1_ex"]
    assert rec.q.shape == (1001, 6) and np.all(np.isfinite(rec.q))
    assert z1_page["z1"].rank == 54  # the number the page prints
    # On the plant's own parameters the computed-torque loop tracks to a few mrad (0.9 to
    # 1.1 mrad measured; the excitation's optimiser does not end on the same trajectory
    # every run). The nominal controller below loses the loop within 0.05 s.
    q_d = ex.trajectory.evaluate(rec.t)[0]
    assert np.abs(rec.q - q_d).max() < 5e-3


def test_the_default_is_the_plants_own_parameters(z1_page: dict[str, Any]) -> None:
    z1, plant, ex, rec = (z1_page[k] for k in ("z1", "z1_plant", "z1_ex", "z1_rec"))
    explicit = simulate_robot(plant, t_end=1.0, sample_period=1e-3, substeps=1,
                              q0=ex.trajectory.evaluate(0.0)[0],
                              controller=ComputedTorque(z1, ex.trajectory, kp=400.0, kd=40.0,
                                                        theta=plant.theta_full()))
    # The same law on the same parameters, through the base parameters and back.
    np.testing.assert_allclose(explicit.q, rec.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(explicit.tau, rec.tau, rtol=1e-10, atol=1e-10)


def test_a_mismatch_that_loses_the_loop_is_named(z1_page: dict[str, Any]) -> None:
    z1, plant, ex = (z1_page[k] for k in ("z1", "z1_plant", "z1_ex"))
    nominal = ComputedTorque(z1, ex.trajectory, kp=400.0, kd=40.0,
                             theta=z1.theta_full_nominal)
    with pytest.raises(DataError) as caught:
        simulate_robot(plant, t_end=1.0, sample_period=1e-3, substeps=1,
                       q0=ex.trajectory.evaluate(0.0)[0], controller=nominal)
    text = str(caught.value)
    assert re.match(r"the simulation diverged before t = 0\.0[1-5]\d* s; controller "
                    r"'fixed' runs on parameters that differ from the plant's: fv1 1 "
                    r"\(plant 0\.5\), ", text), text
    assert "and 12 more" in text  # 6 viscous + 6 Coulomb + 6 offsets differ
    assert "leave theta out, or theta=plant.theta_full()" in text
