r"""The authors' sigmoid friction on the measured Panda, identified online (paper Section 4).

Gaz et al. (2019) model joint $j$'s friction as

$$
\tau_{f}(\dot q) = \frac{\varphi_1}{1 + e^{-\varphi_2(\dot q + \varphi_3)}}
 - \frac{\varphi_1}{1 + e^{-\varphi_2\varphi_3}},
$$

nonlinear in $\varphi_2$ (a steepness) and $\varphi_3$ (a velocity shift): not linear in
its parameters, the setting of the paper's high-order network. $\tau_f(0) = 0$ (the
offset is a separate term), and $(\varphi_1, \varphi_2, \varphi_3)$ and
$(-\varphi_1, -\varphi_2, \varphi_3)$ are the same law (the box below keeps
$\varphi_1, \varphi_2 > 0$, an estimator without bounds may cross to the mirror). For
large $\varphi_2$ it is a Coulomb law of level $\varphi_1/2$, for small $\varphi_2$ a
viscous law of slope $\varphi_1\varphi_2/4$; it has no term for both at once.

**Design: a second stage.** Stage 1 is the batch least-squares fit of
``example panda-real`` (rigid-body base parameters with viscous, Coulomb and offset
friction, the identification rows, each joint divided by its RMS torque). Its rigid-body
part and its offsets $\hat o_j$ are kept; its viscous and Coulomb terms are replaced by
the sigmoid. Per joint the residual

$$
r_j = \tau_j - Y_{\mathrm{rb},j}\hat\theta_{\mathrm{rb}} - \hat o_j
$$

is a one-input, three-parameter non-LIP problem in $\varphi = (\varphi_1, \varphi_2,
\varphi_3)$ with $\dot q_j$ as input, a gray-box model ``r = tau_f(qd; phi)``
(`sigmoid_friction_model`). Why not jointly: the 43 rigid-body base parameters enter
linearly and are pinned by the whole arm's torques; the paper's network needs a compiled
Taylor energy of the model, and over 43 + 21 parameters it is far beyond what can be
compiled (even the three-parameter energy of order 2 of one joint exceeds the compile
guard of `hopfield_id.model.codegen`, 2000 operations); and the rigid-body fit with
viscous and Coulomb friction already absorbs the friction that would otherwise bias it.
Keeping the same stage 1 for both friction laws makes the comparison like for like: the
rows of a joint differ only in the friction law (and, for the sigmoid, its estimator).

**Boxes from physics** (`sigmoid_box`): $\varphi_1 \in [0, \Delta\tau_j]$, the joint's
torque range on the identification rows (the sigmoid's span cannot exceed the torque it
explains); $\varphi_2 \in [1, 100]$ s/rad (the sigmoid covers 76 % of its span within
$|\dot q + \varphi_3| \le 2/\varphi_2$: from 2 rad/s, nearly linear over the record's
velocities (up to 1.2–1.8 rad/s), to 0.02 rad/s, a sign function at the velocity's
resolution); $\varphi_3 \in [-0.1, 0.1]$ rad/s (a shift of a few 0.01 rad/s). Nominal
(the start and the fixed expansion point): $\varphi_1 = 2|\hat F_{c,j}|$ from stage 1
(the span of a Coulomb law of that level), clipped to 2–98 % of the box,
$\varphi_2 = 10$ s/rad, $\varphi_3 = 0$.

**Estimators** (`fit_sigmoid_friction`; each fed the identification rows of joint $j$
once, in time order, with the record's own time steps):

* ``hopfield_order1`` -- the paper's high-order network on the Taylor energy of order 1 at
  the nominal $\varphi_0$, $V_1 = \kappa\,(\tau_f(\varphi_0) + J(\varphi_0)(\varphi -
  \varphi_0) - r)^2$: a linearised least squares, whose minimiser is one Gauss-Newton
  step from the nominal, not the sigmoid's (order 2 is refused by the compile guard);
* ``hopfield_order1_moving`` -- the same energy re-expanded at the current estimate at every
  sample;
* ``hopfield_exact`` -- the network on the exact squared error $V = \kappa(\tau_f(\varphi)
  - r)^2$;
* ``ekf`` -- the extended Kalman filter, random-walk parameters with no process noise (a
  stationary record), $R$ the stage-1 residual variance of the joint,
  $P_0 = \mathrm{diag}(d^2)$ (the box's half widths), no bounds;
* ``batch_nls`` -- `scipy.optimize.least_squares` in the box on the same rows, best of
  `BATCH_STARTS` starts in $\varphi_2$: the floor of an online estimator.

The networks use $\kappa = 1/2$ and $\beta$ from the misadjustment rule of
``example panda-real``, $\beta = T_s\,\mathrm{tr}(D R D)/(2 M n)$ with $M = 0.1$,
$n = 3$ and $R$ the mean of $J^\top J$ at the nominal ($J = \partial\tau_f/\partial
\varphi$, `_beta`). Linearised at the centre of the box the network is
$\dot s = -(2\kappa/\beta) D R D\, s + \dots$, so mode $i$ of $DRD$ (eigenvalue
$\lambda_i$) decays by the fraction $\rho_i = 2\kappa T_s\lambda_i/\beta =
4\kappa M n\,\lambda_i/\mathrm{tr}(DRD) \le 0.6$ per sample: the rule's memory along the
dominant direction is $1/\rho_{\max}$ samples (``info["per_joint"][...]["memory_samples"]``),
a few milliseconds. ``beta_scale`` and ``ekf_prior_scale`` multiply $\beta$ and $P_0$ for a
sensitivity study; the defaults (1) are the rules above.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import sympy

from ..data.joint_logs import JointLog, read_joint_text_log
from ..errors import DataError, SettingError
from ..estimators import ExtendedKalmanFilter, HighOrderHopfield
from ..model.graybox import GrayBoxModel
from ..model.parameters import Parameter
from .real_robot import (
    JOINTS,
    _identification_split,
    _relative_rms,
    panda_arm_model,
    read_author_bounds,
)

__all__ = [
    "BATCH_STARTS",
    "FRICTION_ESTIMATORS",
    "SCALE_RANGE",
    "SigmoidFrictionResult",
    "batch_sigmoid_fit",
    "fit_sigmoid_friction",
    "run_panda_sigmoid_friction",
    "sigmoid_box",
    "sigmoid_friction",
    "sigmoid_friction_model",
]

#: Steepness starts [s/rad] of the batch fit (the best final cost wins): the problem is not
#: convex in phi_2.
BATCH_STARTS = (2.0, 5.0, 10.0, 20.0, 50.0)
#: Steepness box [s/rad] and shift box [rad/s] (module docs).
STEEPNESS_BOX = (1.0, 100.0)
SHIFT_BOX = (-0.1, 0.1)
NOMINAL_STEEPNESS = 10.0
MISADJUSTMENT = 0.1
FRICTION_ESTIMATORS = ("hopfield_order1", "hopfield_order1_moving", "hopfield_exact", "ekf")
_KAPPA = 0.5


def sigmoid_friction(qd: Any, phi: Any) -> np.ndarray:
    r"""$\tau_f(\dot q)$ of the module docs for ``phi`` = (φ₁, φ₂, φ₃).

    Parameters
    ----------
    qd : array_like
        Joint velocities [rad/s].
    phi : array_like (3,)
        Span [N m], steepness [s/rad] and shift [rad/s].

    Returns
    -------
    ndarray
        Friction torque [N m], the shape of ``qd``.
    """
    from scipy.special import expit  # the logistic without overflow at steep phi_2

    qd = _real_array(qd, "qd")
    p1, p2, p3 = _phi(phi, "phi")
    return p1 * expit(p2 * (qd + p3)) - p1 * expit(p2 * p3)


def sigmoid_friction_model(lower: Any, upper: Any, nominal: Any) -> GrayBoxModel:
    """The gray-box model ``r = tau_f(qd; phi)`` (input ``qd``, output ``r``).

    The state ``q`` (``qdot = qd``) only carries the input: its column is never read by
    the output equation. Samples are rows ``(q, qd, r)``.

    Parameters
    ----------
    lower, upper, nominal : array_like (3,)
        Box and nominal φ (`sigmoid_box`).
    """
    qd, p1, p2, p3 = sympy.symbols("qd phi1 phi2 phi3", real=True)
    # sigma(x) = (1 + tanh(x/2))/2: the derivatives of the exp form divide exp(x)**2 by
    # itself, which overflows to inf/inf = NaN once |phi2 qd| > 355; tanh's are
    # polynomials in tanh, finite for every x.
    f = p1 / 2 * (sympy.tanh(p2 * (qd + p3) / 2) - sympy.tanh(p2 * p3 / 2))
    units = ("N m", "s/rad", "rad/s")
    params = tuple(Parameter(f"phi{i + 1}", float(nominal[i]), float(lower[i]),
                             float(upper[i]), unit=units[i]) for i in range(3))
    return GrayBoxModel(name="sigmoid_friction", states=("q",), inputs=("qd",),
                        parameters=params, equations={"q": qd}, outputs={"r": f},
                        regressed=("r",),
                        description="Gaz et al. (2019) sigmoid joint friction")


def sigmoid_box(tau: np.ndarray, coulomb: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower, upper and nominal φ of one joint (module docs).

    Parameters
    ----------
    tau : ndarray (N,)
        The joint's identification torques [N m].
    coulomb : float
        Its stage-1 Coulomb level $\\hat F_c$ [N m].

    Returns
    -------
    lower, upper, nominal : ndarray (3,)
    """
    tau = _real_array(tau, "tau")
    if not np.all(np.isfinite(tau)):
        raise DataError(f"tau: {int(np.sum(~np.isfinite(tau)))} of the joint's "
                        "identification torques are not finite; give finite torques")
    with np.errstate(over="ignore"):
        span = float(np.max(tau) - np.min(tau)) if tau.size else 0.0
    if not span > 0:
        raise DataError("tau: the joint's identification torques are constant (or empty); "
                        "the sigmoid's span box needs a torque range")
    if not np.isfinite(span):
        raise DataError(f"tau: the torque range overflows ({float(np.min(tau))!r} to "
                        f"{float(np.max(tau))!r}); give torques in N m")
    coulomb = _number(coulomb, "coulomb")
    if not np.isfinite(coulomb):
        raise SettingError(f"coulomb must be a finite Coulomb level [N m]; got {coulomb!r}")
    lower = np.array([0.0, STEEPNESS_BOX[0], SHIFT_BOX[0]])
    upper = np.array([span, STEEPNESS_BOX[1], SHIFT_BOX[1]])
    phi1 = float(np.clip(2.0 * abs(coulomb), 0.02 * span, 0.98 * span))
    return lower, upper, np.array([phi1, NOMINAL_STEEPNESS, 0.0])


