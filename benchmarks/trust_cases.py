"""The generated cases of the trust suite (``benchmarks/trust.py``).

Every case is a record of regression samples :math:`y_k = A_k\\theta_k + e_k` made here
with NumPy from a fixed seed: ``A`` (N, m, n), ``y`` (N, m), the truth ``theta`` (N, n), a
box and a start. Four families of regressors:

* ``first_order``: :math:`x' = -a x + b u`, :math:`A = (-x, u)`, :math:`y = x'`;
* ``msd``: the README's mass-spring-damper :math:`q'' = -k q - c q' + b F`,
  :math:`A = (-q, -q', F)`, :math:`y = q''`;
* ``dc_motor``: :math:`\\omega' = K_t i - b\\omega - F_c\\,\\mathrm{sign}(\\omega)`
  (per unit inertia, as ``docs/tutorial.md``), :math:`A = (i, -\\omega, -\\mathrm{sign}\\,\\omega)`;
  ``stribeck``: an axis moved along a velocity profile :math:`v(t)`, torque
  :math:`\\tau = J v' + b v + F_c\\,\\mathrm{sign}\\,v + F_s e^{-(v/v_s)^2}\\mathrm{sign}\\,v`
  with :math:`v_s` known, :math:`\\theta = (J, b, F_c, F_s)`;
* ``random`` (filtered random signals, rotated so that the box-scaled information
  :math:`D A^\\top A D / N` of the whole record has a chosen condition number),
  ``poly`` (monomials :math:`1, x, \\dots, x^{n-1}` of a filtered signal) and
  ``two_mass`` (two coupled masses, two outputs).

The plant states are integrated with explicit Euler at the sample period; the output is
then computed from the sampled regressors and the truth, so the regression holds exactly
before noise and model error are added. Noise: white Gaussian at an SNR below the power
of each clean output (:func:`hopfield_id.simulation.noise_std_for_snr`), or AR(1)
(pole 0.95) scaled to the same SNR. Model error: an unmodelled term (a cubic spring, a
quadratic drag, ...) added to ``y`` with an RMS of a given fraction of the output's RMS.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import lfilter

from hopfield_id.signals import PRBS, Chirp, Multisine
from hopfield_id.simulation import noise_std_for_snr

__all__ = ["CASES", "Case", "build", "case_names"]

TONES = (0.13, 0.31, 0.57, 0.83, 1.19, 1.67, 2.3, 3.1)
"""Multisine frequencies in Hz: the first ``k`` are used for a ``k``-tone input."""


@dataclass(frozen=True)
class Case:
    """One generated record and what it stands for.

    Attributes
    ----------
    name, family, description : str
    tags : tuple of str
        Requirement groups it covers (``input``, ``friction``, ``noise``, ``model_error``,
        ``ramp``, ``abrupt``, ``box_excludes_truth``, ``conditioning``, ``outputs``).
    t, A, y, theta : ndarray
        Times (N,), regressors (N, m, n), measured outputs (N, m), truth (N, n).
    lower, upper, theta0 : ndarray (n,)
    sample_period : float
    changes : tuple of float
        Times of abrupt changes.
    ramp : (float, float) or None
        Start and end of a ramp of the truth.
    noise : str
        ``none``, ``20 dB`` ... or ``AR(1) 30 dB``.
    model_error : float
        RMS of the unmodelled term over the RMS of the output (0: none).
    clean_y : ndarray
        The outputs before noise (for Monte-Carlo re-draws of the noise).
    noise_spec : tuple
        ``(kind, snr_db)`` to re-draw the noise with another seed.
    """

    name: str
    family: str
    description: str
    tags: tuple[str, ...]
    t: np.ndarray
    A: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    theta0: np.ndarray
    sample_period: float
    changes: tuple[float, ...] = ()
    ramp: tuple[float, float] | None = None
    noise: str = "none"
    model_error: float = 0.0
    clean_y: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))
    noise_spec: tuple[str, float | None] = ("none", None)

    @property
    def n(self) -> int:
        """Number of parameters."""
        return self.A.shape[2]

    @property
    def m(self) -> int:
        """Outputs per sample."""
        return self.A.shape[1]

    @property
    def width(self) -> np.ndarray:
        """Box widths."""
        return self.upper - self.lower

    @property
    def constant(self) -> bool:
        """True when the truth never moves."""
        return not self.changes and self.ramp is None

    @property
    def truth_in_box(self) -> bool:
        """True when the truth stays in the closed box."""
        return bool(np.all((self.theta >= self.lower) & (self.theta <= self.upper)))

    def box_condition(self) -> float:
        """Condition number of the box-scaled information :math:`D A^\\top A D` of the
        whole record (``D`` the half widths)."""
        flat = (self.A * (0.5 * self.width)).reshape(-1, self.n)
        ev = np.linalg.eigvalsh(flat.T @ flat)
        return float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf")

    def redraw(self, seed: int) -> np.ndarray:
        """The outputs with the noise drawn again from ``seed`` (same kind and SNR)."""
        return self.clean_y + _noise(self.clean_y, *self.noise_spec, seed)


# -- signals ---------------------------------------------------------------------------


def excitation(kind: str, t: np.ndarray, amplitude: float = 1.0) -> np.ndarray:
    """Input signal ``kind`` at ``t``: ``ms<k>`` (Schroeder multisine of the first ``k``
    of :data:`TONES`), ``prbs`` (order 9, 0.05 s clock, repeated) or ``chirp`` (linear,
    0.1-3 Hz over 10 s, repeated)."""
    if kind.startswith("ms"):
        k = int(kind[2:])
        return Multisine(frequencies=TONES[:k], amplitudes=amplitude / np.sqrt(k))(t)
    if kind == "prbs":
        sig = PRBS(order=9, clock_period=0.05, amplitude=amplitude, periods=1)
        return sig(np.mod(t, sig.duration))
    if kind == "chirp":
        return Chirp(f0=0.1, f1=3.0, duration=10.0, amplitude=amplitude)(np.mod(t, 10.0))
    raise ValueError(f"unknown excitation {kind!r}")


def filtered_noise(rng: np.random.Generator, N: int, h: float, columns: int,
                   band: tuple[float, float] = (0.3, 3.0)) -> np.ndarray:
    """``columns`` white Gaussian signals through first-order low-pass filters of random
    cut-off frequencies in ``band`` (Hz), each scaled to unit RMS: (N, columns)."""
    out = np.empty((N, columns))
    for j in range(columns):
        fc = np.exp(rng.uniform(np.log(band[0]), np.log(band[1])))
        a = np.exp(-2 * np.pi * fc * h)
        x = lfilter([1.0 - a], [1.0, -a], rng.standard_normal(N + 2000))[2000:]
        out[:, j] = x / np.sqrt(np.mean(x**2))
    return out


def _noise(y: np.ndarray, kind: str, snr: float | None, seed: int) -> np.ndarray:
    """Noise for clean outputs ``y`` (N, m): ``none``, ``white`` or ``ar1`` at ``snr`` dB."""
    if kind == "none" or snr is None:
        return np.zeros_like(y)
    rng = np.random.default_rng(10_000 + seed)
    e = np.empty_like(y)
    for i in range(y.shape[1]):
        w = rng.standard_normal(y.shape[0])
        if kind == "ar1":
            w = lfilter([1.0], [1.0, -0.95], w)
        elif kind != "white":
            raise ValueError(f"unknown noise {kind!r}")
        e[:, i] = w / np.sqrt(np.mean(w**2)) * noise_std_for_snr(y[:, i], snr)
    return e


def schedule(t: np.ndarray, values: list[np.ndarray], changes: tuple[float, ...],
             ramp: tuple[float, float, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Piecewise-constant truth (``values[i]`` from ``changes[i-1]`` on), or a ramp
    ``(start, end, before, after)``: (N, n)."""
    if ramp is not None:
        start, end, before, after = ramp
        w = np.clip((t - start) / (end - start), 0.0, 1.0)[:, None]
        return before + w * (after - before)
    idx = np.searchsorted(np.asarray(changes), t, side="right")
    return np.asarray(values)[idx]


