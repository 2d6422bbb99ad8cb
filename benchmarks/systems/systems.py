"""The benchmark systems of issue 13: twelve estimation problems with abrupt changes.

Each :class:`System` builds a *clean* record for a seed (the seed moves the excitation's
phases, so tuning on seed 1 and evaluating on seed 0 are different records); the noise is
added afterwards by :func:`measure`, the suite's one measurement step. Two kinds:

* ``plant``: a gray-box model (:class:`hopfield_id.model.GrayBoxModel`) integrated with
  :func:`hopfield_id.simulation.simulate_plant`; the estimators see the regression
  built from the *measured* signals, so at 30 dB the noise is in the regressor as well as in
  the output (errors in variables, as on a real test bench).
* ``regression``: a direct generator of :math:`(A, y)` where a plant is not the point
  (a chosen conditioning, a hundred parameters, an inverse-dynamics trajectory); the noise
  is on :math:`y` only.

All parameters are piecewise constant (``changes`` are the switching times) and inside
the box. ``theta0`` (the start of every estimator) is the box centre unless stated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from hopfield_id.model.graybox import GrayBoxModel
from hopfield_id.model.parameters import Parameter, ParameterBox
from hopfield_id.signals import Multisine, PiecewiseConstant
from hopfield_id.simulation.plant import PlantRecord, simulate_plant

__all__ = ["SYSTEMS", "RegressionRecord", "System"]


@dataclass(frozen=True)
class RegressionRecord:
    """A directly generated regression record: clean samples and the truth."""

    t: np.ndarray
    A: np.ndarray  # (N, m, n)
    y: np.ndarray  # (N, m), noise free
    theta: np.ndarray  # (N, n)


@dataclass(frozen=True)
class System:
    """One benchmark problem.

    Attributes
    ----------
    name, description : str
    kind : {"plant", "regression"}
    covers : tuple of str
        Which requirement of the suite it stands for.
    names : tuple of str
        Parameter names.
    lower, upper : ndarray
        The box.
    sample_period, t_end : float
    changes : tuple of float
        Times of the abrupt parameter changes (segment boundaries).
    build : callable
        ``build(seed, t_end) -> PlantRecord | RegressionRecord`` (clean).
    """

    name: str
    description: str
    kind: str
    covers: tuple[str, ...]
    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    sample_period: float
    t_end: float
    changes: tuple[float, ...]
    build: Callable[[int, float], PlantRecord | RegressionRecord] = field(repr=False)
    theta0: np.ndarray | None = None
    n_outputs: int = 1

    @property
    def n(self) -> int:
        return int(self.lower.size)

    @property
    def box(self) -> ParameterBox:
        """The box (with ``theta_nominal`` and ``n_parameters``, the interface
        :func:`hopfield_id.estimators.recommended_estimator` expects of a model)."""
        return ParameterBox(lower=self.lower, upper=self.upper)

    @property
    def theta_nominal(self) -> np.ndarray:
        return 0.5 * (self.lower + self.upper) if self.theta0 is None else self.theta0

    @property
    def n_parameters(self) -> int:
        return self.n


def _phase_shift(seed: int, period: float = 10.0) -> float:
    """A seed-dependent time shift of the excitation (seed 0 -> no shift)."""
    return 0.0 if seed == 0 else float(np.random.default_rng(1000 + seed).uniform(0, period))


def _shifted(sig: Callable, dt: float) -> Callable:
    def f(t):
        return sig(np.asarray(t, dtype=float) + dt)
    return f


def _scaled_changes(changes: tuple[float, ...], t_end: float, full: float) -> tuple[float, ...]:
    return tuple(c * t_end / full for c in changes)


def _plant_system(
    name: str, description: str, covers: tuple[str, ...], model_fn: Callable[[], GrayBoxModel],
    values: list[list[float]], changes: tuple[float, ...], inputs: dict[str, Multisine],
    x0: list[float], t_end: float, sample_period: float, theta0: list[float] | None = None,
    input_window: Callable[[np.ndarray], np.ndarray] | None = None,
) -> System:
    model = model_fn()
    lower = model.box.lower.copy()
    upper = model.box.upper.copy()

    def build(seed: int, horizon: float) -> PlantRecord:
        ch = _scaled_changes(changes, horizon, t_end)
        shift = _phase_shift(seed)
        sigs = {}
        for u, sig in inputs.items():
            base = _shifted(sig, shift)
            if input_window is not None:
                def windowed(t, base=base):
                    t = np.asarray(t, dtype=float)
                    return base(t) * input_window(t * t_end / horizon)
                sigs[u] = windowed
            else:
                sigs[u] = base
        truth = PiecewiseConstant(times=ch, values=tuple(tuple(v) for v in values))
        return simulate_plant(model, theta=truth, inputs=sigs, x0=x0, t_end=horizon,
                              sample_period=sample_period, rtol=1e-10, atol=1e-12)

    return System(name, description, "plant", covers, model.parameter_names, lower, upper,
                  sample_period, t_end, changes, build,
                  None if theta0 is None else np.asarray(theta0, dtype=float),
                  n_outputs=len(model.regressed))


def _regression_system(
    name: str, description: str, covers: tuple[str, ...], names: tuple[str, ...],
    lower: list[float], upper: list[float], values: list[list[float]],
    changes: tuple[float, ...], regressor: Callable[[np.ndarray, int], np.ndarray],
    t_end: float, sample_period: float, n_outputs: int = 1,
) -> System:
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)

    def build(seed: int, horizon: float) -> RegressionRecord:
        ch = _scaled_changes(changes, horizon, t_end)
        N = int(np.floor(horizon / sample_period + 1e-9)) + 1
        t = np.arange(N) * sample_period
        A = regressor(t + _phase_shift(seed), seed)
        theta = PiecewiseConstant(times=ch, values=tuple(tuple(v) for v in values))(t)
        y = np.einsum("kmn,kn->km", A, theta)
        return RegressionRecord(t, np.ascontiguousarray(A), y, theta)

    return System(name, description, "regression", covers, names, lo, hi, sample_period,
                  t_end, changes, build, n_outputs=n_outputs)


# -- plants -------------------------------------------------------------------------------

def _msd(c_lower: float = 0.0) -> GrayBoxModel:
    q, qd, F, k, c, b = sp.symbols("q qdot F k c b")
    return GrayBoxModel(
        name="msd", states=["q", "qdot"], inputs=["F"],
        parameters=[Parameter("k", nominal=5.5, lower=1.0, upper=10.0),
                    Parameter("c", nominal=1.0, lower=c_lower, upper=2.0),
                    Parameter("b", nominal=1.6, lower=0.2, upper=3.0)],
        equations={"q": qd, "qdot": -k * q - c * qd + b * F})


def _bilinear() -> GrayBoxModel:
    x1, x2, u1, u2, a1, b1, a2, b2 = sp.symbols("x1 x2 u1 u2 a1 b1 a2 b2")
    return GrayBoxModel(
        name="bilinear", states=["x1", "x2"], inputs=["u1", "u2"],
        parameters=[Parameter("a1", nominal=1.75, lower=0.5, upper=3.0),
                    Parameter("b1", nominal=0.0, lower=-1.0, upper=1.0),
                    Parameter("a2", nominal=1.75, lower=0.5, upper=3.0),
                    Parameter("b2", nominal=0.0, lower=-1.0, upper=1.0)],
        equations={"x1": -a1 * x1 + b1 * x1 * x2 + u1, "x2": -a2 * x2 + b2 * x1 * x2 + u2})


def _stiff() -> GrayBoxModel:
    # A slow tank fed by a fast actuator: time constants ~1 s and ~3 ms (ratio ~300).
    x1, x2, u, a, g, p, kin = sp.symbols("x1 x2 u a g p kin")
    return GrayBoxModel(
        name="stiff", states=["x1", "x2"], inputs=["u"],
        parameters=[Parameter("a", nominal=1.1, lower=0.2, upper=2.0),
                    Parameter("g", nominal=25.0, lower=0.0, upper=50.0),
                    Parameter("p", nominal=300.0, lower=100.0, upper=500.0),
                    Parameter("kin", nominal=550.0, lower=100.0, upper=1000.0)],
        equations={"x1": -a * x1 + g * x2, "x2": -p * x2 + kin * u})


def _chain7() -> GrayBoxModel:
    # Seven unit masses in a chain fixed to a wall; spring k_i and damper c_i between
    # mass i-1 and mass i (mass 0 is the wall); forces on masses 2 and 7. The sensors
    # measure what the springs see: elongations e_i = q_i - q_(i-1), relative velocities
    # w_i = v_i - v_(i-1) and their rates (7 outputs, 14 parameters). (Measuring absolute
    # positions instead would bury the small relative motions in the noise at 30 dB.)
    nm = 7
    e = sp.symbols(f"e1:{nm + 1}")
    w = sp.symbols(f"w1:{nm + 1}")
    F2, F7 = sp.symbols("F2 F7")
    ks = sp.symbols(f"k1:{nm + 1}")
    cs = sp.symbols(f"c1:{nm + 1}")
    acc = []
    for i in range(nm):
        f = -ks[i] * e[i] - cs[i] * w[i]
        if i + 1 < nm:
            f += ks[i + 1] * e[i + 1] + cs[i + 1] * w[i + 1]
        if i == 1:
            f += F2
        if i == nm - 1:
            f += F7
        acc.append(f)
    eq = {}
    for i in range(nm):
        eq[str(e[i])] = w[i]
        eq[str(w[i])] = acc[i] - (acc[i - 1] if i > 0 else 0)
    params = [Parameter(f"k{i + 1}", nominal=110.0, lower=20.0, upper=200.0) for i in range(nm)]
    params += [Parameter(f"c{i + 1}", nominal=1.0, lower=0.0, upper=2.0) for i in range(nm)]
    states = [str(x) for pair in zip(e, w, strict=True) for x in pair]
    return GrayBoxModel(name="chain7", states=states, inputs=["F2", "F7"], parameters=params,
                        equations=eq)


# -- direct regression generators ---------------------------------------------------------

def _orthogonal(t: np.ndarray, seed: int) -> np.ndarray:
    A = np.stack([np.sin(2 * np.pi * 0.5 * t), np.sin(2 * np.pi * 1.3 * t)], axis=-1)
    return A[:, None, :]


def _axis_trajectory(t: np.ndarray, seed: int) -> np.ndarray:
    """EMPS-like inverse dynamics: a multisine position, its exact derivatives."""
    freqs = np.array([0.11, 0.29, 0.53, 0.97])
    amps = np.array([0.08, 0.04, 0.02, 0.01])  # m
    ph = np.array([0.0, 1.1, 2.3, 0.4])
    w = 2 * np.pi * freqs
    arg = np.outer(t, w) + ph
    qd = -(np.sin(arg) * amps * w).sum(axis=1)
    qdd = -(np.cos(arg) * amps * w**2).sum(axis=1)
    A = np.stack([qdd, qd, np.sign(qd), np.ones_like(t)], axis=-1)
    return A[:, None, :]


def _poly(t: np.ndarray, seed: int) -> np.ndarray:
    x = Multisine(frequencies=(0.1, 0.37, 0.83), amplitudes=1.0)(t) / 2.2
    return np.stack([x**k for k in range(6)], axis=-1)[:, None, :]


_ILL_Q = np.linalg.qr(np.random.default_rng(7).normal(size=(6, 6)))[0]
_ILL_SV = np.logspace(0, -2, 6)  # singular values: cond(DRD) = 1e4
_ILL_HALF = np.array([0.01, 0.1, 1.0, 10.0, 100.0, 1000.0])  # box half widths (units)


def _ill(t: np.ndarray, seed: int) -> np.ndarray:
    freqs = np.array([0.13, 0.31, 0.47, 0.71, 0.89, 1.07])
    phi = np.sqrt(2) * np.sin(2 * np.pi * np.outer(t, freqs) + np.arange(6))
    # A D = phi Q diag(sv) Q^T  ->  D A^T A D / N ~ Q diag(sv^2) Q^T
    AD = phi @ (_ILL_Q * _ILL_SV) @ _ILL_Q.T
    return (AD / _ILL_HALF)[:, None, :]


_BIG_F = np.random.default_rng(11).uniform(0.05, 5.0, size=(3, 100))
_BIG_P = np.random.default_rng(12).uniform(0, 2 * np.pi, size=(3, 100))


def _big(t: np.ndarray, seed: int) -> np.ndarray:
    arg = 2 * np.pi * t[:, None, None] * _BIG_F[None] + _BIG_P[None]
    return np.sin(arg)


def _poor_window(t: np.ndarray) -> np.ndarray:
    """Input amplitude: full, then 1e-3 from 10 s to 30 s, then full again."""
    t = np.asarray(t, dtype=float)
    return np.where((t >= 10.0) & (t < 30.0), 1e-3, 1.0)


_rng_big = np.random.default_rng(13)
_BIG_V0 = _rng_big.uniform(-0.6, 0.6, size=100)
_BIG_V1 = _BIG_V0.copy()
_BIG_V1[:10] = -_BIG_V0[:10]


SYSTEMS: list[System] = [
    _regression_system(
        "orthogonal2", "two orthogonal sines, equal half widths: the best case",
        ("n = 2", "cond(DRD) = 1"), ("a", "b"), [-2.0, 0.0], [2.0, 4.0],
        [[1.0, 2.5], [-0.5, 2.5]], (15.0,), _orthogonal, 30.0, 1e-3),
    _plant_system(
        "msd", "mass-spring-damper q'' = -k q - c q' + b F, stiffness drop",
        ("plant", "one output"), _msd, [[5.0, 0.8, 1.5], [2.5, 0.8, 1.5]], (20.0,),
        {"F": Multisine(frequencies=(0.2, 0.5, 1.1), amplitudes=2.0)}, [0.0, 0.0], 40.0,
        1e-3),
    _regression_system(
        "coulomb_axis",
        "inverse dynamics F = M q'' + Fv q' + Fc sign(q') + offset along a multisine "
        "trajectory (EMPS-like); a load raises M",
        ("Coulomb friction (sign terms)",), ("M", "Fv", "Fc", "offset"),
        [5.0, 0.0, 0.0, -5.0], [30.0, 40.0, 20.0, 5.0],
        [[12.0, 15.0, 6.0, 1.0], [20.0, 15.0, 6.0, 1.0]], (20.0,), _axis_trajectory, 40.0,
        1e-3),
    _plant_system(
        "bilinear2", "two states with bilinear coupling x1 x2, two outputs",
        ("bilinear regressor", "two outputs"), _bilinear,
        [[1.5, 0.4, 2.0, -0.3], [1.5, -0.4, 2.0, -0.3]], (20.0,),
        {"u1": Multisine(frequencies=(0.15, 0.45, 0.9), amplitudes=1.5),
         "u2": Multisine(frequencies=(0.25, 0.6, 1.3), amplitudes=1.5)}, [0.0, 0.0], 40.0,
        1e-3),
    _regression_system(
        "poly6", "polynomial y = sum_k theta_k x^k, k = 0..5, x a multisine in [-1, 1]",
        ("polynomial regressor", "ill-conditioned"), tuple(f"p{k}" for k in range(6)),
        [-2.0] * 6, [2.0] * 6,
        [[0.5, -1.0, 0.8, 0.3, -0.6, 0.4], [0.5, -1.0, 0.8, -0.9, -0.6, 0.4]], (20.0,),
        _poly, 40.0, 1e-3),
    _regression_system(
        "ill1e4", "six parameters whose box half widths span 1e-2..1e3, cond(DRD) = 1e4",
        ("cond(DRD) = 1e4", "heterogeneous units"), tuple(f"w{k}" for k in range(6)),
        list(-_ILL_HALF), list(_ILL_HALF),
        [list(0.5 * _ILL_HALF * np.array([1, -1, 0.5, -0.5, 0.3, 0.8])),
         list(0.5 * _ILL_HALF * np.array([1, -1, -0.5, -0.5, 0.3, -0.4]))], (20.0,),
        _ill, 40.0, 1e-3),
    _plant_system(
        "stiff", "slow tank (1 s) fed by a fast actuator (3 ms): x1' = -a x1 + g x2, "
        "x2' = -p x2 + kin u; the actuator slows down",
        ("stiff", "two outputs"), _stiff, [[1.0, 20.0, 300.0, 600.0], [1.0, 20.0, 200.0, 600.0]],
        (15.0,), {"u": Multisine(frequencies=(0.1, 0.4, 1.5, 6.0, 20.0), amplitudes=1.0)},
        [0.0, 0.0], 30.0, 1e-3),
    _plant_system(
        "near_bound", "mass-spring-damper whose damping c = 0.02 sits 1 % of the box width "
        "above its bound c >= 0, moves to 0.6 and comes back",
        ("parameter near a bound",), _msd,
        [[5.0, 0.02, 1.5], [3.0, 0.6, 1.5], [3.0, 0.02, 1.5]], (20.0, 35.0),
        {"F": Multisine(frequencies=(0.2, 0.5, 1.1), amplitudes=2.0)}, [0.0, 0.0], 50.0,
        1e-3),
    _plant_system(
        "poor_excitation", "mass-spring-damper; the input drops to 1e-3 of its amplitude "
        "from 10 s to 30 s and k, b change at 15 s, unseen until excitation returns",
        ("poor excitation for a while",), _msd, [[5.0, 0.8, 1.5], [3.0, 0.8, 2.2]], (15.0,),
        {"F": Multisine(frequencies=(0.2, 0.5, 1.1), amplitudes=2.0)}, [0.0, 0.0], 45.0, 1e-3,
        input_window=_poor_window),
    _plant_system(
        "chain7", "seven masses in a chain with springs and dampers; elongations, relative "
        "velocities and their rates measured (7 outputs); spring 4 loses 40 % of its "
        "stiffness",
        ("seven outputs", "n = 14"), _chain7,
        [[100.0, 120.0, 90.0, 110.0, 130.0, 95.0, 105.0, 0.5, 0.8, 0.6, 1.2, 0.9, 0.7, 1.1],
         [100.0, 120.0, 90.0, 66.0, 130.0, 95.0, 105.0, 0.5, 0.8, 0.6, 1.2, 0.9, 0.7, 1.1]],
        (20.0,),
        {"F2": Multisine(frequencies=(0.3, 0.9, 1.7, 2.6, 3.9, 5.3), amplitudes=3.0),
         "F7": Multisine(frequencies=(0.45, 1.2, 2.1, 3.3, 4.6, 6.1), amplitudes=3.0)},
        [0.0] * 14, 40.0, 2e-3),
    _regression_system(
        "big100", "one hundred parameters, three outputs, sinusoidal features; ten "
        "parameters flip sign", ("n = 100", "three outputs"),
        tuple(f"t{k}" for k in range(100)), [-1.0] * 100, [1.0] * 100,
        [list(_BIG_V0), list(_BIG_V1)], (15.0,), _big, 30.0, 2e-3, n_outputs=3),
]


def _paper_manipulator() -> System:
    from hopfield_id.model.builtin import get_model

    return _plant_system(
        "manipulator", "the paper's single-link manipulator (Section 5.1): the mass doubles",
        ("the paper's example",), lambda: get_model("manipulator"),
        [[-9.81, -1.0 / 1.0, 1.0], [-9.81, -0.5, 0.5]], (15.0,),
        {"u": Multisine(frequencies=(0.3, 0.7, 1.3), amplitudes=4.0)}, [0.0, 0.0], 30.0, 1e-3)


SYSTEMS.append(_paper_manipulator())


def condition_number(system: System, A: np.ndarray) -> float:
    """cond(D R D) with R = mean of A^T A over the record (the network's weight matrix)."""
    D = 0.5 * (system.upper - system.lower)
    AD = A * D
    R = np.einsum("kmi,kmj->ij", AD, AD) / A.shape[0]
    ev = np.linalg.eigvalsh(R)
    return float(ev[-1] / max(ev[0], 1e-300))

