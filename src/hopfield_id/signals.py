"""Excitation signals and parameter schedules.

Every signal is a frozen [`Signal`][hopfield_id.signals.Signal]: ``signal(t)`` accepts a scalar or
an array of
times and returns values of the same shape (a vector signal, such as a parameter
schedule, adds a trailing axis). Each declares its
[`breakpoints`][hopfield_id.signals.Signal.breakpoints], the times
where it is not smooth, so a plant integrator restarts there instead of stepping across a
jump, and [`describe`][hopfield_id.signals.Signal.describe], its settings for configs.
"""

from __future__ import annotations

import abc
import functools
import itertools
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import SettingError

__all__ = [
    "PRBS",
    "PRBS_TAPS",
    "Chirp",
    "Constant",
    "Gated",
    "Multisine",
    "ParameterRamp",
    "PiecewiseConstant",
    "Ramp",
    "Shifted",
    "Signal",
    "Sine",
    "Step",
    "Sum",
    "breakpoints_of",
    "crest_factor",
    "maximal_length_sequence",
    "schroeder_phases",
]


class Signal(abc.ABC):
    """A function of time with declared discontinuities."""

    @abc.abstractmethod
    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        """Values at ``t`` (scalar or array)."""

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times where the signal or its derivative jumps (none for a smooth signal)."""
        return ()

    @abc.abstractmethod
    def describe(self) -> dict[str, Any]:
        """Every setting, JSON-serialisable, with a ``type`` key."""


def breakpoints_of(signal: Any) -> tuple[float, ...]:
    """Breakpoints of a [`Signal`][hopfield_id.signals.Signal]; a plain callable declares none."""
    return signal.breakpoints if isinstance(signal, Signal) else ()


def _describe(signal: Any) -> Any:
    return signal.describe() if isinstance(signal, Signal) else repr(signal)


def schroeder_phases(powers: Sequence[float], phi1: float = 0.0) -> np.ndarray:
    r"""Schroeder (1970) low-crest-factor phases, his eq. 11.

    $$
    \varphi_n = \varphi_1 - 2\pi \sum_{l=1}^{n-1} (n - l)\, p_l ,
    $$

    where $p_l$ are the relative powers of the harmonics (normalised to sum to one).
    For equal powers this is $\varphi_k = \varphi_1 - \pi k(k-1)/N$.

    Parameters
    ----------
    powers : sequence of float
        Relative power of each harmonic, all >= 0, not all zero.
    phi1 : float
        Phase of the first harmonic.

    Returns
    -------
    ndarray
        One phase per harmonic, in radians.
    """
    p = np.asarray(powers, dtype=float)
    if p.ndim != 1 or p.size == 0 or np.any(p < 0) or not np.all(np.isfinite(p)):
        raise SettingError(f"powers must be a non-empty sequence of finite values >= 0; got {p}")
    if p.sum() <= 0:
        raise SettingError("powers must not all be zero")
    p = p / p.sum()
    N = p.size
    phases = np.empty(N)
    for n in range(1, N + 1):
        phases[n - 1] = phi1 - 2.0 * np.pi * sum((n - j) * p[j - 1] for j in range(1, n))
    return phases


def crest_factor(x: np.ndarray) -> float:
    """Peak magnitude over RMS value."""
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x**2)))


@dataclass(frozen=True)
class Multisine(Signal):
    r"""Sum of cosines with Schroeder phases, $u(t) = \sum_k a_k\cos(2\pi f_k t + \varphi_k)$.

    Parameters
    ----------
    frequencies : sequence of float
        Frequencies in Hz (> 0).
    amplitudes : sequence of float or float
        Amplitude of each component; a scalar means all equal. Relative powers for the
        phases are $a_k^2$.
    offset : float
        Constant added to the sum.
    """

    frequencies: tuple[float, ...]
    amplitudes: tuple[float, ...] | float = 1.0
    offset: float = 0.0
    phases: tuple[float, ...] = field(init=False)

    def __post_init__(self) -> None:
        f = np.asarray(self.frequencies, dtype=float).reshape(-1)
        if f.size == 0 or np.any(f <= 0) or not np.all(np.isfinite(f)):
            raise SettingError(f"frequencies must be finite and > 0; got {f}")
        a = np.asarray(self.amplitudes, dtype=float)
        if a.ndim == 0:
            a = np.full(f.size, float(a))
        if a.shape != f.shape or not np.all(np.isfinite(a)):
            raise SettingError(
                f"amplitudes must be a scalar or have {f.size} finite entries; got {a}"
            )
        object.__setattr__(self, "frequencies", tuple(f.tolist()))
        object.__setattr__(self, "amplitudes", tuple(a.tolist()))
        object.__setattr__(self, "phases", tuple(schroeder_phases(a**2).tolist()))

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape, self.offset)
        for f, a, p in zip(self.frequencies, self.amplitudes, self.phases, strict=True):
            out = out + a * np.cos(2.0 * np.pi * f * t + p)
        return out

    def describe(self) -> dict:
        """Settings for configs."""
        return {
            "type": "schroeder_multisine",
            "frequencies_hz": list(self.frequencies),
            "amplitudes": list(self.amplitudes),
            "phases_rad": list(self.phases),
            "offset": self.offset,
        }


@dataclass(frozen=True)
class Sine(Signal):
    """$a\\sin(2\\pi f t + \\varphi) + c$."""

    frequency: float
    amplitude: float = 1.0
    phase: float = 0.0
    offset: float = 0.0

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.offset + self.amplitude * np.sin(2 * np.pi * self.frequency * t + self.phase)

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "sine", **self.__dict__}


@dataclass(frozen=True)
class Constant(Signal):
    """A constant signal.

    Raises
    ------
    SettingError
        ``value`` is not one real number (a constant vector, e.g. of parameters, is
        ``PiecewiseConstant(times=(), values=((...),))``).
    """

    value: float

    def __post_init__(self) -> None:
        # Checked here: otherwise a tuple is accepted and fails at the first call, deep in
        # a simulation, as "float() argument must be ...".
        try:
            float(self.value)
        except (TypeError, ValueError):
            raise SettingError(
                f"Constant takes one real number; got {self.value!r}; for a constant "
                "vector (e.g. theta) use PiecewiseConstant(times=(), values=((...),))"
            ) from None

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return np.full(np.shape(t), float(self.value))

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "constant", "value": self.value}


@dataclass(frozen=True)
class Step(Signal):
    """``before`` for ``t < time``, ``after`` from ``time`` on."""

    time: float
    before: float = 0.0
    after: float = 1.0

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The step time."""
        return (float(self.time),)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.where(t < self.time, self.before, self.after).astype(float)

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "step", **self.__dict__}


