"""From a data file to a model's record (``hopfield_id.data.assemble``), issue 11 items 1-3."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hopfield_id import RecursiveLeastSquares, model_from_toml_text
from hopfield_id.data.assemble import DerivativeSettings, record_from_file
from hopfield_id.errors import DataError, SettingError
from hopfield_id.signals import Step, Sum
from hopfield_id.simulation import simulate_plant

# A DC motor: L di/dt = V - R i - Ke w,  J dw/dt = Kt i - b w, with R/L, Ke/L, 1/L unknown.
MOTOR = """
name = "dc_motor"
states = ["i", "w"]
inputs = ["V"]
[constants]
kt_over_j = 20.0
b_over_j = 2.0
[parameters.r_over_l]
nominal = 8.0
lower = 1.0
upper = 20.0
[parameters.ke_over_l]
nominal = 4.0
lower = 0.5
upper = 10.0
[parameters.inv_l]
nominal = 8.0
lower = 1.0
upper = 20.0
[equations]
i = "-r_over_l*i - ke_over_l*w + inv_l*V"
w = "kt_over_j*i - b_over_j*w"
[estimation]
regressed = ["i"]
"""
TRUE = np.array([10.0, 5.0, 10.0])
TS = 1e-3


def motor_file(path: Path, *, time_scale: float = 1.0, with_derivative: bool = False) -> Path:
    model = model_from_toml_text(MOTOR)
    steps = Sum(tuple(Step(time=t0, before=0.0, after=a) for t0, a in
                      [(0.5, 6.0), (1.5, -9.0), (2.5, 5.0), (3.5, -4.0), (4.5, 3.0)]))
    plant = simulate_plant(model, theta=lambda t: np.broadcast_to(TRUE, (*np.shape(t), 3)),
                           inputs={"V": steps}, x0=[0.0, 0.0], t_end=6.0, sample_period=TS)
    cols = {"t": plant.t * time_scale, "i": plant.states[:, 0], "w": plant.states[:, 1],
            "V": plant.inputs[:, 0]}
    if with_derivative:
        cols["idot"] = plant.derivatives[:, 0]
    pd.DataFrame(cols).to_csv(path, index=False)
    return path


def final_estimate(record) -> np.ndarray:
    est = RecursiveLeastSquares(forgetting_factor=1.0, initial_covariance=1e6,
                                covariance_bound=None, theta0=[8.0, 4.0, 8.0])
    run = est.run(record.regression.A, record.regression.y, record.sample_period)
    return est.theta(run.final_state)


@pytest.mark.parametrize("method", ["butterworth", "savgol"])
def test_filtering_every_signal_removes_the_bias_of_a_filtered_derivative(
        tmp_path: Path, method: str) -> None:
    # Voltage steps: the filtered derivative of i disagrees with the raw V at every step
    # unless V (and i, w) go through the same filter.
    model = model_from_toml_text(MOTOR)
    data = motor_file(tmp_path / "motor.csv")
    consistent = final_estimate(record_from_file(
        model, data, derivatives=DerivativeSettings(method=method, cutoff_hz=50.0)))
    np.testing.assert_allclose(consistent, TRUE, rtol=0.01)  # measured: 0.8 %
    derivative_only = final_estimate(record_from_file(
        model, data, derivatives=DerivativeSettings(method=method, cutoff_hz=50.0,
                                                    filter_all=False)))
    if method == "butterworth":
        # The failure of issue 11 item 3 (-14 % there; -4.2 % on R/L with this record and
        # a 50 Hz cut-off), four times the 1 % the consistent filtering achieves.
        assert abs(derivative_only[0] / TRUE[0] - 1) > 0.03


def test_two_signals_reading_one_column_are_refused(tmp_path: Path) -> None:
    model = model_from_toml_text(MOTOR)
    data = motor_file(tmp_path / "motor.csv")
    with pytest.raises(SettingError, match="all read file column 'w'"):
        record_from_file(model, data, channels={"i": "w"})


def test_time_in_milliseconds(tmp_path: Path) -> None:
    model = model_from_toml_text(MOTOR)
    data = motor_file(tmp_path / "ms.csv", time_scale=1000.0, with_derivative=True)
    # Read as seconds, the measured derivative contradicts the time column: refused with
    # the unit it looks like.
    with pytest.raises(DataError, match="looks like it is in 'ms'"):
        record_from_file(model, data)
    record = record_from_file(model, data, time_unit="ms")
    assert record.sample_period == pytest.approx(TS, rel=1e-9)
    np.testing.assert_allclose(final_estimate(record), TRUE, rtol=1e-6)
    with pytest.raises(SettingError, match="time unit must be one of"):
        record_from_file(model, data, time_unit="fortnight")


def msd_file(path: Path, *, time_scale: float = 1.0, qdot_scale: float = 1.0) -> Path:
    """A 30 dB record of the example mass-spring-damper, as ``measure`` writes it: noise
    dominates the one-sample difference of ``q`` (its RMS is ~10x that of ``qdot``)."""
    from hopfield_id import load_model, measure
    from hopfield_id.signals import Multisine, PiecewiseConstant

    model = load_model(Path(__file__).parents[1] / "examples" / "msd.toml")
    ts = 2.0**-10
    plant = simulate_plant(
        model, theta=PiecewiseConstant(times=(1.5,), values=((5.0, 0.8, 1.5), (5.0, 0.8, 0.9))),
        inputs={"F": Multisine(frequencies=(0.2, 0.5, 1.1, 3.0), amplitudes=2.0)},
        x0=[0.0, 0.0], t_end=4000 * ts, sample_period=ts)
    rec = measure(plant, snr_db=30.0, seed=1)
    frame = pd.DataFrame(rec.signals, columns=rec.signal_names)
    frame.insert(0, "t", rec.t * time_scale)
    frame["qdot"] *= qdot_scale
    frame.to_csv(path, index=False)
    return path


def test_a_noisy_record_in_seconds_is_accepted(tmp_path: Path) -> None:
    # The old check compared RMS(np.gradient(q)/dt) with RMS(qdot): at 30 dB the noise made
    # the ratio ~10 and refused good data as "in 'min'". The least-squares scale is ~1.
    from hopfield_id import load_model

    model = load_model(Path(__file__).parents[1] / "examples" / "msd.toml")
    record = record_from_file(model, msd_file(tmp_path / "s.csv"))
    assert record.sample_period == pytest.approx(2.0**-10)


@pytest.mark.parametrize("scale,unit", [(1000.0, "ms"), (1 / 60, "min")])
def test_a_noisy_record_in_another_unit_is_still_caught(
        tmp_path: Path, scale: float, unit: str) -> None:
    from hopfield_id import load_model

    model = load_model(Path(__file__).parents[1] / "examples" / "msd.toml")
    data = msd_file(tmp_path / f"{unit}.csv", time_scale=scale)
    with pytest.raises(DataError, match=f"looks like it is in '{unit}', not 's'; "
                                        f"pass time_unit='{unit}'"):
        record_from_file(model, data)
    record_from_file(model, data, time_unit=unit)


@pytest.mark.parametrize("time_scale,qdot_scale,unit,expected", [
    # Seconds read as minutes: the advice is the other unit, never the one given.
    (1.0, 1.0, "min", "looks like it is in 's', not 'min'; pass time_unit='s'"),
    (1.0, 1.0, "ms", "looks like it is in 's', not 'ms'; pass time_unit='s'"),
    # A derivative column in other units (x 20) matches no time unit: no unit proposed.
    (1.0, 20.0, "s", "are 0.05 times those of column 'qdot'.*no time unit explains"),
    (1000.0, 20.0, "ms", "no time unit explains a factor 0.05: check that the two columns"),
])
def test_the_advice_never_proposes_the_unit_in_use(
        tmp_path: Path, time_scale: float, qdot_scale: float, unit: str, expected: str) -> None:
    from hopfield_id import load_model
    from hopfield_id.data.assemble import TIME_UNITS

    model = load_model(Path(__file__).parents[1] / "examples" / "msd.toml")
    data = msd_file(tmp_path / "x.csv", time_scale=time_scale, qdot_scale=qdot_scale)
    with pytest.raises(DataError, match=expected) as caught:
        record_from_file(model, data, time_unit=unit)
    assert f"time_unit={unit!r}" not in str(caught.value)
    assert not any(f"in {u!r}, not {u!r}" in str(caught.value) for u in TIME_UNITS)