def batch_sigmoid_fit(qd: np.ndarray, r: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      nominal: np.ndarray) -> np.ndarray:
    """Least squares of ``r ≈ tau_f(qd; phi)`` in the box (`scipy.optimize.least_squares`,
    ``trf``), best of the `BATCH_STARTS` steepness starts (φ₁, φ₃ start at the nominal)."""
    from scipy.optimize import least_squares

    qd = np.asarray(qd, dtype=float)
    r = np.asarray(r, dtype=float)

    def residual(phi: np.ndarray) -> np.ndarray:
        return sigmoid_friction(qd, phi) - r

    def jacobian(phi: np.ndarray) -> np.ndarray:
        return _jacobian(qd, phi)

    best: Any = None
    inset = 1e-9 * (upper - lower)
    for steep in BATCH_STARTS:
        x0 = np.clip([nominal[0], steep, nominal[2]], lower + inset, upper - inset)
        sol = least_squares(residual, x0, jac=jacobian, bounds=(lower, upper), method="trf",
                            x_scale=upper - lower, xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if best is None or sol.cost < best.cost:
            best = sol
    return np.asarray(best.x, dtype=float)


def _jacobian(qd: np.ndarray, phi: Any) -> np.ndarray:
    r"""$\partial\tau_f/\partial\varphi$ (N, 3): with $s = \sigma(\varphi_2(\dot q +
    \varphi_3))$, $s_0 = \sigma(\varphi_2\varphi_3)$, the columns are $s - s_0$,
    $\varphi_1(s(1-s)(\dot q + \varphi_3) - s_0(1-s_0)\varphi_3)$ and
    $\varphi_1\varphi_2(s(1-s) - s_0(1-s_0))$."""
    from scipy.special import expit

    p1, p2, p3 = (float(v) for v in phi)
    s = expit(p2 * (qd + p3))
    s0 = expit(p2 * p3)
    return np.column_stack([s - s0, p1 * (s * (1 - s) * (qd + p3) - s0 * (1 - s0) * p3),
                            p1 * p2 * (s * (1 - s) - s0 * (1 - s0))])


def _beta(qd: np.ndarray, half_width: np.ndarray, nominal: np.ndarray,
          ts: float) -> tuple[float, float]:
    """β of the misadjustment rule and the memory $1/\\rho_{\\max}$ [samples] it gives
    (module docs)."""
    J = _jacobian(qd, nominal)
    R = J.T @ J / J.shape[0]
    DRD = half_width[:, None] * R * half_width[None, :]
    n = len(nominal)
    beta = ts * float(np.trace(DRD)) / (2 * MISADJUSTMENT * n)
    if not (0 < beta < np.inf and np.all(np.isfinite(DRD))):
        return beta, float("nan")
    rho = 2 * _KAPPA * ts * float(np.linalg.eigvalsh(DRD)[-1]) / beta
    return beta, 1.0 / rho


def _online(name: str, model: GrayBoxModel, beta: float, sigma2: float, p0: np.ndarray,
            lower: np.ndarray, upper: np.ndarray, nominal: np.ndarray) -> Any:
    if name == "ekf":
        return ExtendedKalmanFilter(model, process_noise=0.0, measurement_noise=sigma2,
                                    initial_covariance=p0, theta0=nominal, label=name)
    if name == "hopfield_exact":
        return HighOrderHopfield(model, beta=beta, variant="exact",
                                 lyapunov_scale=_KAPPA, lower=lower, upper=upper,
                                 theta0=nominal, label=name)
    return HighOrderHopfield(model, beta=beta, variant="taylor", order=1,
                             expansion="moving" if name.endswith("moving") else "fixed",
                             lyapunov_scale=_KAPPA, lower=lower, upper=upper,
                             theta0=nominal, label=name)


def _check_estimators(estimators: tuple[str, ...]) -> None:
    unknown = [e for e in estimators if e not in FRICTION_ESTIMATORS]
    if unknown:
        raise SettingError(f"estimators: unknown {unknown!r}; choose from "
                           f"{', '.join(FRICTION_ESTIMATORS)}")


#: Range of ``beta_scale`` and ``ekf_prior_scale``: a factor of a million either way is a
#: sensitivity study; beyond, the EKF's covariance update and the network's step are
#: rounding noise (a P0 of 1e300 d^2 ends far outside the box on a clean record).
SCALE_RANGE = (1e-6, 1e6)


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer
                                                             | np.floating):
        raise SettingError(f"{name} must be a real number; got {type(value).__name__} "
                           f"{value!r}")
    return float(value)


