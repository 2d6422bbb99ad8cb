"""Derivatives of measured signals, offline and online.

Gray-box models are usually written with time derivatives of measured signals,

$$
y(t) = A\\bigl(q(t), \\dot q(t), \\ddot q(t), \\dots\\bigr)\\,\\theta ,
$$

while only samples $q[k] = q(kT_s)$ plus noise are measured. This module offers three
ways to get the derivatives:

* [`butterworth_derivatives`][hopfield_id.data.butterworth_derivatives] -- zero-phase Butterworth
  low-pass then central differences
  (the recipe of the EMPS benchmark; offline, non-causal);
* [`savgol_derivatives`][hopfield_id.data.savgol_derivatives] -- Savitzky--Golay local polynomial
  fits (offline, non-causal);
* [`StateVariableFilter`][hopfield_id.data.StateVariableFilter] -- a causal linear filter whose
  state *is* the filtered signal
  and its filtered derivatives, computed without any numerical differentiation; this is what
  an online estimator should use.

Offline functions take signals with time on the last axis (``(..., N)``); the streaming
filter takes one row of channel values per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from ..errors import DataError, SettingError

__all__ = ["StateVariableFilter", "butterworth_derivatives", "savgol_derivatives"]


def _positive_float(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SettingError(f"{name} must be a positive number, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise SettingError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _int_at_least(value: object, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise SettingError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _signal(x: ArrayLike, axis: int, minimum: int, why: str) -> np.ndarray:
    array = np.asarray(x, dtype=float)
    if array.ndim == 0:
        raise DataError("signal must have a time axis, got a scalar")
    length = array.shape[axis]
    if length < minimum:
        raise DataError(f"signal has {length} samples along axis {axis}; {why} needs >= {minimum}")
    if not np.all(np.isfinite(array)):
        flat = np.moveaxis(array, axis, -1).reshape(-1, length)
        row, k = np.argwhere(~np.isfinite(flat))[0]
        raise DataError(f"signal is not finite at time index {k} (series {row} of {len(flat)})")
    return array


#: Largest relative error of the Butterworth filter's DC gain from the rounding of its
#: coefficients that `butterworth_derivatives` accepts.
_MAX_GAIN_ERROR = 1e-5


def butterworth_derivatives(
    x: ArrayLike,
    sample_period: float,
    *,
    cutoff: float,
    order: int = 4,
    n_derivatives: int = 2,
    axis: int = -1,
) -> tuple[np.ndarray, ...]:
    """Zero-phase Butterworth low-pass followed by repeated central differences.

    The signal is filtered forward and backward (`scipy.signal.filtfilt`) with a
    Butterworth low-pass of ``order`` and cut-off ``cutoff``, which gives the squared magnitude
    $|H(j\\omega)|^2$ with no phase lag, and then differentiated ``n_derivatives`` times
    by second-order central differences

    $$
    \\dot x[k] \\approx \\frac{x[k+1] - x[k-1]}{2T_s},
    $$

    with one-sided differences $(x[1]-x[0])/T_s$ and $(x[N-1]-x[N-2])/T_s$ at the
    two ends. This is exactly MATLAB ``diffcent`` (and `numpy.gradient` with
    ``edge_order=1``), as used by the EMPS benchmark scripts (Janot, Gautier and Brunot, 2019):
    the low-pass removes the noise that differencing would amplify, the pair is the
    "band-pass filtering" of the inverse-dynamic identification literature.

    Parameters
    ----------
    x : array_like, shape (..., N)
        Samples, time along ``axis``; must be finite.
    sample_period : float
        $T_s$ in seconds.
    cutoff : float
        Cut-off frequency in **hertz** (gain $1/\\sqrt2$ of one pass), below the Nyquist
        frequency $1/(2T_s)$. A common rule is five times the bandwidth of the dynamics.
    order : int, default 4
        Butterworth order.
    n_derivatives : int, default 2
        How many derivatives to return.
    axis : int, default -1
        Time axis of ``x``.

    Returns
    -------
    tuple of numpy.ndarray
        ``(x_f, dx_f, ..., d^n x_f)``: the filtered signal and its ``n_derivatives``
        derivatives, each the shape of ``x``.

    Notes
    -----
    *Edge samples.* ``filtfilt`` is padded as MATLAB's ``filtfilt`` does (odd reflection of
    ``3 * order`` samples, start-up from the steady state), which shortens but does not
    remove the start-up transients at both ends; after $n$ differentiations the first
    and last $n$ samples also use one-sided differences. Drop about
    $5 f_s / f_c$ samples at each end; the EMPS recipe (100 Hz at 1 kHz) drops the first
    49. Interior samples have a truncation error of $O(T_s^2)$ per derivative.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 2, 1e-3)
    >>> x_f, v, a = butterworth_derivatives(np.sin(2 * np.pi * t), 1e-3, cutoff=20.0)
    >>> bool(abs(v[1000] - 2 * np.pi * np.cos(2 * np.pi * t[1000])) < 1e-3)
    True
    """
    ts = _positive_float(sample_period, "sample_period")
    fc = _positive_float(cutoff, "cutoff")
    order = _int_at_least(order, "order", 1)
    n_derivatives = _int_at_least(n_derivatives, "n_derivatives", 0)
    nyquist = 0.5 / ts
    if fc >= nyquist:
        raise SettingError(
            f"cutoff must be below the Nyquist frequency {nyquist:g} Hz "
            f"(sample_period={ts:g} s), got {fc:g} Hz"
        )
    # MATLAB's filtfilt pads 3*(nfilt-1) samples, scipy's default 3*nfilt; the MATLAB choice
    # is what reproduces the published EMPS estimates to four digits.
    padlen = 3 * order
    array = _signal(x, axis, max(padlen + 1, n_derivatives + 2), "butterworth_derivatives")
    import scipy.signal  # imported when used: it costs about a second at start-up

    b, a = scipy.signal.butter(order, fc / nyquist)
    # In this (b, a) form a high order or a cut-off far below the Nyquist frequency loses
    # the filter to rounding (order 8 at 0.004 of Nyquist amplifies by 1e43): the error of
    # its unit DC gain measures the loss, and beyond 1e-5 the result would be wrong.
    with np.errstate(divide="ignore", invalid="ignore"):
        gain_error = float(abs(np.sum(b) / np.sum(a) - 1.0))
    if not gain_error <= _MAX_GAIN_ERROR:
        raise SettingError(
            f"cutoff={fc:g} Hz with order={order} is not representable at the sample period "
            f"{ts:g} s (cut-off {fc / nyquist:.3g} of the Nyquist frequency: the filter's "
            f"coefficients lose {gain_error:.1e} of its gain to rounding); use a lower order "
            "or a higher cut-off, or resample the signal to a longer period first")
    filtered = scipy.signal.filtfilt(b, a, array, axis=axis, padlen=padlen)
    result = [filtered]
    for _ in range(n_derivatives):
        result.append(np.gradient(result[-1], ts, axis=axis, edge_order=1))
    return tuple(result)


def savgol_derivatives(
    x: ArrayLike,
    sample_period: float,
    *,
    window: int,
    polyorder: int,
    n_derivatives: int = 2,
    axis: int = -1,
) -> tuple[np.ndarray, ...]:
    """Smoothed signal and derivatives from Savitzky--Golay local polynomial fits.

    At every sample a polynomial $p_k(\\tau)$ of degree ``polyorder`` is fitted by least
    squares to the ``window`` samples centred on $k$, and

    $$
    x^{(j)}_f[k] = p_k^{(j)}(0), \\qquad j = 0, \\dots, n,
    $$

    computed by `scipy.signal.savgol_filter` with ``deriv=j`` and ``delta=sample_period``.

    Parameters
    ----------
    x : array_like, shape (..., N)
        Samples, time along ``axis``; must be finite.
    sample_period : float
        $T_s$ in seconds.
    window : int
        Window length in samples, odd, greater than ``polyorder`` and at most $N$.
        The smoothing bandwidth is roughly $(\\text{polyorder}+1)/(\\text{window}\\,T_s)$.
    polyorder : int
        Degree of the local polynomial, at least ``n_derivatives``.
    n_derivatives : int, default 2
        How many derivatives to return.
    axis : int, default -1
        Time axis of ``x``.

    Returns
    -------
    tuple of numpy.ndarray
        ``(x_f, dx_f, ..., d^n x_f)``, each the shape of ``x``.

    Notes
    -----
    The first and last ``window // 2`` samples come from one polynomial fitted to the end
    window (``mode="interp"``) and are less accurate; drop them. For a polynomial of degree
    at most ``polyorder`` the results are exact up to rounding.
    """
    ts = _positive_float(sample_period, "sample_period")
    window = _int_at_least(window, "window", 1)
    polyorder = _int_at_least(polyorder, "polyorder", 0)
    n_derivatives = _int_at_least(n_derivatives, "n_derivatives", 0)
    if window % 2 == 0:
        raise SettingError(f"window must be odd, got {window}")
    if polyorder >= window:
        raise SettingError(
            f"polyorder must be < window, got polyorder={polyorder}, window={window}"
        )
    if polyorder < n_derivatives:
        raise SettingError(
            f"polyorder must be >= n_derivatives, got polyorder={polyorder}, "
            f"n_derivatives={n_derivatives}"
        )
    array = _signal(x, axis, window, f"savgol_derivatives with window={window}")
    import scipy.signal  # imported when used: it costs about a second at start-up

    return tuple(
        scipy.signal.savgol_filter(
            array, window, polyorder, deriv=j, delta=ts, axis=axis, mode="interp"
        )
        for j in range(n_derivatives + 1)
    )


def _discretise(order: int, omega: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation $(\\Phi, \\Gamma)$ over a step ``h``."""
    # Scaled states z_j = xi_j / omega**j: dz/dt = omega * (N z + e_{k-1} x) with N the
    # companion matrix of (s + 1)**k, which is well conditioned for any omega.
    k = order
    companion = np.diag(np.ones(k - 1), 1)
    companion[-1, :] = [-math.comb(k, j) for j in range(k)]
    augmented = np.zeros((k + 1, k + 1))
    augmented[:k, :k] = omega * h * companion
    augmented[k - 1, k] = omega * h
    exponential = scipy.linalg.expm(augmented)
    return (np.ascontiguousarray(exponential[:k, :k]),
            np.ascontiguousarray(exponential[:k, k]))


