r"""Smooth references with analytic derivatives, for tracking controllers.

A reference is anything with ``evaluate(t) -> (q_d, qdot_d, qddot_d)``, arrays of shape
``(r,)`` for a scalar ``t`` (the protocol of
[`hopfield_id.robots.JointTrajectory`][], so a robot's
[`FourierTrajectory`][hopfield_id.robots.FourierTrajectory] is one too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SettingError
from ..estimators.base import internal_field, set_field

__all__ = ["MultisineReference"]


@dataclass(frozen=True)
class MultisineReference:
    r"""A sum of sines per tracked coordinate,

    $$
    q_{d,i}(t) = c_i + \sum_{l=1}^{L} a_{il}\sin(2\pi f_l t + \varphi_{il}),
    $$

    with $\dot q_d$ and $\ddot q_d$ exact. Smooth, so a plant with enough
    actuation can follow it; with $L$ distinct frequencies it is persistently
    exciting of order $2L$.

    Parameters
    ----------
    frequencies_hz : sequence of float
        $f_l > 0$ (Hz).
    amplitudes : float, sequence (L,) or array (r, L)
        $a_{il}$ (units of the tracked state); a vector means one coordinate.
    phases : float, sequence (L,) or array (r, L)
        $\varphi_{il}$ (rad).
    offset : float or sequence (r,)
        $c_i$.
    """

    frequencies_hz: Any
    amplitudes: Any
    phases: Any = 0.0
    offset: Any = 0.0

    #: $\omega_l = 2\pi f_l$ (rad/s) and the products $a_{il}\omega_l$,
    #: $-a_{il}\omega_l^2$ of the derivatives.
    _w: np.ndarray = internal_field()
    _aw: np.ndarray = internal_field()
    _aw2: np.ndarray = internal_field()
    #: Per coordinate, per frequency: $(\omega_l, \varphi_{il}, a_{il},
    #: a_{il}\omega_l, -a_{il}\omega_l^2)$ as Python floats.
    _terms: list[list[tuple[float, float, float, float, float]]] = internal_field()

    def __post_init__(self) -> None:
        f = np.atleast_1d(np.asarray(self.frequencies_hz, dtype=float))
        if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise SettingError(f"frequencies_hz must be one or more finite numbers > 0, got "
                               f"{self.frequencies_hz!r}")
        a = np.asarray(self.amplitudes, dtype=float)
        r = 1 if a.ndim < 2 else a.shape[0]
        try:
            a = np.broadcast_to(a, (r, f.size)).copy()
            ph = np.broadcast_to(np.asarray(self.phases, dtype=float), (r, f.size)).copy()
            c = np.broadcast_to(np.asarray(self.offset, dtype=float), (r,)).copy()
        except ValueError:
            raise SettingError(
                f"amplitudes and phases must be scalars, ({f.size},) or (r, {f.size}) and "
                f"offset a scalar or (r,); got amplitudes {np.shape(self.amplitudes)}, phases "
                f"{np.shape(self.phases)}, offset {np.shape(self.offset)}") from None
        for name, arr in (("amplitudes", a), ("phases", ph), ("offset", c)):
            if not np.all(np.isfinite(arr)):
                raise SettingError(f"{name} must be finite")
        set_field(self, "frequencies_hz", f)
        set_field(self, "amplitudes", a)
        set_field(self, "phases", ph)
        set_field(self, "offset", c)
        w = 2 * math.pi * f
        set_field(self, "_w", w)
        # Products precomputed: evaluate() runs once per sample inside control loops.
        set_field(self, "_aw", a * w)
        set_field(self, "_aw2", -a * w * w)
        # The same terms as Python floats for the one-instant path.
        set_field(self, "_terms", [
            [(float(w[j]), float(ph[i, j]), float(a[i, j]), float(a[i, j] * w[j]),
              float(-a[i, j] * w[j] * w[j])) for j in range(f.size)] for i in range(r)])

    def _at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # One time instant, called once per sample by controllers: in Python floats, where
        # NumPy's per-call overhead on (r, L) arrays would cost several times the maths.
        q, qd, qdd = [], [], []
        for c, terms in zip(self.offset.tolist(), self._terms, strict=True):
            p, v, acc = 0.0, 0.0, 0.0
            for w, ph, a, aw, aw2 in terms:
                s, co = math.sin(w * t + ph), math.cos(w * t + ph)
                p += a * s
                v += aw * co
                acc += aw2 * s
            q.append(c + p)
            qd.append(v)
            qdd.append(acc)
        return np.array(q), np.array(qd), np.array(qdd)

    @property
    def size(self) -> int:
        """Number $r$ of tracked coordinates."""
        return int(self.amplitudes.shape[0])

    def evaluate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at ``t``: arrays of shape (r,) for a
        scalar ``t``, (T, r) for an array of T times."""
        w = self._w
        if isinstance(t, float):
            return self._at(t)
        add = np.add.reduce
        tt = np.asarray(t, dtype=float)
        phase = tt[..., None, None] * w + self.phases          # (..., r, L)
        s, c = np.sin(phase), np.cos(phase)
        return (self.offset + add(self.amplitudes * s, axis=-1),
                add(self._aw * c, axis=-1), add(self._aw2 * s, axis=-1))

    def peak(self) -> tuple[float, float, float]:
        """Upper bounds of $|q_d - c|$, $|\\dot q_d|$, $|\\ddot q_d|$."""
        w = self._w
        a = np.abs(self.amplitudes)
        return (float(np.max(a.sum(axis=1))), float(np.max((a * w).sum(axis=1))),
                float(np.max((a * w**2).sum(axis=1))))

    def describe(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable."""
        return {"type": "multisine_reference",
                "frequencies_hz": self.frequencies_hz.tolist(),
                "amplitudes": self.amplitudes.tolist(), "phases": self.phases.tolist(),
                "offset": self.offset.tolist()}
