"""``example panda --closed-loop`` (issue 15 item 5): certainty-equivalence computed torque
on the Panda with the current online estimate, with and without the inertia guard. Short
horizons (2 s, the grasp at 1 s) for the properties; one CLI run of the ``--quick`` setup cut
to 7 s (the grasp at 5 s, as in ``--quick``: every loss happens within 0.5 s of it) for the
outputs and the comparison."""

from __future__ import annotations

import importlib.metadata
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")
try:  # the example-robot-data wheel has URDF files but no importable module
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:
    pytest.skip("example-robot-data is not installed", allow_module_level=True)

from hopfield_id.cli import main
from hopfield_id.errors import SettingError
from hopfield_id.studies import robot_closed_loop
from hopfield_id.studies.robot_closed_loop import (
    CONTROLLERS,
    CertaintyEquivalence,
    PandaClosedLoop,
    inertia_passes,
    inertia_regressor,
    loop_metrics,
    run_loop,
    run_panda_closed_loop,
)


def short(sample_period: float = 2e-3, substeps: int = 2) -> PandaClosedLoop:
    """The quick setup cut to 2 s with the grasp at 1 s."""
    base = PandaClosedLoop().quick()
    return replace(base, substeps=substeps,
                   panda=replace(base.panda, t_end=2.0, payload_time=1.0,
                                 sample_period=sample_period))


def test_full_from_base_acts_as_the_base_vector() -> None:
    setup = short()
    model = setup.panda.model()
    rng = np.random.default_rng(0)
    tb = model.theta_nominal + rng.normal(size=model.n_parameters)
    q, qd, qdd = (a[0] for a in model.random_states(1, rng))
    full = model.full_from_base(tb)
    assert np.allclose(model.full_regressor(q, qd, qdd) @ full,
                       model.regressor(q, qd, qdd) @ tb, atol=1e-11)
    assert np.array_equal(model.to_base(full), tb)


def test_true_parameters_track_to_the_hold_error() -> None:
    """With the true parameters (switched at the grasp) the error is only the zero-order
    hold's (and the friction feed-forward's): small, and it shrinks with the sample
    period in proportion (measured ratios 1.96-2.01 per halving: first order, the hold),
    while more RK4 steps per sample change it by 1e-11 rad (the integration error is
    negligible)."""
    rms = []
    for ts in (2e-3, 1e-3, 5e-4):
        setup = short(ts)
        run = run_loop(setup, "fixed_true")
        m = loop_metrics(run, setup.panda.model(), setup)
        assert m["stable"] and m["status"] == "completed"
        assert m["inertia_ratio_min"] == pytest.approx(1.0, abs=1e-9)
        rms.append(max(m["tracking_rms_before"], m["tracking_rms_after"]))
    assert rms[0] < 1e-3  # rad; the nominal controller's is about 0.09 rad
    assert rms[1] < 0.7 * rms[0] and rms[2] < 0.7 * rms[1], rms
    finer = short(1e-3, substeps=4)
    m4 = loop_metrics(run_loop(finer, "fixed_true"), finer.panda.model(), finer)
    assert max(m4["tracking_rms_before"], m4["tracking_rms_after"]) == pytest.approx(
        rms[1], rel=1e-4)


def test_inertia_regressor_is_the_mass_matrix() -> None:
    """W(q) theta is Pinocchio's CRBA mass matrix for the URDF parameters; the guard passes
    them, rejects a copy with one diagonal inertia flipped negative, and refuses a margin
    outside [0, 1)."""
    import pinocchio as pin

    setup = short()
    model = setup.panda.model()
    rng = np.random.default_rng(1)
    q = model.random_states(1, rng)[0][0]
    pm = model.pinocchio_model
    M = pin.crba(pm, pm.createData(), model.pin_configuration(q))
    M = np.triu(M) + np.triu(M, 1).T
    W = inertia_regressor(model, q)
    assert W.shape == (7, 7, model.n_parameters)
    assert np.allclose(W @ model.theta_nominal, M, atol=1e-10)
    p = setup.panda
    ce = CertaintyEquivalence(model, p.excitation().trajectory, kp=p.kp, kd=p.kd,
                              estimator=_rls(model),
                              sample_period=p.sample_period, torque_scale=np.ones(7),
                              noise_std=np.zeros(7), seed=0, samples=10, error_bound=0.5)
    assert ce.margin == robot_closed_loop.INERTIA_MARGIN == 0.1
    assert ce.passes(W, model.theta_nominal)
    # M_77 = Izz7 + ... : an estimate whose joint-7 inertia is the URDF's minus 2 M_77
    j = model.parameter_names.index(next(n for n in model.parameter_names
                                         if n.startswith("Izz7")))
    bad = model.theta_nominal.copy()
    bad[j] -= 2 * M[6, 6] / W[6, 6, j]
    assert np.linalg.eigvalsh(W @ bad)[0] < 0 and not ce.passes(W, bad)
    for margin in (-0.1, 1.0):
        with pytest.raises(SettingError, match="inertia_margin"):
            CertaintyEquivalence(model, p.excitation().trajectory, kp=p.kp, kd=p.kd,
                                 estimator=_rls(model), sample_period=p.sample_period,
                                 torque_scale=np.ones(7), noise_std=np.zeros(7), seed=0,
                                 samples=10, error_bound=0.5, inertia_margin=margin)