@dataclass(frozen=True)
class StateVariableFilter:
    """Causal state-variable filter giving a signal and its derivatives without differencing.

    The continuous-time prototype is the $k$-fold real pole

    $$
    F(s) = \\frac{\\omega^k}{(s + \\omega)^k},
    $$

    with unit DC gain $F(0) = 1$. The filters $s^j F(s)$, $j = 0, \\dots,
    k-1$, are proper, so a realisation of $F$ whose state is

    $$
    \\xi(t) = \\bigl(F[x],\\; sF[x],\\; \\dots,\\; s^{k-1}F[x]\\bigr)(t)
    $$

    gives the filtered signal and its first $k-1$ filtered derivatives from the signal
    alone. The state obeys $\\dot\\xi_j = \\xi_{j+1}$ for $j < k-1$ and
    $\\dot\\xi_{k-1} = \\omega^k x - \\sum_{j<k} \\binom{k}{j}\\omega^{k-j}\\xi_j$.
    Internally the states are scaled by $\\omega^{-j}$ (so the matrices do not contain
    $\\omega^k$) and the system is discretised exactly for a zero-order-hold input,

    $$
    z[n+1] = \\Phi z[n] + \\Gamma x[n], \\qquad \\Phi = e^{A T_s},\\quad
    \\Gamma = \\int_0^{T_s} e^{A\\tau} B\\,d\\tau ,
    $$

    via the matrix exponential of the augmented matrix $[[A, B], [0, 0]]\\,T_s$.

    **Why filtered regressors are exact.** If a model is linear in constant parameters,
    $y(t) = A(t)\\,\\theta$ with columns of $A$ built from $q, \\dot q,
    \\ddot q, \\dots$, then, because $F$ is linear and time-invariant and $\\theta$
    does not depend on time,

    $$
    F[y] = F[A]\\,\\theta, \\qquad F[\\dot q] = sF[q], \\quad F[\\ddot q] = s^2 F[q],
    $$

    up to a transient from the initial state that decays like $e^{-\\omega t}$. So an
    online estimator can regress $F[y]$ on $F[A]$, whose derivative columns are
    read from this filter's state, instead of on noisy numerical derivatives. This holds
    exactly for the discrete filter too as long as every signal (``y`` and each column) is
    filtered by the *same* filter; the ZOH discretisation only adds an $O(T_s)$ error
    to the derivative relations, the same for all channels to leading order (a delay of about
    $T_s/2$), so the regression error is $O(T_s^2)$.

    Parameters
    ----------
    order : int
        Filter order $k \\ge 1$. To get derivatives up to order $n$, use
        $k \\ge n + 1$.
    cutoff : float
        Pole $\\omega$ in **rad/s** (the -3 dB frequency of $F$ is
        $\\omega\\sqrt{2^{1/k} - 1}$). Choose it above the bandwidth of the dynamics and
        below the noise; the filter's settling time is a few $k/\\omega$.
    sample_period : float
        $T_s$ in seconds.

    Notes
    -----
    The filter has explicit state and no hidden mutation:
    [`init`][hopfield_id.data.StateVariableFilter.init] creates a state,
    [`update`][hopfield_id.data.StateVariableFilter.update] maps ``(state, values)`` to
    ``(new_state, outputs)``, and [`filter`][hopfield_id.data.StateVariableFilter.filter]
    runs the very same step over a whole signal, so batch and streaming results are equal.

    Examples
    --------
    >>> import numpy as np
    >>> svf = StateVariableFilter(order=3, cutoff=20.0, sample_period=1e-3)
    >>> state = svf.init(1)
    >>> for _ in range(2000):
    ...     state, out = svf.update(state, [2.0])
    >>> bool(np.allclose(out, [[2.0, 0.0, 0.0]], atol=1e-9))  # DC gain 1, no derivative
    True
    """

    order: int
    cutoff: float
    sample_period: float
    _phi: np.ndarray = field(init=False, repr=False, compare=False)
    _gamma: np.ndarray = field(init=False, repr=False, compare=False)
    _scale: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        k = _int_at_least(self.order, "order", 1)
        omega = _positive_float(self.cutoff, "cutoff")
        ts = _positive_float(self.sample_period, "sample_period")
        object.__setattr__(self, "order", k)
        object.__setattr__(self, "cutoff", omega)
        object.__setattr__(self, "sample_period", ts)
        with np.errstate(all="ignore"):
            phi, gamma = _discretise(k, omega, ts)
            scale = omega ** np.arange(k, dtype=float)
        # The start-up length 5 k / (omega T_s) samples and the discrete matrices must be
        # finite numbers: a product omega T_s that under- or overflows gives neither.
        product = omega * ts
        if not (0 < product < math.inf and math.isfinite(5 * k / product)) or not all(
                np.all(np.isfinite(a)) for a in (phi, gamma, scale)):
            raise SettingError(
                f"cutoff and sample_period: cutoff = {omega!r} with sample_period = {ts!r} "
                f"(their product {product!r}) and order {k} give a filter whose "
                "discretisation or start-up length is not a finite number; give both in "
                "consistent units (e.g. cutoff in rad/s and sample_period in s) with a "
                "product well inside the float range, such as 0.01 to 1")
        for array in (phi, gamma, scale):
            array.setflags(write=False)
        object.__setattr__(self, "_phi", phi)
        object.__setattr__(self, "_gamma", gamma)
        object.__setattr__(self, "_scale", scale)

    @property
    def transition(self) -> tuple[np.ndarray, np.ndarray]:
        """Discrete matrices $(\\Phi, \\Gamma)$ acting on the scaled state."""
        return self._phi, self._gamma

    def init(self, n_channels: int, initial: ArrayLike | None = None) -> np.ndarray:
        """Create a filter state for ``n_channels`` independent channels.

        Parameters
        ----------
        n_channels : int
            Number of signals filtered in parallel (e.g. $y$ and every regressor
            column).
        initial : array_like, shape (n_channels,), optional
            Start as if each input had been constant at this value forever (filtered value
            equal to it, derivatives zero), which avoids a start-up transient. Default: zero.

        Returns
        -------
        numpy.ndarray, shape (n_channels, order)
            The state: row $c$ holds $\\xi_j/\\omega^j$ of channel $c$.
        """
        n_channels = _int_at_least(n_channels, "n_channels", 1)
        state = np.zeros((n_channels, self.order))
        if initial is not None:
            start = np.asarray(initial, dtype=float).reshape(-1)
            if start.shape != (n_channels,) or not np.all(np.isfinite(start)):
                raise DataError(
                    f"initial must be {n_channels} finite values, got {np.asarray(initial)!r}"
                )
            state[:, 0] = start
        return state

    def _step(self, state: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        new_state = state @ self._phi.T + values[:, None] * self._gamma
        return new_state, new_state * self._scale

    def advance(self, state: np.ndarray, values: ArrayLike, h: float) -> np.ndarray:
        """The state after ``values`` held for ``h`` seconds (exact zero-order hold).

        For ``h`` equal to the sample period this is the state
        [`update`][hopfield_id.data.StateVariableFilter.update] returns, bit
        for bit; any other ``h`` (a dropped sample, timestamp jitter) is discretised
        exactly for that step, so an irregular stream is filtered without error.
        """
        values = np.asarray(values, dtype=float).reshape(-1)
        if h == self.sample_period:
            phi, gamma = self._phi, self._gamma
        else:
            hh = _positive_float(h, "h")
            phi, gamma = _discretise(self.order, self.cutoff, hh)
        return state @ phi.T + values[:, None] * gamma

    def outputs(self, state: np.ndarray) -> np.ndarray:
        """Filtered values and derivatives $s^jF[x_c]$ held in a state."""
        return np.asarray(state) * self._scale

    def update(self, state: np.ndarray, values: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Advance the filter by one sample.

        Parameters
        ----------
        state : numpy.ndarray, shape (n_channels, order)
            State from [`init`][hopfield_id.data.StateVariableFilter.init] or a previous
            [`update`][hopfield_id.data.StateVariableFilter.update]; not modified.
        values : array_like, shape (n_channels,)
            Input samples $x_c[n]$, held constant over $[nT_s, (n+1)T_s)$.

        Returns
        -------
        new_state : numpy.ndarray, shape (n_channels, order)
        outputs : numpy.ndarray, shape (n_channels, order)
            ``outputs[c, j]`` is $s^jF[x_c]$ at the end of the hold interval, i.e. the
            filtered value (``j = 0``) and filtered derivatives ``j = 1 .. order-1``.
        """
        state = np.asarray(state, dtype=float)
        if state.ndim != 2 or state.shape[1] != self.order:
            raise DataError(f"state must have shape (n_channels, {self.order}), got {state.shape}")
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.shape != (state.shape[0],):
            raise DataError(
                f"values must have shape ({state.shape[0]},) to match the state, got {values.shape}"
            )
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            raise DataError(
                f"values[{bad}] = {values[bad]} is not finite; it would corrupt the filter state"
            )
        return self._step(state, values)

    def filter(self, signal: ArrayLike, initial: ArrayLike | None = None) -> np.ndarray:
        """Filter a whole signal with the same step as
        [`update`][hopfield_id.data.StateVariableFilter.update].

        Parameters
        ----------
        signal : array_like, shape (N,) or (N, n_channels)
            Samples, one row per time step.
        initial : array_like, shape (n_channels,), optional
            As in [`init`][hopfield_id.data.StateVariableFilter.init].

        Returns
        -------
        numpy.ndarray, shape (N, order) or (N, n_channels, order)
            ``outputs`` of every [`update`][hopfield_id.data.StateVariableFilter.update], stacked
            along the first axis.
        """
        array = np.asarray(signal, dtype=float)
        if array.ndim not in (1, 2) or array.shape[0] == 0:
            raise DataError(
                f"signal must have shape (N,) or (N, n_channels) with N >= 1, got {array.shape}"
            )
        if not np.all(np.isfinite(array)):
            bad = int(np.argwhere(~np.isfinite(array))[0][0])
            raise DataError(f"signal is not finite at time index {bad}")
        columns = array.reshape(array.shape[0], -1)
        state = self.init(columns.shape[1], initial)
        outputs = np.empty((columns.shape[0], columns.shape[1], self.order))
        for n, row in enumerate(columns):
            state, outputs[n] = self._step(state, row)
        return outputs[:, 0, :] if array.ndim == 1 else outputs