def _positive(value: float, name: str) -> float:
    value = _number(value, name)
    if not value > 0 or not np.isfinite(value):
        raise SettingError(f"{name} must be a finite number > 0; got {value!r}")
    return value


def _scale(value: float, name: str) -> float:
    value = _positive(value, name)
    if not SCALE_RANGE[0] <= value <= SCALE_RANGE[1]:
        raise SettingError(f"{name} = {value!r} is outside [{SCALE_RANGE[0]:g}, "
                           f"{SCALE_RANGE[1]:g}], the range of a sensitivity factor on the "
                           "rule's value; give one inside it (1: the rule)")
    return value


def _real_array(value: Any, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{name} must be an array of real numbers; got "
                        f"{type(value).__name__}") from None
    return array


def _phi(value: Any, name: str) -> tuple[float, float, float]:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.shape != (3,):
        raise SettingError(f"{name} must be three real numbers (span, steepness, shift); "
                           f"got {value!r}")
    return float(array[0]), float(array[1]), float(array[2])


def _distinct_moving(qd: np.ndarray) -> int:
    """How many distinct nonzero velocities ``qd`` holds: tau_f(0) = 0 whatever phi, so
    three parameters need at least three."""
    return int(np.unique(qd[qd != 0]).size)


def _check_fit_inputs(qd: np.ndarray, r: np.ndarray, dt: np.ndarray, lower: np.ndarray,
                      upper: np.ndarray, nominal: np.ndarray) -> None:
    for name, value in (("qd", qd), ("r", r), ("dt", dt)):
        bad = int(np.sum(~np.isfinite(value)))
        if bad:
            raise DataError(f"{name}: {bad} of {value.size} values are not finite; give "
                            "finite samples")
    for name, value in (("qd", qd), ("r", r)):
        with np.errstate(over="ignore"):
            energy = float(np.dot(value, value))
        # The estimators' energies and covariances are sums of squares of these.
        if not np.isfinite(energy):
            raise DataError(f"{name}: values up to {float(np.max(np.abs(value)))!r} whose "
                            "sum of squares overflows; give velocities in rad/s and torques "
                            "in N m")
    if not np.all(dt > 0):
        raise DataError(f"dt: {int(np.sum(~(dt > 0)))} hold times are <= 0 (smallest "
                        f"{float(np.min(dt))!r}); give the positive time step of each sample")
    for name, value in (("lower", lower), ("upper", upper), ("nominal", nominal)):
        if value.shape != (3,) or not np.all(np.isfinite(value)):
            raise SettingError(f"{name} must be three finite numbers (from sigmoid_box); "
                               f"got {value!r}")
    if not np.all((lower < nominal) & (nominal < upper)):
        raise SettingError(f"nominal {nominal.tolist()} must lie strictly inside the box "
                           f"[{lower.tolist()}, {upper.tolist()}]; take the box and nominal "
                           "of sigmoid_box")
    if _distinct_moving(qd) < 3:
        raise DataError(f"qd: the velocity takes {_distinct_moving(qd)} distinct nonzero "
                        "value(s); the sigmoid's three parameters are unidentifiable from "
                        "it (tau_f(0) = 0 for any phi); give samples where the joint moves")


