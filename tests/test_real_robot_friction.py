"""The authors' sigmoid friction as a second stage (``example panda-real --sigmoid-friction``):
the law and its box rule, a synthetic second stage with a known truth, and the real record."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from hopfield_id.errors import DataError, SettingError
from hopfield_id.studies import real_robot_friction as F

DATA = Path(__file__).resolve().parents[1] / "data" / "panda_gaz2019"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="the repository's Panda record")


def test_sigmoid_reference_values_and_limits() -> None:
    # 1/(1 + e^-1) - 1/2
    assert F.sigmoid_friction(0.1, (1.0, 10.0, 0.0)) == pytest.approx(0.2310585786300049,
                                                                       rel=1e-14)
    qd = np.linspace(-1.5, 1.5, 31)
    phi = np.array([0.6, 25.0, 0.01])
    assert F.sigmoid_friction(0.0, phi) == 0.0  # the offset is a separate term
    # the mirror (-phi1, -phi2, phi3) is the same law
    np.testing.assert_allclose(F.sigmoid_friction(qd, -phi * [1, 1, -1]),
                               F.sigmoid_friction(qd, phi), atol=1e-15)
    # steep: a Coulomb law of level phi1/2; flat: viscous of slope phi1 phi2 / 4
    np.testing.assert_allclose(F.sigmoid_friction([-1.0, 1.0], (0.6, 1000.0, 0.0)),
                               [-0.3, 0.3], rtol=1e-12)
    assert F.sigmoid_friction(1e-3, (0.8, 1.0, 0.0)) == pytest.approx(0.2e-3, rel=1e-6)


def test_sigmoid_jacobian_matches_finite_differences() -> None:
    qd = np.linspace(-1.0, 1.0, 41)
    phi = np.array([0.7, 20.0, 0.02])
    J = F._jacobian(qd, phi)
    h = 1e-6 * np.array([1.0, 10.0, 0.1])
    for i in range(3):
        e = np.zeros(3)
        e[i] = h[i]
        fd = (F.sigmoid_friction(qd, phi + e) - F.sigmoid_friction(qd, phi - e)) / (2 * h[i])
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-6, atol=1e-9)


def test_box_rule_reference_values() -> None:
    lower, upper, nominal = F.sigmoid_box(np.array([-1.0, 0.5, 3.0]), coulomb=-0.4)
    np.testing.assert_array_equal(lower, [0.0, 1.0, -0.1])
    np.testing.assert_array_equal(upper, [4.0, 100.0, 0.1])
    np.testing.assert_allclose(nominal, [0.8, 10.0, 0.0])  # 2 |Fc|
    # the nominal span stays within 2-98 % of the box
    assert F.sigmoid_box(np.array([0.0, 4.0]), coulomb=10.0)[2][0] == pytest.approx(3.92)
    assert F.sigmoid_box(np.array([0.0, 4.0]), coulomb=0.0)[2][0] == pytest.approx(0.08)
    with pytest.raises(DataError, match="tau"):
        F.sigmoid_box(np.full(5, 2.0), coulomb=0.1)


def _synthetic(sigma: float, seconds: float = 14.0) -> tuple[np.ndarray, ...]:
    """A record like one Panda joint's: 1 kHz, two sines of ±1.2 rad/s in all, a sigmoid
    of span 0.6 N m (Coulomb 0.3 N m), steepness 25 s/rad, shift 0.01 rad/s."""
    t = np.arange(int(seconds * 1000)) * 1e-3
    qd = 0.8 * np.sin(2 * np.pi * 0.7 * t) + 0.4 * np.sin(2 * np.pi * 2.3 * t + 1.0)
    truth = np.array([0.6, 25.0, 0.01])
    r = F.sigmoid_friction(qd, truth) + sigma * np.random.default_rng(0).standard_normal(t.size)
    return qd, r, np.full(t.size, 1e-3), truth


BOX = {"lower": np.array([0.0, 1.0, -0.1]), "upper": np.array([2.0, 100.0, 0.1]),
       "nominal": np.array([0.5, 10.0, 0.0])}


def test_batch_fit_recovers_a_noise_free_truth() -> None:
    qd, r, _, truth = _synthetic(0.0, seconds=3.0)
    phi = F.batch_sigmoid_fit(qd, r, BOX["lower"], BOX["upper"], BOX["nominal"])
    np.testing.assert_allclose(phi, truth, rtol=0, atol=1e-6)


def test_online_second_stage_recovers_the_friction_curve() -> None:
    """At the rules (β of the misadjustment rule, P0 = diag(d²)), 14 s, noise 0.01 N m:
    every online estimate's friction curve within 10 % (relative RMS over ±1 rad/s) of the
    truth's. Measured: order 1 5.5 %, re-expanded 7.8 %, exact 2.0 %, EKF 2.8 %; batch NLS
    0.04 %. The networks' memory along the dominant direction is about 2 samples (a
    misadjustment of 0.1 for 3 parameters), so their final estimates carry the last
    samples' noise."""
    qd, r, dt, truth = _synthetic(0.01)
    phi, seconds, info = F.fit_sigmoid_friction(qd, r, dt, measurement_noise=0.01**2, **BOX)
    assert set(phi) == {"batch_nls", *F.FRICTION_ESTIMATORS}
    assert set(seconds) == set(phi)
    assert 1.0 < info["memory_samples"] < 3.0
    grid = np.linspace(-1.0, 1.0, 401)
    ref = F.sigmoid_friction(grid, truth)

    def curve_error(p: np.ndarray) -> float:
        return float(np.sqrt(np.mean((F.sigmoid_friction(grid, p) - ref) ** 2)
                             / np.mean(ref**2)))

    assert curve_error(phi["batch_nls"]) < 2e-3
    for name in F.FRICTION_ESTIMATORS:
        assert curve_error(phi[name]) < 0.10, name
    for name in ("hopfield_order1", "hopfield_order1_moving", "hopfield_exact"):
        assert np.all(phi[name] >= BOX["lower"]) and np.all(phi[name] <= BOX["upper"])