@dataclass(frozen=True)
class Ramp(Signal):
    """Linear from ``start_value`` at ``start`` to ``end_value`` at ``end``, flat outside."""

    start: float
    end: float
    start_value: float
    end_value: float

    def __post_init__(self) -> None:
        if not self.end > self.start:
            raise SettingError(f"Ramp end must be > start; got {self.start}, {self.end}")

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The ramp's corners (its derivative jumps there)."""
        return (float(self.start), float(self.end))

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return np.interp(t, [self.start, self.end], [self.start_value, self.end_value])

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "ramp", **self.__dict__}


@dataclass(frozen=True)
class Sum(Signal):
    """Sum of signals."""

    terms: tuple

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Every term's breakpoints."""
        return tuple(sorted({b for term in self.terms for b in breakpoints_of(term)}))

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return sum(term(t) for term in self.terms)

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "sum", "terms": [_describe(term) for term in self.terms]}


@dataclass(frozen=True)
class PiecewiseConstant(Signal):
    """A vector held constant between change times: abrupt parameter changes.

    Parameters
    ----------
    times : sequence of float
        Increasing change times ``t_1 < t_2 < ...``.
    values : sequence of array_like
        ``len(times) + 1`` vectors: ``values[0]`` before ``t_1``, ``values[i]`` on
        ``[t_i, t_{i+1})``.
    """

    times: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        times = tuple(float(t) for t in self.times)
        values = tuple(tuple(float(v) for v in np.atleast_1d(row)) for row in self.values)
        if len(values) != len(times) + 1:
            raise SettingError(
                f"values needs len(times) + 1 = {len(times) + 1} rows; got {len(values)}"
            )
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise SettingError(f"times must be strictly increasing; got {times}")
        if len({len(v) for v in values}) != 1:
            raise SettingError("every row of values must have the same length")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Change times (where an integrator must stop)."""
        return self.times

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        idx = np.searchsorted(np.asarray(self.times), t, side="right")
        table = np.asarray(self.values)
        return table[idx]

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "piecewise_constant", "times": list(self.times),
                "values": [list(v) for v in self.values]}


@dataclass(frozen=True)
class ParameterRamp(Signal):
    """A parameter vector moving linearly from ``before`` to ``after`` on
    ``[start, end]``, constant outside."""

    start: float
    end: float
    before: tuple[float, ...]
    after: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.end > self.start:
            raise SettingError(f"ParameterRamp end must be > start; got {self.start}, "
                               f"{self.end}")
        if len(self.before) != len(self.after):
            raise SettingError("ParameterRamp before and after must have the same length")

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """The ramp's corners."""
        return (self.start, self.end)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        w = np.clip((t - self.start) / (self.end - self.start), 0.0, 1.0)
        b = np.asarray(self.before)
        a = np.asarray(self.after)
        return b + w[..., None] * (a - b)

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "parameter_ramp", **asdict(self)}