def fit_sigmoid_friction(qd: np.ndarray, r: np.ndarray, dt: np.ndarray, *,
                         lower: np.ndarray, upper: np.ndarray, nominal: np.ndarray,
                         measurement_noise: float,
                         estimators: tuple[str, ...] = FRICTION_ESTIMATORS,
                         beta_scale: float = 1.0, ekf_prior_scale: float = 1.0,
                         ) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, Any]]:
    """The second stage of one joint: φ by `batch_sigmoid_fit` and by each online estimator
    (module docs), the samples fed once in time order.

    Parameters
    ----------
    qd, r : ndarray (N,)
        Velocity [rad/s] and the residual torque the sigmoid explains [N m].
    dt : ndarray (N,)
        Hold time of each sample [s]; its median is $T_s$ of the β rule.
    lower, upper, nominal : ndarray (3,)
        Box and start (`sigmoid_box`).
    measurement_noise : float
        The EKF's $R$ [N² m²].
    estimators : tuple of str
        A subset of `FRICTION_ESTIMATORS`.
    beta_scale, ekf_prior_scale : float
        Factors on the rule's β and on $P_0 = \\mathrm{diag}(d^2)$ (sensitivity only),
        within `SCALE_RANGE`.

    Raises
    ------
    DataError
        Non-finite samples, time steps <= 0, or a velocity of fewer than three distinct
        nonzero values (the sigmoid is then unidentifiable).
    SettingError
        A box, nominal, scale or estimator outside its range.

    Returns
    -------
    phi : dict of str to ndarray (3,)
        Final φ per estimator, ``batch_nls`` first.
    seconds : dict of str to float
        Wall time of each fit (an online estimator's compile excluded).
    info : dict
        β, the rule's memory and the EKF's R and P0 diagonal.
    """
    _check_estimators(estimators)
    qd, r, dt = _real_array(qd, "qd"), _real_array(r, "r"), _real_array(dt, "dt")
    if not (qd.ndim == r.ndim == dt.ndim == 1 and qd.size == r.size == dt.size > 1):
        raise DataError(f"qd, r and dt must be 1-D of one length > 1; got shapes {qd.shape}, "
                        f"{r.shape}, {dt.shape}")
    lower, upper, nominal = (_real_array(v, name) for v, name in (
        (lower, "lower"), (upper, "upper"), (nominal, "nominal")))
    _check_fit_inputs(qd, r, dt, lower, upper, nominal)
    beta_scale = _scale(beta_scale, "beta_scale")
    ekf_prior_scale = _scale(ekf_prior_scale, "ekf_prior_scale")
    sigma2 = _positive(measurement_noise, "measurement_noise")
    d = 0.5 * (upper - lower)
    with np.errstate(all="ignore"):
        beta, memory = _beta(qd, d, nominal, float(np.median(dt)))
    if not (0 < beta < np.inf and 0 < memory < np.inf):
        raise DataError(f"qd, dt: the misadjustment rule gives beta = {beta!r} (memory "
                        f"{memory!r} samples), not a finite number > 0: the velocities "
                        f"(largest |qd| {float(np.max(np.abs(qd)))!r} rad/s) or time steps "
                        "are too small or too large for the sigmoid; give rad/s and s")
    beta *= beta_scale
    p0 = d**2 * ekf_prior_scale
    info = {"beta": beta, "memory_samples": memory * beta_scale,
            "ekf_measurement_noise": sigma2, "ekf_initial_covariance": p0.tolist()}
    phi: dict[str, np.ndarray] = {}
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    phi["batch_nls"] = batch_sigmoid_fit(qd, r, lower, upper, nominal)
    seconds["batch_nls"] = time.perf_counter() - t0
    model = sigmoid_friction_model(lower, upper, nominal)
    Z = np.column_stack([np.zeros_like(qd), qd, r])
    for name in estimators:
        est = _online(name, model, beta, sigma2, p0, lower, upper, nominal)
        est.run(Z[:20], dt[:20])  # compile outside the timing
        t0 = time.perf_counter()
        out = est.run(Z, dt)
        seconds[name] = time.perf_counter() - t0
        phi[name] = np.asarray(est.theta(out.final_state), dtype=float)
    return phi, seconds, info


