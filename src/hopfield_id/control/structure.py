r"""The mechanical structure a tracking controller needs from a gray-box model.

A model is *mechanical* here when its states come in position/velocity pairs
$(q_i, v_i)$ with $\dot q_i = v_i$, and the accelerations are affine in the
inputs:

$$
\dot v = \varphi(q, v, \theta) + G(q, v, \theta)\,u .
$$

Both facts are read from the model's equations with SymPy once, when a controller is
built; nothing symbolic runs in the loop. The single-link manipulator of Section 5.1 is
mechanical with $\varphi = \theta_1\sin q + \theta_2 v$ and $G = \theta_3$.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy

from ..errors import SettingError
from ..estimators.base import internal_field, set_field
from ..model.graybox import GrayBoxModel, affine_in

__all__ = ["MechanicalStructure"]


@dataclass(frozen=True)
class MechanicalStructure:
    """Position/velocity pairs of a model whose accelerations are affine in the inputs.

    Attributes
    ----------
    model : GrayBoxModel
    positions, velocities : tuple of str
        Paired state names, $\\dot q_i = v_i$, in the order of the model's states.
    position_index, velocity_index : ndarray of int
        Their indices in the state vector.
    """

    model: GrayBoxModel
    positions: tuple[str, ...]
    velocities: tuple[str, ...]
    position_index: np.ndarray
    velocity_index: np.ndarray

    #: The model's compiled right-hand side ``rhs(arg, out)``, ``arg = (x, u, theta)``.
    _rhs: Callable[[np.ndarray, np.ndarray], None] = internal_field()
    #: Numbers of states and inputs.
    _sizes: tuple[int, int] = internal_field()
    #: Scratch ``arg`` and ``out`` of the one-degree-of-freedom path, and the state index
    #: of its velocity.
    _arg: np.ndarray = internal_field()
    _f: np.ndarray = internal_field()
    _vel: int = internal_field()

    @classmethod
    def of(cls, model: GrayBoxModel) -> MechanicalStructure:
        """Read the structure from ``model``'s equations.

        Raises
        ------
        SettingError
            The model is not mechanical (no position/velocity pairs, a velocity equation
            not affine in an input, or fewer actuated velocities than inputs).
        """
        if not isinstance(model, GrayBoxModel):
            raise SettingError(f"model must be a GrayBoxModel, got {type(model).__name__}")
        states = {s.name: s for s in model.state_symbols}
        positions, velocities = [], []
        for s in model.states:
            rhs = model.equations[s]
            if isinstance(rhs, sympy.Symbol) and rhs.name in states and rhs.name != s:
                positions.append(s)
                velocities.append(rhs.name)
        if not positions:
            raise SettingError(
                f"model {model.name!r} has no position/velocity pair (a state whose equation "
                "is another state, q' = v); a tracking controller needs one")
        for v in velocities:
            f = model.equations[v]
            for u in model.input_symbols:
                if not affine_in(f, u):  # structural: no simplify on a user's equation
                    raise SettingError(
                        f"model {model.name!r}: d{v}/dt = {f} is not affine in the input "
                        f"{u.name}; computed torque needs accelerations affine in the inputs")
        if len(model.inputs) != len(velocities):
            raise SettingError(
                f"model {model.name!r} has {len(model.inputs)} inputs for "
                f"{len(velocities)} velocities; computed torque needs a fully actuated "
                "model (as many inputs as position/velocity pairs)")
        idx = {s: i for i, s in enumerate(model.states)}
        return cls(model=model, positions=tuple(positions), velocities=tuple(velocities),
                   position_index=np.array([idx[s] for s in positions], dtype=np.int64),
                   velocity_index=np.array([idx[s] for s in velocities], dtype=np.int64))

    def affine_terms(self, x: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r"""$\varphi(x, \theta)$ (shape (p,)) and $G(x, \theta)$ (shape (p, p))
        from the model's compiled right-hand side: $\varphi = f(x, 0)$, column
        $j$ of $G$ is $f(x, e_j) - f(x, 0)$ (exact, the acceleration
        being affine in $u$)."""
        ns, ni = self._sizes
        rhs = self._rhs
        arg = np.zeros(ns + ni + theta.shape[0])
        arg[:ns] = x
        arg[ns + ni:] = theta
        f = np.empty(ns)
        rhs(arg, f)
        phi = f[self.velocity_index]
        G = np.empty((ni, ni))
        for j in range(ni):
            arg[ns + j] = 1.0
            rhs(arg, f)
            G[:, j] = f[self.velocity_index] - phi
            arg[ns + j] = 0.0
        return phi, G

    def affine_terms_1dof(self, x: np.ndarray, theta: np.ndarray) -> tuple[float, float]:
        """[`affine_terms`][hopfield_id.control.MechanicalStructure.affine_terms] for one
        position/velocity pair and one input, as floats
        (the per-sample path of a single-joint controller)."""
        arg, f, ns = self._arg, self._f, self._sizes[0]
        rhs = self._rhs
        j = self._vel
        arg[:ns] = x
        arg[ns] = 0.0
        arg[ns + 1:] = theta
        rhs(arg, f)
        phi = float(f[j])
        arg[ns] = 1.0
        rhs(arg, f)
        return phi, float(f[j]) - phi

    def __post_init__(self) -> None:
        # Bound once: affine_terms runs at every sample of a control loop. The scratch
        # buffers make a structure unsafe to share between threads running loops.
        ns, ni = len(self.model.states), len(self.model.inputs)
        set_field(self, "_rhs", self.model.rhs.scalar)
        set_field(self, "_sizes", (ns, ni))
        set_field(self, "_arg", np.zeros(ns + ni + self.model.n_parameters))
        set_field(self, "_f", np.empty(ns))
        set_field(self, "_vel", int(self.velocity_index[0]))