def _rls(model: object) -> object:
    from hopfield_id.estimators import RecursiveLeastSquares

    return RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=1.0,
                                 covariance_bound=None, theta0=model.theta_nominal)  # type: ignore[attr-defined]


def test_bounded_estimates_stay_in_the_box_in_the_loop() -> None:
    """The recommended estimator and the Hopfield network never leave the box in the loop
    (guarded and not); the guarded controller never uses an estimate that fails its test
    (every parameter set it used passes at the sample's q). On this 2 s setup (warm start
    from 1 s of data) the guarded Hopfield run rejects estimates from the first sample on
    and is lost after 0.08-0.16 s (measured; when exactly depends on the last bits of the
    simulation); its samples are checked all the same."""
    setup = short()
    result = run_panda_closed_loop(setup=setup, controllers=(
        "ce_recommended", "ce_hopfield", "ce_hopfield_unguarded"))
    model = result.model
    box = model.box
    for name in ("ce_recommended", "ce_hopfield", "ce_hopfield_unguarded"):
        run = result.runs[name]
        assert run.t.size > 20
        assert np.all(run.estimate >= box.lower) and np.all(run.estimate <= box.upper)
        assert result.metrics[name]["outside_box_fraction"] == 0.0
    run = result.runs["ce_hopfield"]
    assert run.guard["held"] + run.guard["fallback"] > 0
    for k in range(0, run.t.size, 5):
        assert inertia_passes(inertia_regressor(model, run.q[k]), run.theta[k],
                              model.theta_nominal, setup.inertia_margin)
    assert np.array_equal(result.runs["ce_hopfield_unguarded"].theta,
                          result.runs["ce_hopfield_unguarded"].estimate)
    # the rows: the midpoint residual is far below the 1 % noise
    assert result.summary["row_residual"]["midpoint_row_rms_max"] < 1e-3
    frame = run.to_dataframe()
    assert {"t", "q_ref.1", "qd_ref.7", "error.q.3", "error.qd.5", "tau.7",
            "payload_mass_estimate"} <= set(frame.columns)
    assert len(frame) == run.t.size


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """``hopfield-id example panda --closed-loop --quick`` once, its setup cut to 7 s (the
    grasp at 5 s as in ``--quick``; the identification run is cut with it)."""
    out = tmp_path_factory.mktemp("panda_cl")
    quick = PandaClosedLoop.quick

    def cut(self: PandaClosedLoop) -> PandaClosedLoop:
        base = quick(self)
        # 2 RK4 steps per sample: at 500 Hz with 4 the cold recommended run meets the
        # simulator's stick-slip limit at the grasp (measured; with 2 every run is simulated)
        return replace(base, substeps=2, panda=replace(base.panda, t_end=7.0))

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(PandaClosedLoop, "quick", cut)
        assert main(["example", "panda", "--closed-loop", "--quick", "--out", str(out),
                     "--no-progress"]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_cli_quick_writes_the_outputs(quick_run: tuple[Path, dict]) -> None:
    out, summary = quick_run
    for name in ("metrics.json", "report.md", "tracking_error.png", "payload_mass.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert list(summary["metrics"]) == list(CONTROLLERS)
    assert summary["setup"]["panda"]["t_end"] == 7.0
    report = (out / "report.md").read_text()
    assert "## Measured claims" in report and "fixed_nominal" in report
    assert "## Does a row mix the two plants?" in report and "inertia guard" in report


def test_comparison_is_what_was_measured(quick_run: tuple[Path, dict]) -> None:
    """What the run shows (measured, not assumed; the same holds in the full run of
    docs/robots.md). Tolerances: the after-grasp RMS ratios measured are 0.01-0.37 of the
    fixed nominal controller's (asserted < 0.5), the warm recommended estimator's payload
    mass 4.1-4.3 % off (asserted 5 %, the open-loop target), no cost of the guard on the warm
    recommended run (0.78x). If that changes, the docs' claims must change with it."""
    _, s = quick_run
    m = s["metrics"]
    tc = s["setup"]["panda"]["payload_time"]
    ts = s["setup"]["panda"]["sample_period"]
    nominal = m["fixed_nominal"]["tracking_rms_after"]
    assert m["fixed_nominal"]["stable"] and m["fixed_true"]["stable"]
    assert m["fixed_true"]["tracking_rms_after"] < 0.01 * nominal
    assert m["ce_rls"]["tracking_rms_before"] < 2 * m["fixed_true"]["tracking_rms_before"]
    # the guard: a guarded controller never uses an indefinite M_hat (by construction),
    # every unguarded run that is lost used one
    for name in CONTROLLERS[2:]:
        guarded = not name.endswith("_unguarded")
        assert (m[name]["guard"] is not None) == guarded
        if guarded:
            assert m[name]["inertia_ratio_min"] > 0, name
        elif m[name]["status"] == "lost":
            assert m[name]["inertia_ratio_min"] < 0, name
    # completed, better than the fixed nominal controller after the grasp, in the box
    for name in ("ce_recommended", "ce_recommended_unguarded", "ce_recommended_cold",
                 "ce_hopfield"):
        assert m[name]["stable"], name
        assert m[name]["tracking_rms_after"] < 0.5 * nominal, name
        assert m[name]["outside_box_fraction"] == 0.0, name
    for name in ("ce_recommended", "ce_recommended_unguarded"):
        assert m[name]["payload_mass_error_end"] < 0.05, name
    # Cold, the recommended estimator restarts at the grasp from information it has held
    # for 5 s only: measured, its guarded run ends 32 % off the payload mass 2 s after the
    # grasp, and its unguarded run is lost 0.22 s after it with an indefinite M_hat
    # (minimum inertia ratio -0.03): the physically consistent estimator is the remedy.
    assert m["ce_recommended_cold"]["payload_mass_error_end"] < 0.5
    cold = m["ce_recommended_cold_unguarded"]
    assert cold["stable"] or cold["inertia_ratio_min"] < 0
    # the guard's price on the warm recommended run: none left (measured: the guarded
    # run's after-grasp RMS 0.78 x the unguarded one's; the estimate stays positive
    # definite through the restart at the grasp often enough)
    assert m["ce_recommended"]["tracking_rms_after"] < 1.5 * m["ce_recommended_unguarded"][
        "tracking_rms_after"]
    # lost after the grasp within 0.6 s, with the guard or without: RLS, and the Hopfield
    # network without the guard; the cold Hopfield network without it before the grasp
    for name in ("ce_rls", "ce_rls_unguarded", "ce_rls_cold", "ce_rls_cold_unguarded",
                 "ce_hopfield_unguarded"):
        assert m[name]["status"] == "lost", name
        assert tc < ts * (m[name]["samples"] - 1) < tc + 0.6, name
    assert m["ce_hopfield_cold_unguarded"]["status"] == "lost"
    assert ts * (m["ce_hopfield_cold_unguarded"]["samples"] - 1) < tc
    # no row mixes the two plants: near the grasp every row fits its interval's truth
    # to far below the noise
    for name, g in s["grasp_rows"].items():
        if g is not None:
            assert g["near_grasp_above_noise"] == 0, name
            assert g["max_near_grasp"] < 0.1 * s["setup"]["panda"]["torque_noise"], name


def test_closed_loop_misuse_is_one_line(capsys: pytest.CaptureFixture[str],
                                       tmp_path: Path) -> None:
    assert main(["example", "emps", "--closed-loop", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "--closed-loop is an option of 'example panda'" in err


def test_consistent_estimator_keeps_the_loop_without_a_guard() -> None:
    """Every estimate of the physically consistent estimator is a realisable robot, so its
    mass matrix is positive definite along the whole run, grasp included, with no guard."""
    result = run_panda_closed_loop(setup=short(), controllers=(
        "ce_consistent_cold_unguarded",))
    m = result.metrics["ce_consistent_cold_unguarded"]
    assert m["status"] == "completed"
    assert m["guard"] is None
    assert m["inertia_ratio_min_estimate"] > 0
    assert m["inertia_eigenvalue_min"] == m["inertia_eigenvalue_min_estimate"] > 0
    table = result.to_pandas()
    assert table.loc["ce_consistent_cold_unguarded", "status"] == "completed"


def test_consistent_prior_weight_matches_the_setups_own_perturbation() -> None:
    """gamma = L P sigma^2 / (2 E[sum_b D_b]) with the expectation over the setup's own
    draws of its links (mass, centre of mass, inertia): the construction of the drawn
    links agrees with Pinocchio's, the weight scales as sigma^2, and bad spreads are
    refused."""
    pin = pytest.importorskip("pinocchio")
    from hopfield_id.estimators.consistent import pseudo_inertia

    panda = PandaClosedLoop().panda
    gamma = robot_closed_loop.consistent_prior_weight(panda)
    # The same draws (seed 0, in the same order) through Pinocchio's Inertia.
    rng = np.random.default_rng(0)
    k = robot_closed_loop.PRIOR_DRAWS
    total = 0.0
    for row in panda.model().link_parameters_nominal:
        body = pin.Inertia.FromDynamicParameters(np.array(row))
        m2 = body.mass * rng.uniform(1 - panda.mass_spread, 1 + panda.mass_spread, k)
        c2 = body.lever + rng.uniform(-panda.com_spread, panda.com_spread, (k, 3))
        s2 = rng.uniform(1 - panda.inertia_spread, 1 + panda.inertia_spread, k)
        pis = np.array([pin.Inertia(m2[d], c2[d], body.inertia * s2[d]).toDynamicParameters()
                        for d in range(0, k, 8)])
        M = np.linalg.inv(pseudo_inertia(row)) @ pseudo_inertia(pis)
        total += float(np.mean(-np.linalg.slogdet(M)[1] + np.trace(M, axis1=1, axis2=2) - 4))
    # every eighth draw: the same expectation to its Monte Carlo error (a few per cent)
    assert gamma == pytest.approx(35 * panda.torque_noise**2 / (2 * total), rel=0.1)
    assert gamma == pytest.approx(6.25e-5, rel=0.01)
    louder = replace(panda, torque_noise=0.02)
    assert robot_closed_loop.consistent_prior_weight(louder) == pytest.approx(4 * gamma,
                                                                             rel=1e-12)
    for bad in ({"mass_spread": 0.0, "inertia_spread": 0.0, "com_spread": 0.0},
                {"mass_spread": float("nan")}, {"com_spread": -0.01}):
        with pytest.raises(SettingError, match="mass_spread, com_spread and inertia_spread"):
            robot_closed_loop.consistent_prior_weight(replace(panda, **bad))

def test_an_announced_grasp_releases_the_last_link() -> None:
    """Told of the grasp, the consistent estimator forgets the last link (which the
    payload joins) and keeps the rest with no forgetting; not told, it forgets with a 1 s
    memory. Cold, 1 s before and after the grasp, measured: 3.3x the true-parameter
    controller's after-grasp tracking and 8 % payload error told, 52x and 39 % not."""
    ratios, errors = {}, {}
    for told in (True, False):
        result = run_panda_closed_loop(setup=replace(short(), announce_grasp=told),
                                       controllers=("fixed_true",
                                                    "ce_consistent_cold_unguarded"))
        m = result.metrics
        c = m["ce_consistent_cold_unguarded"]
        assert c["status"] == "completed" and c["inertia_eigenvalue_min"] > 0
        ratios[told] = c["tracking_rms_after"] / m["fixed_true"]["tracking_rms_after"]
        errors[told] = c["payload_mass_error_end"]
        design = result.summary["design"]["consistent"]
        assert design["announce_grasp"] is told
        assert design["memory_s"] == (None if told else robot_closed_loop.CONSISTENT_MEMORY)
    assert ratios[True] < 5 < 20 < ratios[False]
    assert errors[True] < 0.15 < 0.3 < errors[False]


@pytest.mark.slow
def test_the_full_warm_recommended_loop_starts_from_rest() -> None:
    """At 1 kHz the warm recommended controller's first step from rest is a cascade of more
    than 16 stick and slip changes over the seven joints (each joint's holding torque
    moves when another sticks or breaks away): the plant accepts 4 per joint with Coulomb
    friction (a budget they share), and the run completes; a budget of 16 in all stops it
    at 1 ms."""
    result = run_panda_closed_loop(controllers=("ce_recommended",))
    assert result.metrics["ce_recommended"]["status"] == "completed"