#: What each row of `SigmoidFrictionResult.to_pandas` is, in words.
ROW_MEANING = {
    "viscous_coulomb_offset": "stage 1: batch LS, viscous + Coulomb + offset friction",
    "batch_nls": "sigmoid, batch nonlinear LS in the box (the floor)",
    "hopfield_order1": "sigmoid, the paper's network, Taylor order 1 at the nominal, online",
    "hopfield_order1_moving": "sigmoid, the network, order 1 re-expanded every sample, online",
    "hopfield_exact": "sigmoid, the network on the exact squared error, online",
    "ekf": "sigmoid, extended Kalman filter (no bounds), online",
}


@dataclass(frozen=True)
class SigmoidFrictionResult:
    """What `run_panda_sigmoid_friction` measured.

    Attributes
    ----------
    validation_error : dict of str to ndarray (n_joints,)
        Relative RMS validation torque error [%] of each joint in ``joints``, by row:
        ``viscous_coulomb_offset`` (stage 1 as fitted) and one row per sigmoid fit.
    phi : dict of str to ndarray (n_joints, 3)
        Final φ per sigmoid row and joint.
    seconds : dict of str to float
        Wall time of each sigmoid fit summed over the joints (compile excluded).
    joints : tuple of int
        The joints (1-based).
    identification_rows : int
        Rows each online estimator saw per joint.
    info : dict
        Boxes, nominals, β and the rule's memory per joint; stage 1's error on all joints.
    """

    validation_error: dict[str, np.ndarray]
    phi: dict[str, np.ndarray]
    seconds: dict[str, float]
    joints: tuple[int, ...]
    identification_rows: int
    info: dict[str, Any] = field(default_factory=dict)

    def to_pandas(self) -> pd.DataFrame:
        """One row per friction law and estimator: the validation error per joint [%]
        (``j<k>``), the worst ratio to stage 1 over the joints, and the wall time per
        sample and joint [µs]."""
        stage1 = self.validation_error["viscous_coulomb_offset"]
        per = max(1, self.identification_rows * len(self.joints))
        rows = []
        for name, err in self.validation_error.items():
            row: dict[str, Any] = {"row": name}
            row.update({f"j{j}": float(e) for j, e in zip(self.joints, err, strict=True)})
            row["worst_ratio_to_stage1"] = float(np.max(err / stage1))
            row["us_per_sample"] = 1e6 * self.seconds.get(name, float("nan")) / per
            rows.append(row)
        return pd.DataFrame(rows).set_index("row")

    def phi_frame(self) -> pd.DataFrame:
        """Final φ: one row per sigmoid fit and joint (columns ``phi1``–``phi3``)."""
        rows = [{"row": name, "joint": j, "phi1": p[0], "phi2": p[1], "phi3": p[2]}
                for name, values in self.phi.items()
                for j, p in zip(self.joints, values, strict=True)]
        return pd.DataFrame(rows).set_index(["row", "joint"])


