"""Uncertain model parameters and the box that bounds them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ModelError, SettingError

__all__ = ["Parameter", "ParameterBox", "ParameterReadouts"]


@dataclass(frozen=True)
class Parameter:
    """One uncertain parameter of a gray-box model.

    Parameters
    ----------
    name : str
        Identifier used in equations (a valid Python identifier).
    nominal : float
        Expected value $\\theta_n$; estimators start here unless told otherwise.
    lower, upper : float
        Bounds of the region the true value is known to stay in, ``lower < nominal < upper``.
    unit, description : str
        Free text for reports.
    """

    name: str
    nominal: float
    lower: float
    upper: float
    unit: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ModelError(f"parameter name {self.name!r} must be a valid identifier")
        for field in ("nominal", "lower", "upper"):
            value = getattr(self, field)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(
                float(value)
            ):
                raise ModelError(
                    f"parameter {self.name!r}: {field} must be a finite number, got {value!r}"
                )
            object.__setattr__(self, field, float(value))
        if not self.lower < self.upper:
            raise ModelError(
                f"parameter {self.name!r}: lower must be < upper, got lower={self.lower}, "
                f"upper={self.upper}; swap them or widen the box"
            )
        if not self.lower < self.nominal < self.upper:
            raise ModelError(
                f"parameter {self.name!r}: nominal={self.nominal} must lie strictly inside "
                f"[lower, upper] = [{self.lower}, {self.upper}]"
            )
        problem = _box_problem(self.lower, self.upper)
        if problem is not None:
            raise ModelError(f"parameter {self.name!r}: {problem}")


def _box_problem(lower: float, upper: float) -> str | None:
    """Why the box ``[lower, upper]`` cannot be mapped onto ``[-1, 1]``, or None.

    Estimators use the centre ``(lower + upper)/2`` and the half width
    ``(upper - lower)/2`` exactly as [`ParameterBox`][hopfield_id.model.ParameterBox] computes them;
    either can
    overflow for bounds near the float range (``-1e308, 1e308``), which made every
    estimate NaN.
    """
    # Float addition overflows to inf without an exception.
    width = upper - lower
    centre = 0.5 * (lower + upper)
    if not math.isfinite(width):
        return (
            f"upper - lower = {upper!r} - ({lower!r}) overflows to {width}; narrow the "
            "box to the range the parameter can really take"
        )
    if not math.isfinite(centre):
        return (
            f"the centre (lower + upper)/2 of [{lower!r}, {upper!r}] is not finite; "
            "narrow the box or rescale the parameter"
        )
    if not 0.5 * width > 0.0:
        return (
            f"the half width (upper - lower)/2 of [{lower!r}, {upper!r}] underflows to "
            "zero; widen the box"
        )
    return None


@dataclass(frozen=True)
class ParameterBox:
    r"""An axis-aligned box $[\ell, u]$ mapped onto the hypercube $[-1, 1]^n$.

    The map is $\theta = c + D s$ with centre $c = (\ell + u)/2$ and
    $D = \mathrm{diag}((u - \ell)/2)$.
    """

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lower = np.array(self.lower, dtype=float, copy=True).reshape(-1)
        upper = np.array(self.upper, dtype=float, copy=True).reshape(-1)
        if lower.shape != upper.shape:
            raise SettingError(
                f"lower and upper must have the same length, got {lower.size} and {upper.size}"
            )
        if lower.size == 0:
            raise SettingError("a parameter box needs at least one parameter")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise SettingError("lower and upper must be finite")
        bad = np.flatnonzero(~(lower < upper))
        if bad.size:
            i = int(bad[0])
            raise SettingError(
                f"lower must be < upper for every parameter; index {i} has "
                f"lower={lower[i]}, upper={upper[i]}"
            )
        for i in range(lower.size):
            problem = _box_problem(float(lower[i]), float(upper[i]))
            if problem is not None:
                raise SettingError(f"lower[{i}], upper[{i}]: {problem}")
        lower.flags.writeable = False
        upper.flags.writeable = False
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @classmethod
    def from_parameters(cls, parameters: Sequence[Parameter]) -> ParameterBox:
        """Box given by the parameters' own bounds."""
        return cls(
            lower=np.array([p.lower for p in parameters]),
            upper=np.array([p.upper for p in parameters]),
        )

    @property
    def size(self) -> int:
        """Number of parameters."""
        return int(self.lower.size)

    @property
    def center(self) -> np.ndarray:
        """Centre $c$ of the box."""
        return 0.5 * (self.lower + self.upper)

    @property
    def half_width(self) -> np.ndarray:
        """Diagonal of $D$, the half widths."""
        return 0.5 * (self.upper - self.lower)

    def to_unit(self, theta: np.ndarray) -> np.ndarray:
        """Map full parameter values to hypercube coordinates $s = D^{-1}(\\theta - c)$."""
        return (np.asarray(theta, dtype=float) - self.center) / self.half_width

    def from_unit(self, s: np.ndarray) -> np.ndarray:
        """Map hypercube coordinates to full parameter values $\\theta = c + D s$."""
        return self.center + self.half_width * np.asarray(s, dtype=float)

    def contains(self, theta: np.ndarray) -> np.ndarray:
        """Elementwise test ``lower < theta < upper``."""
        theta = np.asarray(theta, dtype=float)
        return (theta > self.lower) & (theta < self.upper)

    def require_inside(self, theta: np.ndarray, name: str) -> None:
        """Raise [`SettingError`][hopfield_id.errors.SettingError] naming ``name[j]`` unless
        ``theta`` is strictly inside."""
        theta = np.asarray(theta, dtype=float)
        inside = self.contains(theta)
        if not np.all(inside):
            j = int(np.flatnonzero(~inside)[0])
            raise SettingError(
                f"{name}[{j}] = {theta[j]} is not strictly inside the box "
                f"({self.lower[j]}, {self.upper[j]}); a network on this box cannot represent it"
            )

    def network_state(self, theta: np.ndarray, beta: float) -> np.ndarray:
        """Hopfield state $\\mu = \\beta\\,\\mathrm{artanh}(D^{-1}(\\theta - c))$ whose
        read-out is ``theta`` (which must be strictly inside)."""
        return beta * np.arctanh(self.to_unit(theta))


class ParameterReadouts:
    """Read-outs of a model's ``parameters`` (a tuple of [`Parameter`][hopfield_id.model.Parameter],
    in estimation
    order), shared by every model on the regression interface (a
    [`GrayBoxModel`][hopfield_id.model.GrayBoxModel], a robot model whose parameters are its
    base parameters)."""

    parameters: tuple[Parameter, ...]

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Parameter names in estimation order."""
        return tuple(p.name for p in self.parameters)

    @property
    def n_parameters(self) -> int:
        """Number of parameters $n$."""
        return len(self.parameters)

    @property
    def theta_nominal(self) -> np.ndarray:
        """Nominal parameter vector $\\theta_n$."""
        return np.array([p.nominal for p in self.parameters])

    @property
    def box(self) -> ParameterBox:
        """The box given by the parameters' bounds."""
        return ParameterBox.from_parameters(self.parameters)