@dataclass(frozen=True)
class Shifted(Signal):
    """``signal(t + shift)``: the same signal started ``shift`` seconds later in its
    course (e.g. a tuning record that never repeats the evaluation record)."""

    signal: Any
    shift: float

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Breakpoints of the wrapped signal, moved by the shift."""
        return tuple(b - self.shift for b in breakpoints_of(self.signal))

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return self.signal(np.asarray(t, dtype=float) + self.shift)

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "shifted", "shift": self.shift, "signal": _describe(self.signal)}


@dataclass(frozen=True)
class Gated(Signal):
    """``signal(t)`` except zero on ``[off_start, off_end)`` (excitation switched off)."""

    signal: Any
    off_start: float
    off_end: float

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Where the gate switches (the integrator restarts there)."""
        return (*breakpoints_of(self.signal), self.off_start, self.off_end)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        off = (t >= self.off_start) & (t < self.off_end)
        return np.where(off, 0.0, self.signal(t))

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "gated", "off_start": self.off_start, "off_end": self.off_end,
                "signal": _describe(self.signal)}


#: Feedback taps of maximal-length Fibonacci shift registers, by register length: the
#: exponents of a primitive polynomial x^n + ... + 1 over GF(2) (the table of Xilinx
#: application note XAPP052 as reproduced on Wikipedia, "Linear-feedback shift register").
#: ``tests/test_signals.py`` checks that each one has period exactly 2^n - 1.
PRBS_TAPS: dict[int, tuple[int, ...]] = {
    2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4),
    9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4), 13: (13, 12, 11, 8),
    14: (14, 13, 12, 2), 15: (15, 14), 16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11),
    19: (19, 18, 17, 14), 20: (20, 17),
}


@functools.lru_cache(maxsize=32)
def maximal_length_sequence(order: int) -> np.ndarray:
    r"""One period of the maximal-length binary sequence of a shift register.

    The Fibonacci register $s \in \{0,1\}^n$, started at all ones, outputs its last
    bit and shifts in $\bigoplus_{t \in T} s_t$ with the taps $T$ of
    `PRBS_TAPS`. For a primitive feedback polynomial the state visits all
    $2^n - 1$ non-zero states before repeating, so one period holds
    $2^{n-1}$ ones and $2^{n-1} - 1$ zeros and, mapped to $\pm 1$, has the
    two-valued periodic autocorrelation $R(0) = 1$, $R(k) = -1/(2^n - 1)$
    otherwise (a flat spectrum).

    Parameters
    ----------
    order : int
        Register length n, a key of `PRBS_TAPS` (2-20).

    Returns
    -------
    ndarray of uint8, shape (2**order - 1,)
        The bits (read-only; cached per order).
    """
    if order not in PRBS_TAPS:
        raise SettingError(f"PRBS order must be an integer in {min(PRBS_TAPS)}-"
                           f"{max(PRBS_TAPS)}; got {order!r}")
    taps = PRBS_TAPS[order]
    period = (1 << order) - 1
    # Bit i of the integer register is stage i + 1; the output is stage n.
    mask = 0
    for t in taps:
        mask |= 1 << (t - 1)
    state = period  # all ones
    bits = np.empty(period, dtype=np.uint8)
    top = order - 1
    for k in range(period):
        bits[k] = (state >> top) & 1
        feedback = (state & mask).bit_count() & 1
        state = ((state << 1) | feedback) & period
    bits.flags.writeable = False
    return bits


