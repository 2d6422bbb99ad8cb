r"""A simulated robot run and its measured record.

[`RobotRecord`][hopfield_id.simulation.robot_record.RobotRecord] holds what
[`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot]
sampled (exact signals, their measurement through
[`MeasurementNoise`][hopfield_id.simulation.measure.MeasurementNoise], stuck joints, the truth);
[`robot_record`][hopfield_id.simulation.robot_record.robot_record] turns it into the
[`Record`][hopfield_id.data.Record] every
estimator replays. Imports without Pinocchio.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..data.record import Record
from ..data.robot_files import torque_scale_of, weighted
from ..errors import DataError, SettingError
from .measure import MeasurementNoise

__all__ = ["RobotRecord", "robot_record"]


@dataclass(frozen=True)
class RobotRecord:
    """A simulated run sampled at a fixed period.

    Attributes
    ----------
    t : ndarray (S,)
    q, qd, qdd, tau : ndarray (S, N)
        Exact positions, velocities, accelerations (from the dynamics at the sample, not
        differentiated) and applied torques.
    q_measured, tau_measured : ndarray (S, N)
        With the measurement noise and quantisation (equal to ``q``, ``tau`` without noise).
    stuck : ndarray (S, N) of bool
        Joints with Coulomb friction at exactly zero velocity at the sample (held by
        stiction, or starting from rest): their friction torque is not
        $F_c\\,\\mathrm{sign}(\\dot q) = 0$, so the sample's torque is not
        $Y\\theta$. Every other sample satisfies it exactly.
    theta_full : ndarray (S, n_full)
        The plant's full parameters at each sample (the payload from its time on).
    signal_names : tuple of str
        Column names of [`signals`][hopfield_id.simulation.robot_record.RobotRecord.signals] (the
        model's ``signals``).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    q_measured: np.ndarray
    tau_measured: np.ndarray
    stuck: np.ndarray
    theta_full: np.ndarray
    signal_names: tuple[str, ...]

    @property
    def consistent(self) -> np.ndarray:
        """Rows (S,) where no joint is flagged stuck: there $\tau_k = Y_k\theta$
        holds exactly (before measurement noise), the samples to regress on."""
        return ~self.stuck.any(axis=1)

    def with_noise(self, noise: MeasurementNoise | None) -> RobotRecord:
        """The same run measured through ``noise`` instead (None: noise free). The exact
        signals are not changed, so one simulation serves several noise levels; the result
        equals simulating again with ``noise=noise``."""
        if noise is not None and not isinstance(noise, MeasurementNoise):
            raise SettingError(f"noise must be a MeasurementNoise or None, got {noise!r}")
        q_m, tau_m = (self.q, self.tau) if noise is None else noise.apply(self.q, self.tau)
        return dataclasses.replace(self, q_measured=q_m, tau_measured=tau_m)

    def signals(self, *, measured: bool = True) -> np.ndarray:
        """Sample matrix (S, 4N) for ``model.linear_regression().samples``: positions,
        velocities, accelerations, torques (measured ones when ``measured``)."""
        q = self.q_measured if measured else self.q
        tau = self.tau_measured if measured else self.tau
        return np.concatenate((q, self.qd, self.qdd, tau), axis=1)

    def to_dataframe(self, *, measured: bool = True) -> pd.DataFrame:
        """Time and signals as a table."""
        df = pd.DataFrame(self.signals(measured=measured), columns=list(self.signal_names))
        df.insert(0, "t", self.t)
        return df


def robot_record(run: RobotRecord, model: Any, *, measured: bool = True,
                 torque_scale: Any = None) -> Record:
    r"""The measured record of a simulated robot run, for [`replay`][hopfield_id.simulation.replay].

    Parameters
    ----------
    run : RobotRecord
        From [`simulate_robot`][hopfield_id.simulation.robot_plant.simulate_robot] (or
        ``run.with_noise(...)``).
    model : RobotModel
        The model the run was simulated with (its signals must be the run's).
    measured : bool
        Use the measured (noisy, quantised) positions and torques (default), or the exact
        ones.
    torque_scale : None, "rms" or array_like (N,)
        Divide joint $j$'s equation by $s_j$:
        $\tau_j/s_j = (Y_j/s_j)\,\theta$. ``"rms"`` takes each joint's RMS measured
        torque over the record. The estimate is unchanged for exact data; with noise of a
        standard deviation proportional to $s_j$ (e.g. "1 % of each joint's RMS
        torque") it is the weighting of the best linear unbiased estimate, and gradient-type
        estimators then see every joint at the same scale instead of the shoulder's torques
        dwarfing the wrist's. Prediction errors are then in units of $s_j$.

    Returns
    -------
    Record
        ``signals`` in the model's order, ``regression`` with the rows of stuck joints set to
        zero (a stuck joint's friction is the stiction force, so its equation does not
        hold; the other joints' of the sample do), ``theta`` the true base parameters at
        every sample, ``info`` with ``zero_weighted_rows``, ``stuck_samples`` and ``torque_scale``.

    Raises
    ------
    SettingError
        ``run`` belongs to another model, or a bad ``torque_scale``.
    """
    if tuple(run.signal_names) != tuple(model.signals):
        raise SettingError(
            f"run was simulated with signals {', '.join(run.signal_names[:3])}, ...; the model "
            f"{model.name!r} has {', '.join(model.signals[:3])}, ...: use the model of the "
            "RobotPlant that produced it")
    if run.t.size < 2:
        raise DataError("a robot record needs at least two samples (the sample period is "
                        "their spacing)")
    Z = run.signals(measured=measured)
    tau = run.tau_measured if measured else run.tau
    scale = torque_scale_of(torque_scale, tau, model.n_joints)
    samples = model.linear_regression().samples(Z)
    # A stuck joint's equation does not hold (its friction is the stiction force); the other
    # joints' equations of the same sample do. Zero rows carry no information.
    stuck = np.asarray(run.stuck, dtype=bool)
    samples.A[stuck] = 0.0
    samples.y[stuck] = 0.0
    samples = weighted(samples, scale)
    info: dict[str, Any] = {
        "source": "simulate_robot",
        "measured": measured,
        "zero_weighted_rows": int(stuck.sum()),
        "stuck_samples": int(stuck.any(axis=1).sum()),
        "torque_scale": None if scale is None else scale.tolist(),
    }
    return Record(model=model, t=np.array(run.t), signals=Z,
                  sample_period=float(run.t[1] - run.t[0]), regression=samples,
                  theta=model.to_base(run.theta_full), info=info)