def _step(value: float, delta: float, lo: float, hi: float) -> float:
    """``value + delta``, or ``value - delta`` where the first would leave [lo, hi]."""
    return value + delta if lo <= value + delta <= hi else value - delta


def _moves(base: np.ndarray, lo: np.ndarray, hi: np.ndarray,
           jumps: tuple[tuple[float, int, float], ...],
           ramp: tuple[float, float, int, float] | None
           ) -> tuple[list[np.ndarray], tuple[float, ...],
                      tuple[float, float, np.ndarray, np.ndarray] | None]:
    """Segment values and change times of ``jumps``, and the ramp of ``ramp`` (sizes in
    fractions of the box width, the sign flipped where the move would leave the box)."""
    width = hi - lo
    values = [base]
    for _, j, frac in jumps:
        nxt = values[-1].copy()
        nxt[j] = _step(nxt[j], frac * width[j], lo[j], hi[j])
        values.append(nxt)
    changes = tuple(c for c, _, _ in jumps)
    ramp_spec = None
    if ramp is not None:
        start, end, j, frac = ramp
        after = base.copy()
        after[j] = _step(after[j], frac * width[j], lo[j], hi[j])
        ramp_spec = (start, end, base, after)
    return values, changes, ramp_spec


# -- regressor families ------------------------------------------------------------------