@dataclass(frozen=True)
class PRBS(Signal):
    r"""A pseudo-random binary sequence (maximal-length), as MATLAB's ``idinput(..., 'prbs')``.

    $$
    u(t) = c + a\,(2 b_{\lfloor t / T_c \rfloor \bmod P} - 1), \qquad
    0 \le t < \text{periods}\cdot P\,T_c ,
    $$

    with $b$ one period ($P = 2^n - 1$ bits) of
    [`maximal_length_sequence`][hopfield_id.signals.maximal_length_sequence], and $u = c$ outside
    that interval (a finite
    test signal, like ``idinput``'s N samples; its breakpoints are then finite). The
    power spectrum of the held sequence is a line spectrum at multiples of
    $1/(P T_c)$, all lines of equal power times the hold's envelope
    $\operatorname{sinc}^2(f T_c)$: within 1 dB of flat up to $0.26/T_c$,
    3 dB down at $0.44/T_c$, zero at the clock frequency $1/T_c$. Its crest
    factor is 1. Choose $T_c$ so that $0.44/T_c$ covers the plant's band
    (``idinput``'s band ``[0, B]`` in fractions of the Nyquist frequency means
    $T_c = T_s / B$).

    Parameters
    ----------
    order : int
        Register length n (2-20): the period is $2^n - 1$ clock periods.
    clock_period : float
        Seconds each bit is held (> 0).
    amplitude : float
        Half the distance between the two levels $c \pm a$.
    offset : float
        The mid level $c$.
    periods : int
        Repetitions of the sequence (>= 1); after them the signal is ``offset``.
    """

    order: int
    clock_period: float
    amplitude: float = 1.0
    offset: float = 0.0
    periods: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or self.order not in PRBS_TAPS:
            raise SettingError(f"PRBS order must be an integer in {min(PRBS_TAPS)}-"
                               f"{max(PRBS_TAPS)}; got {self.order!r}")
        if not (np.isfinite(self.clock_period) and self.clock_period > 0):
            raise SettingError(f"PRBS clock_period must be finite and > 0 seconds; got "
                               f"{self.clock_period!r}")
        if isinstance(self.periods, bool) or int(self.periods) != self.periods \
                or self.periods < 1:
            raise SettingError(f"PRBS periods must be an integer >= 1; got {self.periods!r}")
        for name in ("amplitude", "offset"):
            if not np.isfinite(getattr(self, name)):
                raise SettingError(f"PRBS {name} must be finite; got {getattr(self, name)!r}")
        object.__setattr__(self, "order", int(self.order))
        object.__setattr__(self, "clock_period", float(self.clock_period))
        object.__setattr__(self, "periods", int(self.periods))

    @property
    def period_length(self) -> int:
        """Bits per period, $2^n - 1$."""
        return (1 << self.order) - 1

    @property
    def duration(self) -> float:
        """Seconds until the last repetition ends."""
        return self.periods * self.period_length * self.clock_period

    @property
    def bits(self) -> np.ndarray:
        """One period of the sequence (0/1)."""
        return maximal_length_sequence(self.order)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Every switch of level (and the end), so an integrator restarts there."""
        b = self.bits.astype(np.int8)
        seq = np.tile(b, self.periods)
        switches = np.flatnonzero(np.diff(seq)) + 1
        times = [0.0, *(switches * self.clock_period).tolist(), self.duration]
        return tuple(times)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        k = np.floor(t / self.clock_period)
        inside = (t >= 0) & (t < self.duration)
        idx = np.where(inside, k, 0).astype(np.int64) % self.period_length
        level = self.offset + self.amplitude * (2.0 * self.bits[idx] - 1.0)
        return np.where(inside, level, self.offset)

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "prbs", "order": self.order, "clock_period_s": self.clock_period,
                "amplitude": self.amplitude, "offset": self.offset, "periods": self.periods,
                "taps": list(PRBS_TAPS[self.order]), "period_s": self.duration / self.periods}


@dataclass(frozen=True)
class Chirp(Signal):
    r"""A swept sine, $u(t) = c + a\cos(\varphi(t) + \varphi_0)$ with instantaneous
    frequency $f(t) = \varphi'(t)/2\pi$ sweeping from ``f0`` to ``f1`` over
    $[0, T]$.

    * ``linear``: $f(t) = f_0 + (f_1 - f_0)\,t/T$,
      $\varphi(t) = 2\pi(f_0 t + (f_1 - f_0) t^2 / 2T)$;
    * ``logarithmic``: $f(t) = f_0 k^{t/T}$, $k = f_1/f_0$,
      $\varphi(t) = 2\pi f_0 T (k^{t/T} - 1)/\ln k$ (the same time per octave).

    Before 0 the frequency is ``f0`` and after ``T`` it stays ``f1`` (the phase continues
    smoothly, so the signal is continuously differentiable; $0$ and $T$ are its
    breakpoints). A linear sweep spreads its power almost evenly over $[f_0, f_1]$;
    its crest factor is $\sqrt 2$, like any sinusoid.

    Parameters
    ----------
    f0, f1 : float
        Start and end frequencies in Hz (> 0).
    duration : float
        Sweep time T in seconds (> 0).
    amplitude, offset, phase : float
        $a$, $c$ and $\varphi_0$ (radians).
    method : {"linear", "logarithmic"}
    """

    f0: float
    f1: float
    duration: float
    amplitude: float = 1.0
    offset: float = 0.0
    phase: float = 0.0
    method: str = "linear"

    def __post_init__(self) -> None:
        for name in ("f0", "f1", "duration"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise SettingError(f"Chirp {name} must be finite and > 0; got {v!r}")
        if self.method not in ("linear", "logarithmic"):
            raise SettingError(f"Chirp method must be 'linear' or 'logarithmic'; got "
                               f"{self.method!r}")
        if self.method == "logarithmic" and self.f0 == self.f1:
            raise SettingError("a logarithmic chirp needs f1 != f0 (use Sine for one "
                               "frequency)")

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Start and end of the sweep (the frequency's slope jumps there)."""
        return (0.0, float(self.duration))

    def instantaneous_frequency(self, t: np.ndarray | float) -> np.ndarray:
        """$f(t)$ in Hz."""
        tc = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        if self.method == "linear":
            return self.f0 + (self.f1 - self.f0) * tc / self.duration
        return self.f0 * (self.f1 / self.f0) ** (tc / self.duration)

    def sweep_phase(self, t: np.ndarray | float) -> np.ndarray:
        r"""$\varphi(t)$ in radians (without $\varphi_0$)."""
        t = np.asarray(t, dtype=float)
        T = self.duration
        tc = np.clip(t, 0.0, T)
        if self.method == "linear":
            inside = self.f0 * tc + 0.5 * (self.f1 - self.f0) * tc**2 / T
        else:
            k = self.f1 / self.f0
            inside = self.f0 * T * (k ** (tc / T) - 1.0) / np.log(k)
        # outside the sweep the frequency is held: the phase continues linearly
        before = self.f0 * np.minimum(t, 0.0)
        after = self.f1 * np.maximum(t - T, 0.0)
        return 2.0 * np.pi * (inside + before + after)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return self.offset + self.amplitude * np.cos(self.sweep_phase(t) + self.phase)

    def describe(self) -> dict:
        """Settings for configs."""
        return {"type": "chirp", "f0_hz": self.f0, "f1_hz": self.f1,
                "duration_s": self.duration, "amplitude": self.amplitude,
                "offset": self.offset, "phase_rad": self.phase, "method": self.method}