def run_panda_sigmoid_friction(folder: str | Path, *,
                               joints: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7),
                               estimators: tuple[str, ...] = FRICTION_ESTIMATORS,
                               cutoff: float = 10.0, beta_scale: float = 1.0,
                               ekf_prior_scale: float = 1.0) -> SigmoidFrictionResult:
    """Stage 1 and the sigmoid second stage on the measured Panda (module docs).

    Parameters
    ----------
    folder : str or Path
        The record's folder (as for `run_panda_real`).
    joints : tuple of int
        Joints 1–7 to fit the sigmoid on.
    estimators : tuple of str
        Online estimators, a subset of `FRICTION_ESTIMATORS`; the batch fit always runs.
    cutoff : float
        Cut-off of the acceleration filter [Hz].
    beta_scale, ekf_prior_scale : float
        Factors on the networks' β and the EKF's $P_0$ (module docs; 1: the rules),
        within `SCALE_RANGE`.

    Raises
    ------
    SettingError
        ``joints`` not distinct integers among 1..7, or a setting outside its range.
    DataError
        A damaged record, or a chosen joint that does not move on the identification rows.
    """
    if isinstance(joints, str | bytes) or not isinstance(joints, tuple | list) or not all(
            isinstance(j, int | np.integer) and not isinstance(j, bool) for j in joints):
        raise SettingError(f"joints must be a tuple of distinct integers among 1..7; got "
                           f"{joints!r}")
    joints = tuple(int(j) for j in joints)
    if not joints or any(j not in range(1, 8) for j in joints) or len(set(joints)) < len(
            joints):
        raise SettingError(f"joints must be distinct joints among 1..7; got {joints!r}")
    _check_estimators(estimators)
    beta_scale = _scale(beta_scale, "beta_scale")
    ekf_prior_scale = _scale(ekf_prior_scale, "ekf_prior_scale")
    cutoff = _positive(cutoff, "cutoff")
    folder = Path(folder)
    log: JointLog = read_joint_text_log(folder, joint_names=JOINTS)
    model = panda_arm_model(read_author_bounds(folder))
    ddq = log.accelerations(cutoff=cutoff)
    Yb = np.asarray(model.regressors(log.q, log.dq, ddq))
    n_id, scale, dt = _identification_split(log)
    tau = log.tau
    A = (Yb[:n_id] / scale[None, :, None]).reshape(-1, Yb.shape[2])
    theta = np.linalg.lstsq(A, (tau[:n_id] / scale).reshape(-1), rcond=None)[0]
    names = list(model.parameter_names)
    sliding = [i for i, nm in enumerate(names) if nm.startswith(("fv", "fc"))]
    rigid = theta.copy()
    rigid[sliding] = 0.0
    # rigid-body torque plus the offsets: what the sigmoid replaces is viscous + Coulomb
    base_pred = np.einsum("kij,j->ki", Yb, rigid)
    full_pred = np.einsum("kij,j->ki", Yb, theta)
    cols = [j - 1 for j in joints]
    errors: dict[str, np.ndarray] = {
        "viscous_coulomb_offset": _relative_rms(full_pred[n_id:, cols], tau[n_id:, cols])}
    rows = ("batch_nls", *estimators)
    phi = {name: np.empty((len(joints), 3)) for name in rows}
    preds = {name: np.empty((log.n_samples - n_id, len(joints))) for name in rows}
    seconds = dict.fromkeys(rows, 0.0)
    info: dict[str, Any] = {"joints": list(joints), "identification_rows": n_id,
                            "rows": log.n_samples, "beta_scale": beta_scale,
                            "ekf_prior_scale": ekf_prior_scale, "per_joint": {}}
    for k, j in enumerate(joints):
        c = j - 1
        qd = log.dq[:, c]
        if _distinct_moving(qd[:n_id]) < 3:
            raise DataError(f"{folder}: joint {j}'s velocity takes "
                            f"{_distinct_moving(qd[:n_id])} distinct nonzero value(s) on the "
                            "identification rows: its sigmoid friction is unidentifiable; "
                            "give a record in which the joint moves (or leave it out of "
                            "joints)")
        r = tau[:, c] - base_pred[:, c]
        lower, upper, nominal = sigmoid_box(tau[:n_id, c], float(theta[names.index(f"fc{j}")]))
        sigma2 = float(np.mean((tau[:n_id, c] - full_pred[:n_id, c]) ** 2))
        fit, spent, detail = fit_sigmoid_friction(
            qd[:n_id], r[:n_id], dt, lower=lower, upper=upper, nominal=nominal,
            measurement_noise=sigma2, estimators=estimators, beta_scale=beta_scale,
            ekf_prior_scale=ekf_prior_scale)
        info["per_joint"][f"j{j}"] = {"lower": lower.tolist(), "upper": upper.tolist(),
                                      "nominal": nominal.tolist(), **detail}
        for name in rows:
            phi[name][k] = fit[name]
            seconds[name] += spent[name]
            preds[name][:, k] = base_pred[n_id:, c] + sigmoid_friction(qd[n_id:], fit[name])
    for name in rows:
        errors[name] = _relative_rms(preds[name], tau[n_id:, cols])
    info["stage1_validation_error_all_joints"] = _relative_rms(full_pred[n_id:],
                                                               tau[n_id:]).tolist()
    return SigmoidFrictionResult(errors, phi, seconds, joints, n_id, info)