def _first_order(t: np.ndarray, theta: np.ndarray, u: np.ndarray, h: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros(t.size)
    for k in range(t.size - 1):
        x[k + 1] = x[k] + h * (-theta[k, 0] * x[k] + theta[k, 1] * u[k])
    A = np.stack([-x, u], axis=-1)[:, None, :]
    return A, x**3


def _msd(t: np.ndarray, theta: np.ndarray, u: np.ndarray, h: float
         ) -> tuple[np.ndarray, np.ndarray]:
    q = np.zeros(t.size)
    v = np.zeros(t.size)
    for k in range(t.size - 1):
        acc = -theta[k, 0] * q[k] - theta[k, 1] * v[k] + theta[k, 2] * u[k]
        v[k + 1] = v[k] + h * acc
        q[k + 1] = q[k] + h * v[k + 1]
    A = np.stack([-q, -v, u], axis=-1)[:, None, :]
    return A, -q**3


def _dc_motor(t: np.ndarray, theta: np.ndarray, u: np.ndarray, h: float
              ) -> tuple[np.ndarray, np.ndarray]:
    w = np.zeros(t.size)
    for k in range(t.size - 1):
        acc = theta[k, 0] * u[k] - theta[k, 1] * w[k] - theta[k, 2] * np.sign(w[k])
        w[k + 1] = w[k] + h * acc
    A = np.stack([u, -w, -np.sign(w)], axis=-1)[:, None, :]
    return A, -w * np.abs(w)


def _stribeck(t: np.ndarray, theta: np.ndarray, u: np.ndarray, h: float
              ) -> tuple[np.ndarray, np.ndarray]:
    v = u
    a = np.gradient(v, h)
    s = np.sign(v)
    A = np.stack([a, v, s, np.exp(-(v / 0.1) ** 2) * s], axis=-1)[:, None, :]
    return A, v * np.abs(v)


def _two_mass(t: np.ndarray, theta: np.ndarray, u: np.ndarray, h: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """q1'' = -k (q1 - q2) - c1 q1' + b F, q2'' = k (q1 - q2) - c2 q2'; theta = (k, c1, c2, b)."""
    q = np.zeros((t.size, 2))
    v = np.zeros((t.size, 2))
    for k in range(t.size - 1):
        kk, c1, c2, b = theta[k]
        d = q[k, 0] - q[k, 1]
        acc = np.array([-kk * d - c1 * v[k, 0] + b * u[k], kk * d - c2 * v[k, 1]])
        v[k + 1] = v[k] + h * acc
        q[k + 1] = q[k] + h * v[k + 1]
    d = q[:, 0] - q[:, 1]
    z = np.zeros(t.size)
    A = np.stack([np.stack([-d, -v[:, 0], z, u], axis=-1),
                  np.stack([d, z, -v[:, 1], z], axis=-1)], axis=1)
    return A, np.stack([-d**3, d**3], axis=-1)


PLANTS: dict[str, Callable[..., tuple[np.ndarray, np.ndarray]]] = {
    "first_order": _first_order, "msd": _msd, "dc_motor": _dc_motor,
    "stribeck": _stribeck, "two_mass": _two_mass,
}

BOXES: dict[str, tuple[list[float], list[float], list[float]]] = {
    # lower, upper, nominal (the start)
    "first_order": ([0.2, 0.5], [5.0, 5.0], [1.0, 1.0]),
    "msd": ([1.0, 0.0, 0.2], [10.0, 2.0, 3.0], [4.0, 0.5, 1.0]),
    "dc_motor": ([1.0, 0.5, 0.0], [10.0, 5.0, 20.0], [4.0, 1.0, 5.0]),
    "stribeck": ([0.05, 0.0, 0.0, 0.0], [1.0, 2.0, 2.0, 2.0], [0.3, 0.5, 0.5, 0.5]),
    "two_mass": ([1.0, 0.0, 0.0, 0.2], [10.0, 2.0, 2.0, 3.0], [4.0, 0.5, 0.5, 1.0]),
}

TRUTH: dict[str, list[float]] = {
    "first_order": [2.0, 1.5], "msd": [5.0, 0.8, 1.5], "dc_motor": [5.0, 2.0, 10.0],
    "stribeck": [0.4, 0.6, 0.8, 0.4], "two_mass": [5.0, 0.8, 0.4, 1.5],
}

INPUT_AMPLITUDE = {"first_order": 2.0, "msd": 2.0, "dc_motor": 8.0, "stribeck": 1.0,
                   "two_mass": 2.0}


def _finish(name: str, family: str, description: str, tags: tuple[str, ...], t: np.ndarray,
            A: np.ndarray, theta: np.ndarray, lower: Any, upper: Any, theta0: Any,
            h: float, unmodelled: np.ndarray | None, *, noise: str = "none",
            snr: float | None = None, model_error: float = 0.0, seed: int = 0,
            changes: tuple[float, ...] = (), ramp: tuple[float, float] | None = None,
            A_measured: np.ndarray | None = None) -> Case:
    y = np.einsum("kmn,kn->km", A, theta)
    if model_error > 0.0:
        g = unmodelled.reshape(y.shape)
        for i in range(y.shape[1]):
            rms_g = np.sqrt(np.mean(g[:, i] ** 2))
            if rms_g > 0:
                y[:, i] += model_error * np.sqrt(np.mean(y[:, i] ** 2)) * g[:, i] / rms_g
    label = "none" if noise == "none" else \
        (f"{snr:g} dB" if noise == "white" else f"AR(1) {snr:g} dB")
    if A_measured is not None:
        A = A_measured
    return Case(name=name, family=family, description=description, tags=tags, t=t, A=A,
                y=y + _noise(y, noise, snr, seed), theta=theta,
                lower=np.asarray(lower, float), upper=np.asarray(upper, float),
                theta0=np.asarray(theta0, float), sample_period=h, changes=changes,
                ramp=ramp, noise=label, model_error=model_error, clean_y=y,
                noise_spec=(noise, snr))


def plant_case(name: str, family: str, description: str, tags: tuple[str, ...], *,
               h: float, t_end: float, excite: str = "ms4", noise: str = "none",
               snr: float | None = None, model_error: float = 0.0,
               jumps: tuple[tuple[float, int, float], ...] = (),
               ramp: tuple[float, float, int, float] | None = None,
               truth: list[float] | None = None, speed_snr: float | None = None,
               seed: int = 0) -> Case:
    """A plant of :data:`PLANTS` with truth :data:`TRUTH` (or ``truth``); ``jumps``:
    ``(time, parameter, change in fractions of its box width)`` each; ``ramp``:
    ``(start, end, parameter, change in fractions of the box width)``; ``speed_snr``
    (``dc_motor`` only): the regressors are built from the speed measured with white
    noise at that SNR (errors in variables: -w and -sign(w) of the noisy speed)."""
    lo, hi, nominal = (np.asarray(v, float) for v in BOXES[family])
    t = np.arange(round(t_end / h) + 1) * h
    base = np.asarray(TRUTH[family] if truth is None else truth, float)
    values, changes, ramp_spec = _moves(base, lo, hi, jumps, ramp)
    theta = schedule(t, values, changes, ramp_spec)
    u = excitation(excite, t + 0.37 * seed, INPUT_AMPLITUDE[family])
    A, g = PLANTS[family](t, theta, u, h)
    A_measured = None
    if speed_snr is not None:
        w = -A[:, 0, 1]
        w_m = w + _noise(w[:, None], "white", speed_snr, seed + 1)[:, 0]
        A_measured = A.copy()
        A_measured[:, 0, 1] = -w_m
        A_measured[:, 0, 2] = -np.sign(w_m)
    return _finish(name, family, description, tags, t, A, theta, lo, hi, nominal, h, g,
                   noise=noise, snr=snr, model_error=model_error, seed=seed,
                   changes=changes, ramp=None if ramp is None else (ramp[0], ramp[1]),
                   A_measured=A_measured)


def random_case(name: str, description: str, tags: tuple[str, ...], *, n: int, m: int = 1,
                cond: float = 1.0, h: float = 1e-2, t_end: float = 40.0,
                poly: bool = False, noise: str = "none", snr: float | None = None,
                jumps: tuple[tuple[float, int, float], ...] = (),
                ramp: tuple[float, float, int, float] | None = None,
                outside: int | None = None, seed: int = 0) -> Case:
    """A random regression: boxes of widths 1e-2..1e2, truth uniform in the inner 80 %
    (or ``outside``: that parameter 10 % of its width above the box), start at the
    centre. ``poly``: monomials of one filtered signal; otherwise filtered random signals
    rotated to box-scaled condition number ``cond``."""
    rng = np.random.default_rng(seed)
    N = round(t_end / h) + 1
    t = np.arange(N) * h
    width = 10.0 ** rng.uniform(-2, 2, n)
    lower = rng.uniform(-1, 1, n) * width
    upper = lower + width
    base = lower + width * rng.uniform(0.1, 0.9, n)
    if outside is not None:
        base[outside] = upper[outside] + 0.1 * width[outside]
    lo, hi = lower, upper
    d = 0.5 * width
    if poly:
        x = filtered_noise(rng, N * m, h, 1, (0.2, 1.0))[:, 0]
        x = np.clip(x / 2.0, -1.0, 1.0)
        S = np.stack([x**j for j in range(n)], axis=-1)
    else:
        X = filtered_noise(rng, N * m, h, n)
        L = np.linalg.cholesky(X.T @ X / X.shape[0])
        Z = np.linalg.solve(L, X.T).T
        U = np.linalg.qr(rng.standard_normal((n, n)))[0]
        V = np.linalg.qr(rng.standard_normal((n, n)))[0]
        sv = np.logspace(0.0, -0.5 * np.log10(cond), n)
        S = Z @ U @ np.diag(sv) @ V.T
    A = (S / d).reshape(N, m, n)
    values, changes, ramp_spec = _moves(base, lo, hi, jumps, ramp)
    theta = schedule(t, values, changes, ramp_spec)
    family = "poly" if poly else "random"
    return _finish(name, family, description, tags, t, A, theta, lower, upper,
                   lower + d, h, None, noise=noise, snr=snr, seed=seed, changes=changes,
                   ramp=None if ramp is None else (ramp[0], ramp[1]))


# -- the cases ---------------------------------------------------------------------------


def _specs() -> list[tuple[str, Callable[[], Case]]]:
    P, R = plant_case, random_case
    W30 = {"noise": "white", "snr": 30.0}
    specs: list[tuple[str, Callable[[], Case]]] = []

    def add(name: str, fn: Callable[..., Case], *args: Any, **kw: Any) -> None:
        specs.append((name, lambda: fn(name, *args, **kw)))

    # Inputs: 1-8 tones, PRBS, chirp (constant parameters, 30 dB).
    add("fo_ms1_30dB", P, "first_order", "first-order plant, one tone", ("input", "noise"),
        h=1e-3, t_end=30.0, excite="ms1", **W30)
    for k in (2, 4, 8):
        add(f"msd_ms{k}_30dB", P, "msd", f"mass-spring-damper, {k} tones",
            ("input", "noise"), h=1e-3, t_end=30.0, excite=f"ms{k}", **W30)
    add("msd_prbs_30dB", P, "msd", "mass-spring-damper, PRBS", ("input", "noise"),
        h=1e-3, t_end=30.0, excite="prbs", **W30)
    add("msd_chirp_30dB", P, "msd", "mass-spring-damper, chirp", ("input", "noise"),
        h=1e-3, t_end=30.0, excite="chirp", **W30)
    # Noise on the msd: free, 20/30/40 dB white, AR(1).
    add("msd_free", P, "msd", "mass-spring-damper, noise free", ("noise",),
        h=1e-3, t_end=30.0)
    for snr in (20.0, 40.0):
        add(f"msd_{snr:g}dB", P, "msd", f"mass-spring-damper, {snr:g} dB", ("noise",),
            h=1e-3, t_end=30.0, noise="white", snr=snr)
    add("msd_ar1_30dB", P, "msd", "mass-spring-damper, coloured noise", ("noise",),
        h=1e-3, t_end=30.0, noise="ar1", snr=30.0)
    # Friction: Coulomb (DC motor) and Stribeck.
    add("motor_coulomb_free", P, "dc_motor", "DC motor with Coulomb friction",
        ("friction",), h=1e-3, t_end=30.0)
    for snr in (20.0, 30.0, 40.0):
        add(f"motor_coulomb_{snr:g}dB", P, "dc_motor",
            f"DC motor with Coulomb friction, {snr:g} dB", ("friction", "noise"),
            h=1e-3, t_end=30.0, noise="white", snr=snr)
    add("motor_coulomb_ar1", P, "dc_motor", "DC motor, coloured noise",
        ("friction", "noise"), h=1e-3, t_end=30.0, noise="ar1", snr=30.0)
    add("motor_coulomb_eiv_30dB", P, "dc_motor",
        "DC motor, 30 dB on the speed in the regressors too", ("friction", "noise"),
        h=1e-3, t_end=30.0, speed_snr=30.0, **W30)
    add("motor_coulomb_prbs_30dB", P, "dc_motor", "DC motor, PRBS current",
        ("friction", "input"), h=1e-3, t_end=30.0, excite="prbs", **W30)
    add("stribeck_30dB", P, "stribeck", "axis with Stribeck friction",
        ("friction", "noise"), h=2e-3, t_end=30.0, excite="ms4", **W30)
    add("stribeck_chirp_40dB", P, "stribeck", "Stribeck axis, chirp velocity",
        ("friction", "input"), h=2e-3, t_end=30.0, excite="chirp", noise="white",
        snr=40.0)
    # Model error: an unmodelled term of 1-10 % of the output.
    for pct in (1, 5, 10):
        add(f"msd_moderr{pct}_30dB", P, "msd", f"unmodelled cubic spring, {pct} %",
            ("model_error",), h=1e-3, t_end=30.0, model_error=pct / 100, **W30)
    add("motor_moderr5_30dB", P, "dc_motor", "unmodelled quadratic drag, 5 %",
        ("model_error", "friction"), h=1e-3, t_end=30.0, model_error=0.05, **W30)
    add("fo_moderr10_free", P, "first_order", "unmodelled cubic term, 10 %",
        ("model_error",), h=1e-3, t_end=30.0, excite="ms2", model_error=0.10)
    # Ramps: one parameter across half its box over 40 s.
    add("msd_ramp_k_free", P, "msd", "k ramps half its box over 40 s", ("ramp",),
        h=2e-3, t_end=70.0, ramp=(10.0, 50.0, 0, 0.5))
    add("msd_ramp_k_30dB", P, "msd", "k ramps half its box, 30 dB", ("ramp", "noise"),
        h=2e-3, t_end=70.0, ramp=(10.0, 50.0, 0, 0.5), **W30)
    add("motor_ramp_b_30dB", P, "dc_motor", "motor b ramps half its box, 30 dB",
        ("ramp", "friction"), h=2e-3, t_end=70.0, ramp=(10.0, 50.0, 1, -0.4), **W30)
    add("random6_ramp_30dB", R, "n = 6, parameter 2 ramps half its box", ("ramp",),
        n=6, cond=10.0, h=1e-2, t_end=70.0, ramp=(10.0, 50.0, 2, 0.5), seed=6, **W30)
    # Abrupt changes of 5-50 % of the box at a known time.
    for pct in (5, 10, 25, 50):
        add(f"msd_jump{pct}_free", P, "msd", f"b jumps {pct} % of its box at 20 s",
            ("abrupt",), h=1e-3, t_end=40.0, jumps=((20.0, 2, -pct / 100),))
    for pct in (5, 25):
        add(f"msd_jump{pct}_30dB", P, "msd", f"b jumps {pct} % of its box, 30 dB",
            ("abrupt", "noise"), h=1e-3, t_end=40.0, jumps=((20.0, 2, -pct / 100),), **W30)
    add("msd_jump10_40dB_2changes", P, "msd", "k +10 % at 15 s, c -25 % at 30 s",
        ("abrupt",), h=1e-3, t_end=45.0, jumps=((15.0, 0, 0.10), (30.0, 1, -0.25)),
        noise="white", snr=40.0)
    add("motor_jump_Fc_30dB", P, "dc_motor", "Coulomb level jumps 10 % at 15 s",
        ("abrupt", "friction"), h=1e-3, t_end=30.0, jumps=((15.0, 2, 0.10),), **W30)
    add("stribeck_jump_free", P, "stribeck", "Stribeck level jumps 10 % at 15 s",
        ("abrupt", "friction"), h=2e-3, t_end=30.0, jumps=((15.0, 3, -0.10),))
    add("random10_jump_30dB", R, "n = 10, one parameter jumps 20 %", ("abrupt",),
        n=10, cond=100.0, h=1e-2, t_end=40.0, jumps=((20.0, 4, 0.2),), seed=10, **W30)
    add("two_mass_jump_30dB", P, "two_mass", "two masses, k jumps 10 %",
        ("abrupt", "outputs"), h=1e-3, t_end=30.0, jumps=((15.0, 0, 0.10),), **W30)
    # Box excluding the truth.
    add("msd_outside_free", P, "msd", "true k = 11 above the box [1, 10]",
        ("box_excludes_truth",), h=1e-3, t_end=30.0, truth=[11.0, 0.8, 1.5])
    add("msd_outside_30dB", P, "msd", "true k = 11 above the box, 30 dB",
        ("box_excludes_truth",), h=1e-3, t_end=30.0, truth=[11.0, 0.8, 1.5], **W30)
    add("random4_outside_30dB", R, "n = 4, one parameter 10 % above the box",
        ("box_excludes_truth",), n=4, cond=10.0, h=1e-2, t_end=40.0, outside=1, seed=4,
        **W30)
    # Conditioning and size.
    add("random2_cond1_free", R, "n = 2, cond 1", ("conditioning",), n=2, cond=1.0,
        h=1e-2, t_end=30.0, seed=2)
    add("random2_cond1_20dB", R, "n = 2, cond 1, 20 dB", ("conditioning", "noise"), n=2,
        cond=1.0, h=1e-2, t_end=30.0, noise="white", snr=20.0, seed=2)
    for cond in (1e2, 1e4):
        tag = f"{cond:.0e}".replace("e+0", "e")
        add(f"random6_cond{tag}_30dB", R, f"n = 6, cond {cond:g}", ("conditioning",), n=6,
            cond=cond, h=1e-2, t_end=40.0, seed=61, **W30)
    add("random6_cond1e4_free", R, "n = 6, cond 1e4, noise free", ("conditioning",), n=6,
        cond=1e4, h=1e-2, t_end=40.0, seed=62)
    add("random20_cond1e3_30dB", R, "n = 20, cond 1e3", ("conditioning",), n=20,
        cond=1e3, h=1e-2, t_end=40.0, seed=20, **W30)
    add("random50_cond10_40dB", R, "n = 50, cond 10", ("conditioning",), n=50, cond=10.0,
        h=1e-2, t_end=40.0, noise="white", snr=40.0, seed=50)
    add("random100_m3_cond10_30dB", R, "n = 100, three outputs", ("conditioning", "outputs"),
        n=100, m=3, cond=10.0, h=1e-2, t_end=30.0, seed=100, **W30)
    add("poly4_30dB", R, "monomials 1..x^3", ("conditioning",), n=4, poly=True, h=5e-3,
        t_end=40.0, seed=44, **W30)
    add("poly6_free", R, "monomials 1..x^5, noise free", ("conditioning",), n=6, poly=True,
        h=5e-3, t_end=40.0, seed=46)
    # Several outputs.
    add("two_mass_30dB", P, "two_mass", "two masses, two outputs", ("outputs",), h=1e-3,
        t_end=30.0, **W30)
    add("random12_m3_cond1e2_30dB", R, "n = 12, three outputs", ("outputs",), n=12, m=3,
        cond=100.0, h=1e-2, t_end=40.0, seed=12, **W30)
    add("random8_m2_jump_free", R, "n = 8, two outputs, jump 10 %", ("outputs", "abrupt"),
        n=8, m=2, cond=30.0, h=1e-2, t_end=40.0, jumps=((20.0, 0, -0.1),), seed=8)
    return specs


CASES: tuple[str, ...] = tuple(name for name, _ in _specs())


def case_names() -> tuple[str, ...]:
    """Names of every case, in the suite's order."""
    return CASES


def build(name: str) -> Case:
    """Generate the case ``name`` (deterministic)."""
    for n, make in _specs():
        if n == name:
            return make()
    raise KeyError(f"no trust case {name!r}")
