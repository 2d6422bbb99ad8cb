r"""The direct adaptive controller of Slotine and Li (1987), the classical anchor.

J.-J. E. Slotine, W. Li, "On the adaptive control of robot manipulators", Int. J.
Robotics Research 6(3), 1987, 49-59 (also Slotine & Li, *Applied Nonlinear Control*,
1991, §9.2). For a one-degree-of-freedom mechanical model written in the paper's
forward form

$$
\ddot q = b(q, \dot q) + \sum_{j \ne u}\theta_j A_j(q, \dot q) + c\,\theta_u u
$$

(the manipulator: $A = (\sin q, \dot q)$, $\theta_u = \theta_3$, $c = 1$,
$b = 0$), the inverse dynamics are linear in the *physical* parameters

$$
u = a_u(\ddot q - b) + \sum_{j \ne u} a_j A_j, \qquad
a_u = \frac{1}{c\,\theta_u} = M, \quad a_j = -\frac{\theta_j}{c\,\theta_u}
$$

(for the manipulator $a = (mgl, v, ml^2)$ up to order). With
$e = q - q_d$, the sliding variable $s = \dot e + \Lambda e$, the reference
velocity $\dot q_r = \dot q_d - \Lambda e$ and $\ddot q_r = \ddot q_d -
\Lambda\dot e$, the law and its adaptation are

$$
u = Y\hat a - K_D s, \quad Y = (A_j(q, \dot q)\ (j \ne u),\ \ddot q_r - b), \qquad
\dot{\hat a} = -\Gamma Y^\top s .
$$

Then $M\dot s = Y\tilde a - K_D s$ with $\tilde a = \hat a - a$, and
$V = \tfrac12 M s^2 + \tfrac12\tilde a^\top\Gamma^{-1}\tilde a$ has
$\dot V = -K_D s^2 \le 0$: $s \to 0$, hence $e \to 0$, whatever the
parameter error, and the law never divides by an estimate. The parameters converge only
under persistent excitation. Sampled with a zero-order hold, the adaptation advances
$\hat a_{k+1} = \hat a_k - T_s\Gamma Y_k^\top s_k$ (its exact solution with
$Y, s$ held) and $V$ is non-increasing up to terms that vanish with
$T_s$ (measured in the tests).

**Gains in physical terms.** With $\hat a = a$ the error obeys
$\dot e = -\Lambda e + s$, $M\dot s = -K_D s$: poles $-\Lambda$ and
$-K_D/M$. Matching $p^2 + 2\zeta\omega p + \omega^2$ ($\zeta \ge 1$, the
poles are real) gives $\Lambda = \omega(\zeta - \sqrt{\zeta^2 - 1})$ and
$K_D = M_0\,\omega(\zeta + \sqrt{\zeta^2 - 1})$, $M_0$ the initial inertia
estimate; $\zeta = 1$ puts both poles at $-\omega$, like computed torque with
the same bandwidth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from ..errors import SettingError
from ..estimators.base import internal_field, parameter_vector, positive_float, set_field
from ..model.graybox import GrayBoxModel, LinearRegression, affine_in
from ..simulation.closed_loop import AbstractController, ModelSignalNames
from .computed_torque import _reference_checked
from .structure import MechanicalStructure

__all__ = ["SlotineLi", "sliding_gains"]


def sliding_gains(bandwidth: float, damping: float, inertia: float) -> tuple[float, float]:
    r"""$(\Lambda, K_D)$ of the module docs for natural frequency ``bandwidth``
    (rad/s), damping ratio ``damping`` (>= 1) and inertia ``inertia`` $M_0$."""
    w = positive_float(bandwidth, "bandwidth")
    z = positive_float(damping, "damping")
    if z < 1.0:
        raise SettingError(f"damping must be >= 1 for Slotine-Li (its two poles are real: "
                           f"-Lambda and -K_D/M); got {damping!r}")
    M = positive_float(inertia, "inertia")
    root = math.sqrt(z * z - 1.0)
    return w * (z - root), M * w * (z + root)


@dataclass(frozen=True, kw_only=True, eq=False)
class SlotineLi(ModelSignalNames, AbstractController):
    r"""Slotine-Li adaptive tracking with its own adaptation law (module docs).

    Parameters
    ----------
    model : GrayBoxModel
        One position/velocity pair, one input, entering through one parameter
        $\theta_u$ as $c\,\theta_u u$ ($c$ a constant); the other
        regressors and the known part must not depend on the input.
    trajectory : object with ``evaluate(t) -> (q_d, qdot_d, qddot_d)``
        The reference (arrays of shape (1,)).
    bandwidth : float
        $\omega$ (rad/s).
    damping : float
        $\zeta \ge 1$.
    adaptation_gain : float or array_like (n,)
        Diagonal of $\Gamma$, one entry per physical parameter $a_j$, in the
        order of the model's parameters (slot $u$ is the inertia $a_u$).
        Units: $[a_j]^2$ per (N·m·rad/s·s) for a torque input, i.e. how fast
        $\hat a_j$ moves per unit of $Y_j s$.
    theta0 : array_like (n,)
        Initial estimate in the model's parameters (converted to $\hat a(0)$;
        $\theta_{0,u} \ne 0$).
    label : str, optional
        Default ``"slotine_li"``.
    """

    model: GrayBoxModel
    trajectory: Any
    bandwidth: float
    damping: float
    adaptation_gain: Any
    theta0: Any
    label: str | None = None

    #: The model's position/velocity pair.
    _structure: MechanicalStructure = internal_field()
    #: The input's parameter slot $u$, its constant $c$ and the row of the
    #: velocity's equation in the regression.
    _slot: int = internal_field()
    _c: float = internal_field()
    _row: int = internal_field()
    #: Diagonal of $\Gamma$, $\hat a(0)$, and the gains $(\Lambda, K_D)$.
    _gamma: np.ndarray = internal_field()
    _a0: np.ndarray = internal_field()
    _lambda: float = internal_field()
    _kd: float = internal_field()
    #: The model's compiled regression, its rows, where the states sit among the
    #: signals and how many signals there are.
    _regression: LinearRegression = internal_field()
    _m: int = internal_field()
    _state_cols: np.ndarray = internal_field()
    _nsig: int = internal_field()

    def __post_init__(self) -> None:
        st = MechanicalStructure.of(self.model)
        model = self.model
        if len(st.positions) != 1:
            raise SettingError(f"SlotineLi handles one position/velocity pair; model "
                               f"{model.name!r} has {len(st.positions)}")
        _reference_checked(self.trajectory, 1)
        velocity = st.velocities[0]
        if velocity not in model.regressed:
            raise SettingError(f"model {model.name!r} does not regress {velocity!r}")
        row = model.regressed.index(velocity)
        reg = model.linear_regression()
        u_sym = model.input_symbols[0]
        A = reg.A_symbolic
        slots = [j for j in range(reg.n) if u_sym in A[row, j].free_symbols]
        if len(slots) != 1:
            raise SettingError(f"the input {u_sym.name} must enter d{velocity}/dt through "
                               f"exactly one parameter; it enters through {len(slots)}")
        ju = slots[0]
        # The entry must be c * u with a constant c: read off its structure (affine in u,
        # zero at u = 0), never with simplify on a user's equation.
        entry = A[row, ju]
        c = entry.diff(u_sym)
        if (not affine_in(entry, u_sym) or entry.xreplace({u_sym: sympy.S.Zero}) != 0
                or c.free_symbols or c == 0):
            raise SettingError(f"the input must enter as (constant) * {model.parameter_names[ju]}"
                               f" * {u_sym.name}; got {A[row, ju]}")
        if reg.b_symbolic[row].free_symbols & {u_sym}:
            raise SettingError("the known part of the acceleration must not depend on the input")
        n = reg.n
        gamma = parameter_vector(self.adaptation_gain, n, "adaptation_gain")
        if np.any(gamma <= 0):
            raise SettingError(f"adaptation_gain must be > 0, got {gamma.tolist()}")
        th0 = parameter_vector(self.theta0, n, "theta0")
        if th0[ju] == 0:
            raise SettingError(f"theta0[{ju}] ({model.parameter_names[ju]}) must be non-zero: "
                               "it is the inverse inertia")
        cval = float(c)
        a0 = self._physical(th0, ju, cval)
        if a0[ju] <= 0:
            raise SettingError(f"theta0 gives a non-positive inertia estimate {a0[ju]:.4g}")
        lam, kd = sliding_gains(self.bandwidth, self.damping, a0[ju])
        sig = list(model.signals)
        for name, value in (("_structure", st), ("_slot", ju), ("_c", cval), ("_row", row),
                            ("_gamma", gamma), ("_a0", a0), ("_lambda", lam), ("_kd", kd),
                            ("_regression", reg), ("_m", reg.m),
                            ("_state_cols", np.array([sig.index(s) for s in model.states])),
                            ("_nsig", len(sig))):
            set_field(self, name, value)
        set_field(self, "adaptation_gain", gamma)
        set_field(self, "theta0", th0)
        set_field(self, "bandwidth", float(self.bandwidth))
        set_field(self, "damping", float(self.damping))
        if self.label is None:
            set_field(self, "label", "slotine_li")

    @staticmethod
    def _physical(theta: np.ndarray, ju: int, c: float) -> np.ndarray:
        a: np.ndarray = -theta / (c * theta[ju])
        a[ju] = 1.0 / (c * theta[ju])
        return a

    # -- the interface ------------------------------------------------------------------
    @property
    def tracked(self) -> tuple[str, ...]:
        """The position."""
        return self._structure.positions

    @property
    def needs_estimate(self) -> bool:
        """False: the controller adapts its own parameters."""
        return False

    @property
    def gains(self) -> tuple[float, float]:
        """$(\\Lambda, K_D)$ (1/s and N·m·s/rad for a torque input)."""
        return self._lambda, self._kd

    def physical_parameters(self, theta: Any) -> np.ndarray:
        """$a$ of the module docs for model parameters ``theta``."""
        th = parameter_vector(theta, self.model.n_parameters, "theta")
        return self._physical(th, self._slot, self._c)

    def reference(self, t: float | np.ndarray) -> np.ndarray:
        """Desired position at ``t``."""
        return np.asarray(self.trajectory.evaluate(t)[0], dtype=float)

    def init(self) -> np.ndarray:
        """$\\hat a(0)$ from ``theta0``."""
        return self._a0.copy()

    def estimate(self, state: np.ndarray) -> np.ndarray:
        """The estimate in the model's parameters: $\\theta_u = 1/(c\\hat a_u)$,
        $\\theta_j = -\\hat a_j/\\hat a_u$ (a division for read-out only)."""
        ju, c = self._slot, self._c
        a = np.asarray(state, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            th: np.ndarray = -a / a[ju]
            th[ju] = 1.0 / (c * a[ju])
        return th

    def regressor(self, t: float, x: np.ndarray) -> tuple[np.ndarray, float]:
        """$(Y, s)$ at time ``t`` and measured state ``x``."""
        st = self._structure
        q_d, qd_d, qdd_d = self.trajectory.evaluate(t)
        e = float(x[st.position_index[0]] - q_d[0])
        ed = float(x[st.velocity_index[0]] - qd_d[0])
        lam = self._lambda
        s = ed + lam * e
        qdd_r = float(qdd_d[0]) - lam * ed
        # A_j(x) and b(x) from the model's compiled regression at u = 0 and a zero measured
        # derivative: then y = -b and the input column is 0.
        reg = self._regression
        z = np.zeros(self._nsig)
        z[self._state_cols] = x
        out = np.empty(reg.m * reg.n + reg.m)
        reg.compiled.scalar(z, out)
        row, n, ju = self._row, reg.n, self._slot
        Y = out[row * n:(row + 1) * n].copy()
        b = -out[reg.m * n + row]
        Y[ju] = qdd_r - b
        return Y, s

    def command(self, state: np.ndarray, t: float, x: np.ndarray,
                theta_hat: np.ndarray | None, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """$u = Y\\hat a - K_D s$; $\\hat a \\leftarrow \\hat a - T_s\\Gamma
        Y^\\top s$."""
        Y, s = self.regressor(t, x)
        a = np.asarray(state, dtype=float)
        u = float(Y @ a) - self._kd * s
        new = a - dt * self._gamma * (Y * s)
        return np.array([u]), new

    def lyapunov(self, state: np.ndarray, t: float, x: np.ndarray, theta: Any) -> float:
        """$V = \\tfrac12 M s^2 + \\tfrac12\\tilde a^\\top\\Gamma^{-1}\\tilde a$ with the
        true parameters ``theta`` (model coordinates) and the exact state ``x``."""
        a_true = self.physical_parameters(theta)
        _, s = self.regressor(t, np.asarray(x, dtype=float))
        err = np.asarray(state, dtype=float) - a_true
        M = a_true[self._slot]
        return float(0.5 * M * s * s + 0.5 * np.sum(err * err / self._gamma))

    def describe(self) -> dict[str, Any]:
        """Settings, JSON-serialisable."""
        lam, kd = self.gains
        ref = self.trajectory
        return {"controller": "SlotineLi", "label": self.label,
                "law": "u = Y a_hat - K_D s, a_hat' = -Gamma Y^T s", "model": self.model.name,
                "bandwidth_rad_s": self.bandwidth, "damping": self.damping,
                "lambda": lam, "k_d": kd, "adaptation_gain": self.adaptation_gain.tolist(),
                "theta0": self.theta0.tolist(),
                "a0": self._a0.tolist(),
                "reference": ref.describe() if hasattr(ref, "describe") else repr(ref)}