def test_settings_are_checked() -> None:
    qd, r, dt, _ = _synthetic(0.0, seconds=0.1)
    with pytest.raises(SettingError, match="estimators"):
        F.fit_sigmoid_friction(qd, r, dt, measurement_noise=1e-4, estimators=("rls",), **BOX)
    with pytest.raises(SettingError, match="beta_scale"):
        F.fit_sigmoid_friction(qd, r, dt, measurement_noise=1e-4, beta_scale=0.0, **BOX)
    with pytest.raises(DataError, match="qd, r and dt"):
        F.fit_sigmoid_friction(qd, r[:-1], dt, measurement_noise=1e-4, **BOX)
    with pytest.raises(SettingError, match="joints"):
        F.run_panda_sigmoid_friction(DATA, joints=(0,))


@needs_data
def test_real_record_joint7_short() -> None:
    """Joint 7 (friction dominates) with the fixed-expansion network only: stage 1 is
    example panda-real's batch LS (21.45 % there), the sigmoid's batch fit is below it and
    the network at the rule's β above it (reference values of the full run)."""
    pytest.importorskip("pinocchio")
    t0 = time.perf_counter()
    res = F.run_panda_sigmoid_friction(DATA, joints=(7,), estimators=("hopfield_order1",))
    err = res.validation_error
    np.testing.assert_allclose(err["viscous_coulomb_offset"], [21.45], atol=0.01)
    np.testing.assert_allclose(err["batch_nls"], [19.72], atol=0.01)
    np.testing.assert_allclose(err["hopfield_order1"], [24.97], atol=0.05)
    frame = res.to_pandas()
    assert list(frame.index) == ["viscous_coulomb_offset", "batch_nls", "hopfield_order1"]
    assert frame.loc["batch_nls", "worst_ratio_to_stage1"] < 1.0
    assert res.phi_frame().shape == (2, 3)
    json.dumps(res.info)  # serialisable as summary.json holds it
    assert time.perf_counter() - t0 < 60


@pytest.mark.slow
@needs_data
def test_cli_sigmoid_friction_writes_its_table(tmp_path: Path) -> None:
    pytest.importorskip("pinocchio")
    from hopfield_id.cli import main

    out = tmp_path / "out"
    assert main(["example", "panda-real", "--sigmoid-friction", "--out", str(out),
                 "--data", str(DATA)]) == 0
    table = (out / "sigmoid_friction.csv").read_text().splitlines()
    assert table[0].startswith("row,j1,j2,j3,j4,j5,j6,j7")
    assert len(table) == 3 + len(F.FRICTION_ESTIMATORS)  # header, stage 1, batch NLS
    assert "## The authors' sigmoid friction" in (out / "report.md").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sigmoid_friction"]["joints"] == [1, 2, 3, 4, 5, 6, 7]
