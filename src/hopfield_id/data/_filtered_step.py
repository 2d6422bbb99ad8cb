"""One sample of the filtered regression in one compiled call: the per-sample path of the
derivative-free [`OnlineEstimator`][hopfield_id.simulation.OnlineEstimator].

[`FilteredRegression`][hopfield_id.data.assemble.FilteredRegression] builds a sample from
small NumPy arrays (the filter inputs, two filter advances, the outputs, the regression
row): a dozen array operations of a microsecond each around a few dozen flops.
[`FilteredStep`][hopfield_id.data._filtered_step.FilteredStep] does the same maths on
preallocated buffers: the regression entries by the model's compiled ``row`` function
and everything else (the filter inputs, the advance over the actual step with the previous
input held, the look-ahead of one nominal period with this input, the regression
sample) by one compiled kernel.

The filter arithmetic is written out in a fixed order,
$z^+_{cj} = \\sum_i z_{ci}\\Phi_{ji} + v_c\\Gamma_j$ summed over $i$ from 0 up, each
product and sum rounded once. NumPy's ``state @ phi.T`` goes through BLAS, whose
rounding depends on the BLAS build and the processor (fused multiply-adds, blocking),
so the two agree to the rounding of each step (a relative 1e-16 per sample), not bit
for bit; the test suite bounds the difference of the estimates over a record.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from .._numba_cache import invalidate_if_changed
from ..errors import DataError
from .assemble import FilteredRegression
from .derivatives import _discretise

__all__ = ["FilteredStep"]

# The kernel calls no jitted code of another file; the stamp still follows a Numba upgrade.
invalidate_if_changed(__file__, ())

_jit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
_inline = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy",
                     inline="always")

# Buffer header: order k, channels C, outputs m, regressor entries m n.
_HEADER = 4
#: Largest filter input taken: the square root of the largest float. A linear filter keeps
#: an input in its state for ln(|v|)/(omega T_s) samples, and every regression sample made
#: from a state beyond it squares to inf in the estimator (|A|^2, the gains): one input of
#: 1e300 would have every later sample refused for thousands of samples.
LARGEST_INPUT = 1.7976931348623157e308 ** 0.5


@_inline
def _advance(z: Any, v: Any, vo: int, mem: Any, o_phi: int, o_gam: int, o_new: int,
             k: int, C: int) -> None:
    """``new = z @ phi.T + v[:, None] * gamma``, the sum over ``i`` in increasing order
    (``phi``, ``gamma`` and ``new`` in ``mem`` at the given offsets, ``v`` from ``vo``)."""
    for c in range(C):
        for j in range(k):
            acc = z[c, 0] * mem[o_phi + j * k]
            for i in range(1, k):
                acc = acc + z[c, i] * mem[o_phi + j * k + i]
            mem[o_new + c * k + j] = acc + v[vo + c] * mem[o_gam + j]


@_inline
def _inputs(mem: Any, exprs: Any, row: Any) -> int:
    """Write the filter inputs of ``FilteredRegression.filter_inputs`` (the regressed
    states, the entries of A and -b, the regressor's y evaluated with the derivatives at
    zero) to the input scratch of ``mem``; 1 when one is not finite or beyond
    ``LARGEST_INPUT`` in magnitude, else 0."""
    k = int(mem[0])
    C = int(mem[1])
    m = int(mem[2])
    mn = int(mem[3])
    o_v = _HEADER + m + 2 * (k * k + k) + k
    for i in range(m):
        mem[o_v + i] = row[int(mem[_HEADER + i])]
    for j in range(mn):
        mem[o_v + m + j] = exprs[j]
    for i in range(m):
        mem[o_v + m + mn + i] = -exprs[mn + i]
    for c in range(C):
        if not abs(mem[o_v + c]) <= LARGEST_INPUT:  # NaN fails too
            return 1
    return 0


@_jit
def _refuses(mem: Any, exprs: Any, row: Any) -> int:
    """``_inputs`` on its own: whether the sample is refused, before a step of another
    length pays for its discretisation."""
    return _inputs(mem, exprs, row)


@_jit
def _step(mem: Any, exprs: Any, row: Any, state: Any, held: Any, out: Any,
          code: int) -> int:
    """Advance the filter and write the sample ``[A.ravel(), y]`` to ``out``.

    ``code`` 0: first sample (the filter starts at rest at this input); 1: a step of the
    nominal period; 2: a step of another length (its transition in the buffer). Returns
    1, touching nothing but the input scratch, when an input is not finite or beyond
    ``LARGEST_INPUT`` in magnitude (the filter state would carry it); 0 otherwise.
    Offsets index ``mem`` directly: a view per array would count references to ``mem`` on
    every call.
    """
    k = int(mem[0])
    C = int(mem[1])
    m = int(mem[2])
    mn = int(mem[3])
    o_phi = _HEADER + m
    o_gam = o_phi + k * k
    o_phih = o_gam + k
    o_gamh = o_phih + k * k
    o_scale = o_gamh + k
    o_v = o_scale + k
    o_new = o_v + C
    if _inputs(mem, exprs, row):
        return 1
    if code == 0:
        for c in range(C):
            state[c, 0] = mem[o_v + c]
            for j in range(1, k):
                state[c, j] = 0.0
    else:
        if code == 1:
            _advance(state, held, 0, mem, o_phi, o_gam, o_new, k, C)
        else:
            _advance(state, held, 0, mem, o_phih, o_gamh, o_new, k, C)
        for c in range(C):
            for j in range(k):
                state[c, j] = mem[o_new + c * k + j]
    for c in range(C):
        held[c] = mem[o_v + c]
    # The look-ahead: what the batch filter's step gives at this sample.
    _advance(state, mem, o_v, mem, o_phi, o_gam, o_new, k, C)
    s0 = mem[o_scale]
    s1 = mem[o_scale + 1]
    for j in range(mn):
        out[j] = mem[o_new + (m + j) * k] * s0
    for i in range(m):
        out[mn + i] = mem[o_new + i * k + 1] * s1 - mem[o_new + (m + mn + i) * k] * s0
    return 0


class FilteredStep:
    """The streaming form of a [`FilteredRegression`][hopfield_id.data.assemble.FilteredRegression]:
    one sample's filter advance and regression sample, on buffers made once.

    With $v_k$ the filter inputs of sample $k$ (regressed states, entries of $A$
    and $-b$), $z$ the (scaled) filter state and $h_k = t_k - t_{k-1}$,

    $$
    z_k = \\Phi(h_k)\\,z_{k-1} + \\Gamma(h_k)\\,v_{k-1}, \\qquad
    \\zeta_k = \\Phi(T_s)\\,z_k + \\Gamma(T_s)\\,v_k ,
    $$

    (per channel; $z_0$ the state at rest at $v_0$), and the sample is read from the
    outputs $\\zeta_k$ scaled by $\\omega^j$: $A = F[A]$, $y = sF[x] - F[b]$,
    as
    [`FilteredRegression.from_outputs`][hopfield_id.data.assemble.FilteredRegression.from_outputs]
    reads it.

    Parameters
    ----------
    filtered : FilteredRegression
        The regression and the filter.

    Attributes
    ----------
    channels : int
        Filter channels $C = m + mn + m$ (the rows of a filter state).
    width : int
        Length of a sample buffer: the $mn$ entries of $A$ (row-major) then the
        $m$ of $y$.
    """

    __slots__ = ("_exprs", "_k", "_mem", "_phi_h", "_row", "_ts", "channels", "filtered",
                 "width")

    def __init__(self, filtered: FilteredRegression) -> None:
        reg = filtered.regression
        svf = filtered.svf
        k, m, mn = svf.order, reg.m, reg.m * reg.n
        C = m + mn + m
        phi, gamma = svf.transition
        mem = np.zeros(_HEADER + m + 2 * (k * k + k) + k + C + C * k)
        mem[:_HEADER] = k, C, m, mn
        mem[_HEADER:_HEADER + m] = filtered._states
        o = _HEADER + m
        mem[o:o + k * k] = phi.ravel()
        mem[o + k * k:o + k * k + k] = gamma
        o_scale = o + 2 * (k * k + k)
        mem[o_scale:o_scale + k] = svf.outputs(np.ones((1, k)))[0]
        self.filtered = filtered
        self.channels = C
        self.width = mn + m
        self._k = k
        self._ts = svf.sample_period
        self._mem = mem
        self._phi_h = o + k * k + k  # where a step of another length has its transition
        self._exprs = np.empty(len(reg.compiled.expressions))
        self._row = reg.compiled.row

    def init(self) -> tuple[np.ndarray, np.ndarray]:
        """A filter state and held input to pass to the first call (contents unused)."""
        return np.zeros((self.channels, self._k)), np.zeros(self.channels)

    def __call__(self, row: np.ndarray, state: np.ndarray, held: np.ndarray,
                 out: np.ndarray, dt: float, first: bool) -> None:
        """Take the signal row of one sample.

        Parameters
        ----------
        row : ndarray, shape (p,)
            The model's signal row, float64, its measured derivatives zero.
        state : ndarray, shape (C, order)
            The filter state at the previous time stamp, float64, C-contiguous; advanced
            in place to this one.
        held : ndarray, shape (C,)
            The previous sample's filter input (held over ``dt``); replaced by this one's.
        out : ndarray, shape (width,)
            Receives the regression sample ``[A.ravel(), y]``.
        dt : float
            Time since the previous sample (ignored when ``first``).
        first : bool
            The first sample: the filter starts at rest at its input.

        Raises
        ------
        DataError
            A filter input (a regressed state, an entry of $A$ or of $-b$) that is not
            finite or exceeds ``LARGEST_INPUT`` = 1.34e154 in magnitude, naming it;
            ``state``, ``held`` and ``out`` are left as they were.
        """
        self._row(row, self._exprs)
        if first:
            code = 0
        elif dt == self._ts:
            code = 1
        else:
            # A refused sample costs no discretisation: a run of them makes every gap a
            # step of another length, each a matrix exponential of tens of microseconds.
            if _refuses(self._mem, self._exprs, row):
                raise self._refusal()
            k, o = self._k, self._phi_h
            phi, gamma = _discretise(k, self.filtered.svf.cutoff, dt)
            self._mem[o:o + k * k] = phi.ravel()
            self._mem[o + k * k:o + k * k + k] = gamma
            code = 2
        if _step(self._mem, self._exprs, row, state, held, out, code):
            raise self._refusal()

    def refuses(self, row: np.ndarray) -> bool:
        """Whether the sample of signal row ``row`` (float64, shape (p,)) is refused: a
        filter input not finite or beyond ``LARGEST_INPUT`` in magnitude. Touches no
        filter state."""
        self._row(row, self._exprs)
        return bool(_refuses(self._mem, self._exprs, row))

    def _refusal(self) -> DataError:
        """The error for the inputs the kernel refused, naming the first bad one."""
        C = self.channels
        start = self._mem.size - C - C * self._k  # the inputs' scratch
        inputs = self._mem[start:start + C]
        reg = self.filtered.regression
        m, n = reg.m, reg.n
        c = int(np.flatnonzero(~(np.abs(inputs) <= LARGEST_INPUT))[0])
        if c < m:
            name = f"{self.filtered.model.regressed[c]!r} (a regressed state)"
        elif c < m + m * n:
            i, j = divmod(c - m, n)
            name = f"A[{i}, {j}] (an entry of the regressor)"
        else:
            name = f"b[{c - m - m * n}] (the regressor's output term)"
        value = float(inputs[c])
        why = ("is not finite" if not np.isfinite(value) else
               f"exceeds {LARGEST_INPUT:.3g} in magnitude (the filter would keep it in its "
               "state and every later sample would overflow the estimator's squares)")
        return DataError(f"the filter input {name} is {value:.3g}, which {why}; the sample was "
                         "refused and the filter state left unchanged (rescale the signals "
                         "if such values are real)")
