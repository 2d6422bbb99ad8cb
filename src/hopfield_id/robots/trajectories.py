r"""Exciting trajectories: finite Fourier series per joint (Swevers, Ganseman, Tükel,
De Schutter, Van Brussel, IEEE Trans. Robotics and Automation 13(5), 1997).

Each joint follows a periodic motion of base frequency $\omega_f = 2\pi/T$,

$$
q_j(t) = q_{0,j} + \sum_{l=1}^{L} \frac{a_{jl}}{\omega_f l}\sin(\omega_f l t)
                               - \frac{b_{jl}}{\omega_f l}\cos(\omega_f l t),
$$

so $\dot q_j = \sum_l a_{jl}\cos(\omega_f l t) + b_{jl}\sin(\omega_f l t)$ and
$\ddot q_j = \sum_l \omega_f l\,(b_{jl}\cos(\omega_f l t) - a_{jl}\sin(\omega_f l t))$.
Periodicity lets the measurements be averaged over periods and gives a known spectrum.
The coefficients are chosen ([`optimise_excitation`][hopfield_id.robots.optimise_excitation]) to
minimise the condition number
of the base regressor stacked over one period, $W_b = [Y_b(t_1); \dots; Y_b(t_K)]$,
which bounds the amplification of torque noise into the least-squares estimate, subject to
the joint position, speed and torque limits.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pandas as pd
import scipy.optimize

from ..errors import SettingError
from .model import JointLimits, RobotModel

__all__ = ["ExcitationResult", "FourierTrajectory", "JointTrajectory", "optimise_excitation"]


class JointTrajectory(Protocol):
    """Anything with ``evaluate(t) -> (q, qd, qdd)``, arrays of shape (N,) for a scalar t."""

    def evaluate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class FourierTrajectory:
    """A finite Fourier series per joint (see the module docstring).

    Attributes
    ----------
    base_frequency : float
        $\\omega_f$ (rad/s).
    q0 : ndarray (N,)
        Offsets $q_{0,j}$.
    a, b : ndarray (N, L)
        Coefficients $a_{jl}, b_{jl}$ (units of velocity).
    """

    base_frequency: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        w = self.base_frequency
        if not isinstance(w, (int, float)) or not 0 < w < math.inf:
            raise SettingError(f"base_frequency must be a finite number > 0, got {w!r}")
        q0 = np.asarray(self.q0, dtype=float).reshape(-1)
        a = np.atleast_2d(np.asarray(self.a, dtype=float))
        b = np.atleast_2d(np.asarray(self.b, dtype=float))
        if a.shape != b.shape or a.shape[0] != q0.size:
            raise SettingError(
                f"a and b must both have shape (N, L) with N = len(q0) = {q0.size}; got "
                f"{a.shape} and {b.shape}"
            )
        for name, arr in (("q0", q0), ("a", a), ("b", b)):
            if not np.all(np.isfinite(arr)):
                raise SettingError(f"{name} must be finite")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "base_frequency", float(w))

    @property
    def period(self) -> float:
        """$T = 2\\pi/\\omega_f$ (s)."""
        return 2 * math.pi / self.base_frequency

    @property
    def harmonics(self) -> int:
        """Number $L$ of harmonics."""
        return int(self.a.shape[1])

    def evaluate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at ``t``.

        Returns arrays of shape (N,) for a scalar ``t`` and (T, N) for an array of times.
        """
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = tt.reshape(-1)
        wl = self.base_frequency * np.arange(1, self.harmonics + 1)
        phase = np.outer(tt, wl)
        s, c = np.sin(phase), np.cos(phase)
        q = self.q0 + (s / wl) @ self.a.T - (c / wl) @ self.b.T
        qd = c @ self.a.T + s @ self.b.T
        qdd = (c * wl) @ self.b.T - (s * wl) @ self.a.T
        if scalar:
            return q[0], qd[0], qdd[0]
        return q, qd, qdd

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable coefficients."""
        return {"base_frequency": self.base_frequency, "q0": self.q0.tolist(),
                "a": self.a.tolist(), "b": self.b.tolist()}


@dataclass(frozen=True)
class ExcitationResult:
    """The outcome of [`optimise_excitation`][hopfield_id.robots.optimise_excitation].

    Attributes
    ----------
    trajectory : FourierTrajectory
        The best feasible trajectory found.
    condition_number : float
        $\\mathrm{cond}_2(W_b)$ on the optimisation grid (``samples`` per period).
    condition_number_dense : float
        The same on a grid four times finer (a check that the grid was not overfitted).
    condition_number_initial : float
        At the feasible random start.
    limit_use : dict of str to float
        Largest fraction of each limit used on the dense grid: ``position`` (of the half
        range about its middle), ``velocity``, ``torque`` (nominal parameters).
    evaluations : int
        Objective evaluations (each one regressor per sample).
    seconds : float
        Wall time.
    stopped : str
        ``"converged"``, ``"max_iterations"``, ``"max_seconds"`` or the optimiser's message.
    """

    trajectory: FourierTrajectory
    condition_number: float
    condition_number_dense: float
    condition_number_initial: float
    limit_use: dict[str, float]
    evaluations: int
    seconds: float
    stopped: str

    def to_pandas(self) -> pd.DataFrame:
        """One row: the condition numbers, the limits used, the evaluations, the time and
        why the search stopped (``limit_use.<limit>`` columns)."""
        row: dict[str, Any] = {
            "condition_number": self.condition_number,
            "condition_number_dense": self.condition_number_dense,
            "condition_number_initial": self.condition_number_initial,
            **{f"limit_use.{k}": float(v) for k, v in self.limit_use.items()},
            "evaluations": self.evaluations, "seconds": self.seconds, "stopped": self.stopped,
        }
        return pd.DataFrame([row])

    to_dataframe = to_pandas


class _OutOfTime(Exception):
    pass


class _Problem:
    """Objective, constraints and one shared finite-difference Jacobian, cached by x."""

    def __init__(self, model: RobotModel, traj_grid: np.ndarray, w: float, L: int,
                 theta_full: np.ndarray, tau_max: np.ndarray, deadline: float) -> None:
        self.model = model
        self.N = model.n_joints
        self.L = L
        self.theta = theta_full
        self.tau_max = tau_max
        self.deadline = deadline
        wl = w * np.arange(1, L + 1)
        ph = np.outer(traj_grid, wl)
        self.S, self.C = np.sin(ph), np.cos(ph)
        self.wl = wl
        self.cache: dict[bytes, tuple[float, np.ndarray]] = {}
        self.jac_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.evaluations = 0
        self.best: tuple[float, np.ndarray] | None = None
        self.linear: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        N, L = self.N, self.L
        return x[:N], x[N : N + N * L].reshape(N, L), x[N + N * L :].reshape(N, L)

    def motion(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q0, a, b = self.unpack(x)
        q = q0 + (self.S / self.wl) @ a.T - (self.C / self.wl) @ b.T
        qd = self.C @ a.T + self.S @ b.T
        qdd = (self.C * self.wl) @ b.T - (self.S * self.wl) @ a.T
        return q, qd, qdd

    def evaluate(self, x: np.ndarray, *, candidate: bool = True) -> tuple[float, np.ndarray]:
        """Objective and torques at ``x``; a feasible ``candidate`` may become the best point
        (finite-difference probes may not: they break the equality constraints by a step)."""
        key = x.tobytes()
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        if time.perf_counter() > self.deadline:
            raise _OutOfTime
        q, qd, qdd = self.motion(x)
        Y = self.model.regressors(q, qd, qdd, full=True)
        tau = Y @ self.theta
        Wb = Y[:, :, self.model.base_columns].reshape(-1, self.model.n_parameters)
        # cond_2 from the Gram matrix's eigenvalues: four times cheaper than an SVD here, and
        # accurate while cond^2 * eps << 1 (cond up to ~1e6).
        ev = np.linalg.eigvalsh(Wb.T @ Wb)
        obj = 0.5 * math.log(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
        self.evaluations += 1
        if len(self.cache) > 4 * x.size:
            self.cache.clear()
        self.cache[key] = (obj, tau)
        if candidate and self.linear is not None and math.isfinite(obj):
            G, g, E = self.linear
            feasible = (np.all(G @ x <= g + 1e-9) and np.all(np.abs(tau) <= self.tau_max)
                        and (E is None or np.all(np.abs(E @ x) <= 1e-9)))
            if feasible and (self.best is None or obj < self.best[0]):
                self.best = (obj, x.copy())
        return obj, tau

    def torque_slack(self, x: np.ndarray) -> np.ndarray:
        tau = self.evaluate(x)[1]
        return np.concatenate(((self.tau_max - tau).ravel(), (self.tau_max + tau).ravel()))

    def jacobians(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # One forward-difference sweep serves the objective and the torque constraints.
        key = x.tobytes()
        hit = self.jac_cache.get(key)
        if hit is not None:
            return hit
        f0, tau0 = self.evaluate(x)
        gobj = np.empty(x.size)
        gtau = np.empty((tau0.size, x.size))
        for i in range(x.size):
            step = 1.5e-8 * max(1.0, abs(x[i]))
            xp = x.copy()
            xp[i] += step
            f1, tau1 = self.evaluate(xp, candidate=False)
            gobj[i] = (f1 - f0) / step
            gtau[:, i] = (tau1 - tau0).ravel() / step
        self.jac_cache.clear()
        self.jac_cache[key] = (gobj, gtau)
        return gobj, gtau


def optimise_excitation(
    model: RobotModel,
    *,
    harmonics: int,
    period: float,
    seed: int,
    samples: int | None = None,
    limits: JointLimits | None = None,
    limit_fraction: float = 0.9,
    theta_full: Any = None,
    start_at_rest: bool = True,
    max_iterations: int = 60,
    max_seconds: float = 5.0,
) -> ExcitationResult:
    r"""Fourier coefficients minimising $\mathrm{cond}_2(W_b)$ within the limits.

    Minimises $\log\mathrm{cond}_2 W_b(x)$ over $x = (q_0, a, b)$ with SLSQP,
    subject to, at ``2 * samples`` instants of a period, positions within the middle
    ``limit_fraction`` of each joint's range and $|\dot q_j| \le f v_j$ (linear in
    $x$, exact Jacobians), at the ``samples`` instants
    $|\tau_j| \le f\tau_{\max,j}$ with $\tau = Y\theta$ (finite-difference
    Jacobian shared with the objective), and, with ``start_at_rest``,
    $\dot q(0) = \ddot q(0) = 0$ so a simulation can start at rest at $q(0)$.
    The start is random (``seed``): coefficients decaying as $1/l$, scaled into the
    limits. The best *feasible* point ever evaluated is returned, so stopping early (at
    ``max_iterations`` or ``max_seconds``) still gives a valid trajectory; stopping on time
    makes the result depend on the machine's speed, stopping on iterations does not.

    Parameters
    ----------
    model : RobotModel
    harmonics : int
        $L \ge 1$.
    period : float
        $T$ (s); $\omega_f = 2\pi/T$.
    seed : int
        Seed of the random start.
    samples : int, optional
        Instants $K$ per period in $W_b$ (default
        $\max(\lceil 4n/N\rceil, 4L + 2)$: four rows per parameter, and above the
        Nyquist rate of the highest harmonic).
    limits : JointLimits, optional
        Default ``model.limits``; speed and torque limits must be finite (URDFs that leave
        them at 0 need explicit ones).
    limit_fraction : float
        $f \in (0, 1]$, the share of every limit the trajectory may use (0.9 leaves
        room for tracking errors and model error).
    theta_full : array_like (n_full,), optional
        Parameters of the torque check (default nominal, no payload; pass one with the
        heaviest payload to keep headroom for it).
    start_at_rest : bool
        Impose $\dot q(0) = \ddot q(0) = 0$.
    max_iterations : int
        SLSQP iterations.
    max_seconds : float
        Wall-time cap.

    Returns
    -------
    ExcitationResult

    Raises
    ------
    SettingError
        Bad settings, missing limits, or no feasible start (gravity alone exceeding the torque
        limits at the middle of the ranges).
    """
    t_start = time.perf_counter()
    N = model.n_joints
    if isinstance(harmonics, bool) or int(harmonics) != harmonics or harmonics < 1:
        raise SettingError(f"harmonics must be an integer >= 1, got {harmonics!r}")
    L = int(harmonics)
    if not isinstance(period, (int, float)) or not 0 < period < math.inf:
        raise SettingError(f"period must be a finite number > 0 (s), got {period!r}")
    if samples is None:
        samples = max(math.ceil(4 * model.n_parameters / N), 4 * L + 2)
    if isinstance(samples, bool) or int(samples) != samples or samples * N < model.n_parameters:
        raise SettingError(
            f"samples must be an integer with samples * {N} >= {model.n_parameters} (the base "
            f"parameters), got {samples!r}"
        )
    K = int(samples)
    if not 0 < limit_fraction <= 1:
        raise SettingError(f"limit_fraction must be in (0, 1], got {limit_fraction!r}")
    for name, v in (("max_iterations", max_iterations), ("max_seconds", max_seconds)):
        if not (isinstance(v, (int, float)) and v > 0):
            raise SettingError(f"{name} must be > 0, got {v!r}")
    lim = model.limits if limits is None else limits
    if not isinstance(lim, JointLimits) or lim.lower.size != N:
        raise SettingError(f"limits must be a JointLimits with {N} joints")
    for field in ("velocity", "effort"):
        missing = [model.joint_names[j] for j in np.flatnonzero(~np.isfinite(getattr(lim, field)))]
        if missing:
            raise SettingError(
                f"joint(s) {', '.join(missing)} have no {field} limit (the URDF leaves it out or "
                f"at 0); pass limits=model.limits.replace({field}=...)"
            )
    theta = model.theta_full_nominal if theta_full is None else np.asarray(theta_full, float)
    if theta.shape != (model.n_full,):
        raise SettingError(f"theta_full must have {model.n_full} entries, got {theta.shape}")
    f = float(limit_fraction)
    w = 2 * math.pi / float(period)
    bounded = np.isfinite(lim.lower) & np.isfinite(lim.upper)
    mid = np.where(bounded, 0.5 * (lim.lower + lim.upper), 0.0)
    half = np.where(bounded, 0.5 * f * (lim.upper - lim.lower), np.inf)
    vmax = f * lim.velocity
    tau_max = f * lim.effort

    grid = np.arange(K) * (float(period) / K)
    # Positions and speeds are constrained on a grid twice as fine as the objective's (the
    # highest harmonic then has >= 8 points per cycle); the result is checked on one four
    # times as fine, where the report's limit_use comes from.
    fine = np.arange(2 * K) * (float(period) / (2 * K))
    dense = np.arange(4 * K) * (float(period) / (4 * K))
    prob = _Problem(model, grid, w, L, theta, tau_max, t_start + float(max_seconds))
    check = _Problem(model, dense, w, L, theta, tau_max, math.inf)

    # Linear constraints G x <= g: positions and speeds.
    nx = N * (1 + 2 * L)
    rows, rhs = [], []
    wl = w * np.arange(1, L + 1)
    Sf, Cf = np.sin(np.outer(fine, wl)), np.cos(np.outer(fine, wl))
    for j in range(N):
        ia = N + j * L + np.arange(L)
        ib = N + N * L + j * L + np.arange(L)
        P = np.zeros((fine.size, nx))  # rows: q_j at the grid instants
        P[:, j] = 1.0
        P[:, ia] = Sf / wl
        P[:, ib] = -Cf / wl
        V = np.zeros((fine.size, nx))
        V[:, ia] = Cf
        V[:, ib] = Sf
        if bounded[j]:
            rows += [P, -P]
            rhs += [np.full(fine.size, mid[j] + half[j]), np.full(fine.size, half[j] - mid[j])]
        rows += [V, -V]
        rhs += [np.full(fine.size, vmax[j])] * 2
    G, g = np.concatenate(rows), np.concatenate(rhs)
    E = np.zeros((2 * N, nx))
    for j in range(N):
        E[j, N + j * L : N + (j + 1) * L] = 1.0  # qd_j(0) = sum_l a_jl
        E[N + j, N + N * L + j * L : N + N * L + (j + 1) * L] = wl  # qdd_j(0)
    prob.linear = (G, g, E if start_at_rest else None)

    x0 = _feasible_start(prob, check, G, g, E if start_at_rest else None, mid, seed, N, L)
    cond0 = math.exp(prob.evaluate(x0)[0])  # also records x0 as the best feasible point

    constraints: list[dict[str, Any]] = [
        {"type": "ineq", "fun": lambda x: g - G @ x, "jac": lambda x: -G},
        {"type": "ineq", "fun": prob.torque_slack,
         "jac": lambda x: np.concatenate((-prob.jacobians(x)[1], prob.jacobians(x)[1]))},
    ]
    if start_at_rest:
        constraints.append({"type": "eq", "fun": lambda x: E @ x, "jac": lambda x: E})
    try:
        res = scipy.optimize.minimize(
            lambda x: prob.evaluate(x)[0], x0, jac=lambda x: prob.jacobians(x)[0],
            method="SLSQP", constraints=constraints,
            options={"maxiter": int(max_iterations), "ftol": 1e-6},
        )
        stopped = "converged" if res.success else (
            "max_iterations" if res.status == 9 else str(res.message))
    except _OutOfTime:
        stopped = "max_seconds"
    assert prob.best is not None  # x0 is feasible and was evaluated
    x = prob.best[1]
    q0, a, b = prob.unpack(x)
    traj = FourierTrajectory(base_frequency=w, q0=q0.copy(), a=a.copy(), b=b.copy())
    obj_fine, tau_fine = check.evaluate(x)
    q, qd, _ = check.motion(x)
    with np.errstate(invalid="ignore", divide="ignore"):
        pos_use = np.where(bounded, np.abs(q - mid).max(axis=0) / (0.5 * (lim.upper - lim.lower)),
                           0.0)
    use = {
        "position": float(pos_use.max()),
        "velocity": float((np.abs(qd).max(axis=0) / lim.velocity).max()),
        "torque": float((np.abs(tau_fine).max(axis=0) / lim.effort).max()),
    }
    return ExcitationResult(
        trajectory=traj,
        condition_number=float(math.exp(prob.best[0])),
        condition_number_dense=float(math.exp(obj_fine)),
        condition_number_initial=float(cond0),
        limit_use=use,
        evaluations=prob.evaluations,
        seconds=time.perf_counter() - t_start,
        stopped=stopped,
    )


def _feasible_start(prob: _Problem, check: _Problem, G: np.ndarray, g: np.ndarray,
                    E: np.ndarray | None, mid: np.ndarray, seed: int, N: int,
                    L: int) -> np.ndarray:
    """A random feasible point: decaying coefficients, projected on the rest conditions,
    scaled to half the position and speed room, then shrunk until the torques fit."""
    rng = np.random.default_rng(seed)
    ls = np.arange(1, L + 1)
    a = rng.standard_normal((N, L)) / ls
    b = rng.standard_normal((N, L)) / ls
    x = np.concatenate((mid, a.ravel(), b.ravel()))
    if E is not None:
        # Least-change projection onto E x = 0 (only coefficients are affected).
        x = x - E.T @ np.linalg.solve(E @ E.T, E @ x)
        x[:N] = mid
    # Scale each joint's motion so that every linear constraint has half its room left.
    q0 = x[:N].copy()
    motion = x.copy()
    motion[:N] = 0.0
    base = G @ np.concatenate((q0, np.zeros(x.size - N)))
    use = G @ motion
    room = g - base
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(use > 0, 0.5 * room / use, np.inf)
    scale = float(np.min(ratio))
    x = np.concatenate((q0, scale * motion[N:]))
    for _ in range(30):
        tau = check.evaluate(x)[1]
        if np.all(np.abs(tau) <= prob.tau_max):
            return x
        x = np.concatenate((q0, 0.7 * x[N:]))
    raise SettingError(
        "no feasible start: even a small motion about the middle of the joint ranges exceeds "
        "limit_fraction * effort limit; check the limits and theta_full"
    )
