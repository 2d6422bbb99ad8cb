"""Names, not numbers (issue 16, part 4): every table and figure of the pipeline names
parameters and signals; nothing falls back to ``theta_1``, ``y_1`` or ``e_1``."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id import (
    Hopfield,
    Multisine,
    PiecewiseConstant,
    RecursiveLeastSquares,
    cosimulate,
)
from hopfield_id.cli import main
from hopfield_id.model.modelfile import load_model_file
from hopfield_id.signals import PRBS

ROOT = Path(__file__).resolve().parents[1]
#: The positional fallbacks a table must not show (``theta_1``, ``theta[0]``, ``y_1``, ...).
NUMBERED = re.compile(r"(^|\.)(theta|y|e|prediction_error)(_\d+|\[\d+\]|\.\d+)($|\.)")
MSD = ("k", "c", "b")


def _assert_named(columns: list[str], required: set[str]) -> None:
    bad = [c for c in columns if NUMBERED.search(c)]
    assert not bad, f"numbered columns: {bad}"
    assert required <= set(columns), sorted(required - set(columns))


def _msd():
    return load_model_file(ROOT / "examples" / "msd.toml").model


def test_python_results_are_named() -> None:
    model = _msd()
    th0 = model.theta_nominal
    ests = {"hopfield": Hopfield(beta=1.0, lower=model.box.lower, upper=model.box.upper,
                                 theta0=th0),
            "rls": RecursiveLeastSquares(forgetting_factor=0.999, initial_covariance=1e3,
                                         covariance_bound=1e5, theta0=th0)}
    res = cosimulate(model, ests, theta=PiecewiseConstant((), ((5.0, 0.8, 1.5),)),
                     inputs={"F": Multisine((0.2, 0.5, 1.1), 2.0)}, x0=[0.0, 0.0],
                     t_end=2.0, sample_period=1e-3)
    for table in (res.to_dataframe(), res.to_pandas()):
        _assert_named(list(table.columns),
                      {"t", "q", "qdot", "F", "qddot", "true.k", "hopfield.c",
                       "rls.b", "rls.prediction_error.qddot"})
    # a run knows its names once the pipeline has attached them
    run = res.estimates["rls"].with_names(model.parameter_names, ("qddot",))
    _assert_named(list(run.to_dataframe(res.t).columns),
                  {"t", *MSD, "prediction_error.qddot"})
    assert list(run.to_pandas().columns) == [*MSD, "prediction_error.qddot"]
    np.testing.assert_array_equal(run.estimation_error, -run.prediction_error)


def test_compare_outputs_are_named_and_metrics_md_fits_100_columns(tmp_path: Path) -> None:
    # A scenario file (the msd model, a PRBS input) through compare: timeseries, metrics,
    # figures and summary.json name k, c and b.
    shutil.copy(ROOT / "examples" / "msd.toml", tmp_path / "msd.toml")
    (tmp_path / "prbs.toml").write_text(
        '[scenario]\nmodel = "msd.toml"\nx0 = [0.0, 0.0]\nt_end = 6.0\nsample_period = 0.002\n'
        'inputs.F = { type = "prbs", order = 7, clock_period = 0.05, amplitude = 2.0, '
        'periods = 1 }\n'
        'theta = { type = "piecewise_constant", times = [3.0], '
        'values = [[5.0, 0.8, 1.5], [5.0, 0.8, 0.9]] }\n')
    out = tmp_path / "out"
    assert main(["compare", str(tmp_path / "prbs.toml"), "--estimators",
                 "hopfield,rls,kf,nlms,cls", "--no-progress", "--out", str(out)]) == 0
    _assert_named(list(pd.read_csv(out / "timeseries.csv").columns),
                  {"t", "F", "true.k", "rls.c", "kalman.prediction_error.qddot"})
    _assert_named(list(pd.read_csv(out / "metrics.csv").columns),
                  {"rms_seg0_k", "rms_seg1_b"})
    assert {f"theta_{p}.png" for p in MSD} <= {p.name for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["identifiability"]["record"]["excitation"]) == set(MSD)
    assert set(summary["identifiability"]["estimators"]["rls"]["std"]) == set(MSD)
    md = (out / "metrics.md").read_text()
    assert max(len(line) for line in md.splitlines()) <= 100
    assert "| estimator" in md and "rms_seg1_b" in md and "## Identifiability" in md


def test_estimate_and_example_tables_are_named(tmp_path: Path) -> None:
    # q along a chosen path, F a PRBS: qddot = -k q - c qdot + b F defines the record.
    t = np.arange(3000) * 1e-3
    F = PRBS(order=6, clock_period=0.05)(t)
    q = np.sin(2 * t)
    qd = 2 * np.cos(2 * t)
    pd.DataFrame({"t": t, "q": q, "qdot": qd, "F": F,
                  "qddot": -5 * q - 0.8 * qd + 1.5 * F}).to_csv(tmp_path / "rec.csv",
                                                                 index=False)
    assert main(["estimate", str(ROOT / "examples" / "msd.toml"), str(tmp_path / "rec.csv"),
                 "--method", "rls", "--forgetting-factor", "1", "--no-progress",
                 "--out", str(tmp_path / "est")]) == 0
    _assert_named(list(pd.read_csv(tmp_path / "est" / "estimates.csv").columns),
                  {"t", *MSD, "predicted.qddot", "prediction_error.qddot"})
    s = json.loads((tmp_path / "est" / "summary.json").read_text())
    assert s["final"]["b"] == pytest.approx(1.5, rel=1e-6)
    assert set(s["identifiability"]["estimators"]["rls"]["saturation_fraction"]) == set(MSD)
    assert main(["example", "emps", "--quick", "--no-progress", "--out",
                 str(tmp_path / "emps")]) == 0
    _assert_named(list(pd.read_csv(tmp_path / "emps" / "estimates.csv").columns),
                  {"t", "hopfield.M", "rls.Fv", "rls.prediction_error.force"})
