r"""``hopfield-id example panda-real``: the measured Franka Panda of Gaz et al. (2019), online.

The record (positions, velocities and torques of the 7 joints, 20 544 rows over 21 s at
about 1 kHz with jitter) is read with
[`read_joint_text_log`][hopfield_id.data.joint_logs.read_joint_text_log]
from a folder the user gives (the files are GPL-3.0 and not part of the installed
package; the repository keeps a copy under ``data/panda_gaz2019/`` with their license).

**Model.** example-robot-data's ``panda.urdf`` without the hand (``without=("panda_hand",)``:
the logged torques fit the bare arm; the URDF's hand would add 0.76 kg to link 7), joints
1–7, viscous, Coulomb and offset friction per joint, the box of
[`RobotModel`][hopfield_id.robots.RobotModel] with ``margin`` 0.5 around the URDF's base
parameters, friction bounded by the authors' bounds (``bounds_gM_friction.csv``: Coulomb
and viscous in [0, 100], offset in [−100, 100]).

**Signals.** $\ddot q$ from the logged velocity
([`accelerations`][hopfield_id.data.joint_logs.JointLog.accelerations]: uniform 1 ms grid, 4th-order
zero-phase Butterworth at 10 Hz, central difference). Every row is used, stale repeats
included (they repeat an equation and change no estimate materially); the first 70 % of
the rows identify, the last 30 % validate. Joint $j$'s equation is divided by
$s_j$, its RMS torque over the identification rows, for every estimator.

**Estimators** (each fed the same rows, in time order, with the record's own time steps):

* ``recommended`` -- [`recommended_estimator`][hopfield_id.estimators.recommended_estimator] on the
  base
  parameters, its defaults;
* ``consistent`` --
  [`PhysicallyConsistentLS`][hopfield_id.estimators.consistent.PhysicallyConsistentLS] on the
  full link parameters and friction, prior the URDF's links with weight
  $\gamma = 10^{-4}\,\overline{\|y\|^2}$ (a ten-thousandth of one sample of the
  scaled torques; `PRIOR_FRACTION`), solved every 10 samples;
* ``rls`` -- recursive least squares without forgetting (a stationary record),
  $P_0 = \mathrm{diag}(d^2)/\sigma^2$ with $\sigma = 0.05$ (the scaled torque
  error the batch fit leaves);
* ``hopfield`` -- the paper's network on the base parameters, $\beta$ from a
  misadjustment of 0.1 (the rule of ``example panda``);
* ``batch_ls`` -- unconstrained least squares of the same rows: the floor of an online
  estimator; ``batch_box_ls`` -- the same in the box (`scipy.optimize.lsq_linear`),
  the optimum ``recommended`` converges to.

The online estimators on base parameters start at the URDF's base parameters clipped to
1 % of the box width inside each bound (`START_EDGE`).

Reference rows: ``urdf_nominal`` (the URDF's links, no friction), and ``published`` -- the
authors' identified model, evaluated by an independent check on the same split (the
values of `PUBLISHED_VALIDATION_ERROR`, quoted as constants: the model's code is
GPL-3.0 and is not ported).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..data.joint_logs import JointLog, read_joint_text_log
from ..errors import DataError
from ..estimators import Hopfield, RecursiveLeastSquares, recommended_estimator
from ..estimators.consistent import PhysicallyConsistentLS

__all__ = [
    "DH_PANDA",
    "PRIOR_FRACTION",
    "PUBLISHED_VALIDATION_ERROR",
    "RealRobotResult",
    "panda_arm_model",
    "read_author_bounds",
    "run_panda_real",
]

#: Relative RMS validation torque error [%] per joint of the authors' published model on the
#: last 30 % of the rows (q̈ as here), from an independent check (Gaz et al., RA-L 2019).
PUBLISHED_VALIDATION_ERROR = np.array([14.43, 3.66, 4.39, 2.93, 13.73, 11.32, 23.35])

#: The consistent estimator's prior weight as a fraction of the mean squared scaled torque
#: vector of one sample.
PRIOR_FRACTION = 1e-4

#: Modified-DH table of the Panda (Craig convention, ``Load_Franka_DH.m``): d, a, alpha per
#: joint 1–7 and the flange.
DH_PANDA = {
    "d": (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107),
    "a": (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0),
    "alpha": (0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2,
              math.pi / 2, 0.0),
}

JOINTS = tuple(f"panda_joint{j}" for j in range(1, 8))
IDENTIFY_FRACTION = 0.7
CUTOFF_HZ = 10.0
RLS_SIGMA = 0.05
MISADJUSTMENT = 0.1
SOLVE_EVERY = 10
#: Online estimators start at the URDF's base parameters clipped to this fraction of the
#: box width inside each bound: the authors' friction box is [0, 100] N m, and a start in
#: its middle (the rule of ``example panda``) predicts friction torques of 25-75 N m.
START_EDGE = 0.01
#: Largest bounds file read [bytes] (the authors' has about 1 kB).
MAX_BOUNDS_BYTES = 1 << 20
#: Fewest rows of a record: the delay check compares the runs after their first 1000
#: identification rows, and the filter and the validation need rows of their own.
MIN_ROWS = 2000


def read_author_bounds(folder: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Friction bounds of ``bounds_gM_friction.csv`` (rows fc1–7, fv1–7, fo1–7) by kind."""
    path = Path(folder) / "bounds_gM_friction.csv"
    if not path.is_file():
        raise DataError(f"{str(path)!r} is missing: the authors' bounds file is part of the "
                        "record's folder")
    if path.stat().st_size > MAX_BOUNDS_BYTES:
        raise DataError(f"{str(path)!r} has {path.stat().st_size} bytes; the authors' bounds "
                        f"file has about 1 kB (at most {MAX_BOUNDS_BYTES} are read)")
    layout = ("rows 'name,lower,upper' (fc1-fc7, fv1-fv7, fo1-fo7 among them) after a header "
              "line, as in the record of Gaz et al. 2019")
    try:
        frame = pd.read_csv(path, header=0, dtype=str, keep_default_na=False)
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        detail = " ".join(str(exc).split())  # pandas' messages span lines
        raise DataError(f"{str(path)!r} is not a bounds table ({detail}); it needs {layout}"
                        ) from None
    if frame.shape[1] != 3:
        raise DataError(f"{str(path)!r} has {frame.shape[1]} column(s); it needs {layout}")
    table: dict[str, tuple[float, float]] = {}
    for k, (name, lo_text, hi_text) in enumerate(frame.itertuples(index=False), start=2):
        try:
            lo, hi = float(lo_text), float(hi_text)
        except ValueError:
            raise DataError(f"{str(path)!r} line {k}: bounds {lo_text!r}, {hi_text!r} are "
                            f"not numbers; it needs {layout}") from None
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            raise DataError(f"{str(path)!r} line {k}: bounds ({lo_text}, {hi_text}) of "
                            f"{name.strip()!r} do not enclose an interval; give lower < upper")
        table[str(name).strip()] = (lo, hi)
    out = {}
    for kind, prefix in (("coulomb", "fc"), ("viscous", "fv"), ("offset", "fo")):
        try:
            pairs = [table[f"{prefix}{j}"] for j in range(1, 8)]
        except KeyError as exc:
            raise DataError(f"{str(path)!r} has no row {exc.args[0]!r}") from None
        out[kind] = (np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
    return out


def panda_arm_model(friction_bounds: Any = None) -> Any:
    """example-robot-data's Panda without the hand, joints 1–7 (module docs)."""
    from ..robots import RobotModel, example_robot_urdf

    return RobotModel.from_urdf(example_robot_urdf("panda"), margin=0.5, joints=JOINTS,
                                without=("panda_hand",), friction_bounds=friction_bounds,
                                name="panda_arm")


def dh_frame_deviation(model: Any, count: int = 50, seed: int = 0) -> float:
    """Largest deviation [m or rad-equivalent] between the URDF's link frames 1–8 and the
    modified-DH frames of `DH_PANDA` over ``count`` random configurations."""
    from ..robots._pinocchio import require_pinocchio

    pin = require_pinocchio()
    pm = model.pinocchio_model
    data = pm.createData()
    rng = np.random.default_rng(seed)
    frames = [pm.getFrameId(f"panda_link{i}") for i in range(1, 9)]
    worst = 0.0
    for _ in range(count):
        q = rng.uniform(-2.5, 2.5, 7)
        pin.framesForwardKinematics(pm, data, model.pin_configuration(q))
        T = np.eye(4)
        for i in range(8):
            ca, sa = math.cos(DH_PANDA["alpha"][i]), math.sin(DH_PANDA["alpha"][i])
            qi = q[i] if i < 7 else 0.0
            cq, sq = math.cos(qi), math.sin(qi)
            step = np.array([[cq, -sq, 0, DH_PANDA["a"][i]],
                             [sq * ca, cq * ca, -sa, -sa * DH_PANDA["d"][i]],
                             [sq * sa, cq * sa, ca, ca * DH_PANDA["d"][i]],
                             [0, 0, 0, 1]])
            T = T @ step
            M = data.oMf[frames[i]].homogeneous
            worst = max(worst, float(np.max(np.abs(M - T))))
    return worst


def _relative_rms(pred: np.ndarray, tau: np.ndarray) -> np.ndarray:
    r"""Relative RMS error per joint [%]: $100\,\mathrm{RMS}(\hat\tau - \tau) /
    \mathrm{RMS}(\tau)$ over the rows."""
    return 100 * np.sqrt(np.mean((pred - tau) ** 2, axis=0) / np.mean(tau**2, axis=0))


def _identification_split(log: JointLog) -> tuple[int, np.ndarray, np.ndarray]:
    """The identification rows of ``log`` and what every fit on them shares.

    Returns
    -------
    n_id : int
        Identification rows, the first ``IDENTIFY_FRACTION`` of the record.
    scale : ndarray (n_joints,)
        Each joint's RMS torque over them: the equations are divided by it, so that
        every joint weighs alike.
    dt : ndarray (n_id,)
        The time step before each identification row's successor (a stale repeat's
        non-positive step replaced by the median step).
    """
    n_id = int(IDENTIFY_FRACTION * log.n_samples)
    scale = np.sqrt(np.mean(log.tau[:n_id] ** 2, axis=0))
    dt = np.diff(log.time[: n_id + 1]) if n_id < log.n_samples else np.diff(log.time)
    return n_id, scale, np.where(dt > 0, dt, np.median(dt))


def mass_matrix_min_eigenvalue(model: Any, theta_base: np.ndarray, q: np.ndarray) -> float:
    """Smallest eigenvalue of $\\tfrac12(M + M^\\top)$ over the configurations ``q``
    (N, 7), with $M(q)$ rebuilt from base parameters through the regressor:
    column $i$ is $Y_b(q, 0, e_i)\\theta_b - Y_b(q, 0, 0)\\theta_b$ (friction
    and gravity cancel)."""
    N, n = q.shape
    zero = np.zeros((N, n))
    base = np.asarray(model.regressors(q, zero, zero)) @ theta_base
    M = np.empty((N, n, n))
    for i in range(n):
        e = zero.copy()
        e[:, i] = 1.0
        M[:, :, i] = np.asarray(model.regressors(q, zero, e)) @ theta_base - base
    sym = 0.5 * (M + np.transpose(M, (0, 2, 1)))
    return float(np.linalg.eigvalsh(sym)[:, 0].min())


@dataclass(frozen=True)
class RealRobotResult:
    """What ``example panda-real`` measured.

    Attributes
    ----------
    validation_error : dict of str to ndarray (7,)
        Relative RMS torque error [%] per joint on the validation rows, by row name.
    cost_us : dict of str to float
        Wall time per sample of each online estimator's replay [µs] (one process).
    info : dict
        Record, model and estimator facts (JSON-serialisable).
    predictions : dict of str to ndarray (N_v, 7)
        Predicted validation torques by row name.
    tau_validation, t_validation : ndarray
        Measured validation torques and their times.
    feasibility : dict
        The consistent estimator's smallest pseudo-inertia eigenvalue along the run and the
        smallest eigenvalue of its M(q) over every logged state.
    """

    validation_error: dict[str, np.ndarray]
    cost_us: dict[str, float]
    info: dict[str, Any]
    predictions: dict[str, np.ndarray] = field(repr=False)
    tau_validation: np.ndarray = field(repr=False)
    t_validation: np.ndarray = field(repr=False)
    feasibility: dict[str, float] = field(default_factory=dict)

    def to_pandas(self) -> pd.DataFrame:
        """One row per estimate or reference: its validation error per joint [%]
        (``j1`` … ``j7``), its ratio to batch LS on the worst joint, and its cost."""
        floor = self.validation_error["batch_ls"]
        rows = []
        for name, err in self.validation_error.items():
            row: dict[str, Any] = {"row": name}
            row.update({f"j{j + 1}": float(e) for j, e in enumerate(err)})
            row["worst_ratio_to_batch_ls"] = float(np.max(err / floor))
            row["cost_us_per_sample"] = self.cost_us.get(name, float("nan"))
            rows.append(row)
        return pd.DataFrame(rows).set_index("row")


def run_panda_real(folder: str | Path, *, cutoff: float = CUTOFF_HZ,
                   estimators: tuple[str, ...] = ("recommended", "consistent", "rls",
                                                  "hopfield"),
                   delay_check: bool = True) -> RealRobotResult:
    """Identify the measured Panda online and validate (module docs).

    Parameters
    ----------
    folder : str or Path
        The folder of the record (``exciting_traj_*.txt`` and ``bounds_gM_friction.csv``).
    cutoff : float
        Cut-off of the acceleration filter [Hz].
    estimators : tuple of str
        Which online estimators to run.
    delay_check : bool
        Also run the consistent estimator solved at every sample, and report how far the
        held estimate of the lower solve rate is from it (``info["consistent_delay"]``).
    """
    folder = Path(folder)
    log: JointLog = read_joint_text_log(folder)
    if log.n_joints != len(JOINTS):
        raise DataError(f"{str(folder)!r}: the record has {log.n_joints} joints per row; the "
                        f"Panda has {len(JOINTS)} (give the folder of its record)")
    log = JointLog(log.time, log.q, log.dq, log.tau, JOINTS, log.source)
    if log.n_samples < MIN_ROWS:
        raise DataError(f"{str(folder)!r}: the record has {log.n_samples} rows; example "
                        f"panda-real needs at least {MIN_ROWS} (the record of Gaz et al. 2019 "
                        "has 20 544)")
    bounds = read_author_bounds(folder)
    model = panda_arm_model(bounds)
    ddq = log.accelerations(cutoff=cutoff)
    Yf = np.ascontiguousarray(model.regressors(log.q, log.dq, ddq, full=True))
    Yb = np.ascontiguousarray(model.regressors(log.q, log.dq, ddq))
    n_id, scale, dt = _identification_split(log)
    tau = log.tau
    Ab = Yb[:n_id] / scale[None, :, None]
    Af = Yf[:n_id] / scale[None, :, None]
    y = tau[:n_id] / scale[None, :]
    ts = float(np.median(dt))
    box = model.box
    d = np.asarray(box.half_width)
    lo, hi = np.asarray(box.lower), np.asarray(box.upper)
    edge = START_EDGE * (hi - lo)
    theta_start = np.clip(np.asarray(model.theta_nominal, dtype=float), lo + edge, hi - edge)
    predictions: dict[str, np.ndarray] = {}
    cost: dict[str, float] = {}
    info: dict[str, Any] = {}
    feas: dict[str, float] = {}

    def predict_base(theta: np.ndarray) -> np.ndarray:
        return np.einsum("kij,j->ki", Yb[n_id:], theta)

    def timed(est: Any, A: np.ndarray) -> Any:
        est.run(A[:20], y[:20], dt[:20])  # compile outside the timing
        t0 = time.perf_counter()
        out = est.run(A, y, dt)
        return out, 1e6 * (time.perf_counter() - t0) / A.shape[0]

    for name in estimators:
        if name == "recommended":
            est = recommended_estimator(model, sample_period=ts)
            run, cost[name] = timed(est, Ab)
            predictions[name] = predict_base(est.theta(run.final_state))
        elif name == "consistent":
            weight = PRIOR_FRACTION * float(np.mean(np.sum(y**2, axis=1)))
            est = PhysicallyConsistentLS.for_robot(model, prior_weight=weight,
                                                   solve_every=SOLVE_EVERY)
            run, cost[name] = timed(est, Af)
            theta = est.theta(run.final_state)
            predictions[name] = np.einsum("kij,j->ki", Yf[n_id:], theta)
            every = np.array([est.pseudo_inertia_eigenvalues(th).min() for th in run.theta])
            feas["pseudo_inertia_min_eigenvalue_along_run"] = float(every.min())
            feas["mass_matrix_min_eigenvalue_logged_states"] = mass_matrix_min_eigenvalue(
                model, model.to_base(theta), log.q)
            info["consistent"] = {"prior_weight": weight, "solve_every": SOLVE_EVERY,
                                  **est.solver_report(run.final_state)}
            info["consistent_base_parameters"] = model.to_base(theta).tolist()
            if delay_check:
                # The price of solving every SOLVE_EVERY samples: the same run solved at
                # every sample, compared along the run in predicted identification torque.
                each = PhysicallyConsistentLS.for_robot(model, prior_weight=weight,
                                                        solve_every=1)
                exact = each.run(Af, y, dt)
                gap = np.einsum("kij,kj->ki", Af, run.theta - exact.theta)
                info["consistent_delay"] = {
                    "max_prediction_gap_scaled": float(np.max(np.abs(gap[1000:]))),
                    "rms_prediction_gap_scaled": float(np.sqrt(np.mean(gap[1000:] ** 2))),
                    "validation_error_solved_every_sample": _relative_rms(
                        np.einsum("kij,j->ki", Yf[n_id:], each.theta(exact.final_state)),
                        tau[n_id:]).tolist(),
                }
        elif name == "rls":
            est = RecursiveLeastSquares(forgetting_factor=1.0,
                                        initial_covariance=d**2 / RLS_SIGMA**2,
                                        covariance_bound=None, theta0=theta_start,
                                        label="rls")
            run, cost[name] = timed(est, Ab)
            predictions[name] = predict_base(est.theta(run.final_state))
        elif name == "hopfield":
            R = np.einsum("kmi,kmj->ij", Ab, Ab) / Ab.shape[0]
            beta = ts * float(np.trace(d[:, None] * R * d[None, :])) / (2 * MISADJUSTMENT * 7)
            est = Hopfield(beta=beta, lower=box.lower, upper=box.upper, theta0=theta_start,
                           label="hopfield")
            run, cost[name] = timed(est, Ab)
            predictions[name] = predict_base(est.theta(run.final_state))
            info["hopfield_beta"] = beta
        else:
            raise DataError(f"estimators: unknown {name!r}; choose from recommended, "
                            "consistent, rls, hopfield")
    theta_ls = np.linalg.lstsq(Ab.reshape(-1, Ab.shape[2]), y.reshape(-1), rcond=None)[0]
    predictions["batch_ls"] = predict_base(theta_ls)
    from scipy.optimize import lsq_linear

    boxed = lsq_linear(Ab.reshape(-1, Ab.shape[2]), y.reshape(-1), bounds=(lo, hi),
                       method="bvls", tol=1e-12)
    predictions["batch_box_ls"] = predict_base(boxed.x)
    info["batch_ls_outside_box"] = [model.parameter_names[i] for i in
                                    np.flatnonzero((theta_ls < lo) | (theta_ls > hi))]
    nominal = np.array(model.theta_full_nominal)
    nominal[70:] = 0.0
    predictions["urdf_nominal"] = np.einsum("kij,j->ki", Yf[n_id:], nominal)
    tau_v = tau[n_id:]
    errors = {name: _relative_rms(p, tau_v) for name, p in predictions.items()}
    errors["published"] = PUBLISHED_VALIDATION_ERROR.copy()
    A_all = Yb[:n_id].reshape(-1, Yb.shape[2])
    norms = np.linalg.norm(A_all, axis=0)
    info.update({
        "rows": log.n_samples, "identification_rows": n_id,
        "stale_rows": int(log.stale_rows().sum()),
        "time_steps_s": log.sample_steps(), "cutoff_hz": cutoff,
        "base_parameters": int(model.n_parameters), "full_parameters": int(model.n_full),
        "condition_number": float(np.linalg.cond(A_all)),
        "condition_number_unit_columns": float(np.linalg.cond(A_all / np.where(norms > 0, norms,
                                                                                  1.0))),
        "dh_frame_deviation": dh_frame_deviation(model),
        "batch_ls_mass_matrix_min_eigenvalue": mass_matrix_min_eigenvalue(
            model, theta_ls, log.q),
    })
    return RealRobotResult(errors, cost, info, predictions, tau_v, log.time[n_id:], feas)
