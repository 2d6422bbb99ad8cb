"""Finite-history (sliding-window) least squares (MATLAB ``recursiveLS``, ``History='Finite'``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from ..errors import SettingError
from . import _engine
from ._settings import estimate_size
from .base import AbstractEstimator, parameter_vector, setting

__all__ = ["SlidingWindowLS"]


_MAX_STATE_FLOATS = 1e8


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class SlidingWindowLS(AbstractEstimator):
    r"""Least squares over the last $L$ samples.

    After sample k the estimate solves

    $$
    R_k\,\hat\theta = r_k, \qquad R_k = \sum_{i=k-L+1}^{k} A_i^\top A_i, \quad
    r_k = \sum_{i=k-L+1}^{k} A_i^\top y_i ,
    $$

    taken as the smallest change $\hat\theta \leftarrow \hat\theta + R_k^+(r_k -
    R_k\hat\theta)$: the exact window solution when $R_k$ is regular, and in an
    unexcited window only the excited directions move (with no excitation at all the
    estimate is held, so nothing winds up). Eigenvalues below ``1e-12`` times the
    largest count as unexcited.

    The state is a ring buffer of the last L contributions $(A_i^\top A_i, A_i^\top
    y_i)$ (packed, so its size does not depend on the number of outputs) with running sums
    $R, r$; the sums are rebuilt from the buffer every L samples so add/subtract
    rounding cannot accumulate. State size $n + 3 + (L + 1)(n(n+1)/2 + n)$.

    Discrete time: ``dt`` is ignored.

    Parameters
    ----------
    window_length : int
        $L \ge n$ samples.
    theta0 : array_like (n,)
        Estimate until the window determines it.
    label : str, optional
    """

    name: ClassVar[str] = "sliding_window"
    covariance_meaning: ClassVar[Literal["least_squares"]] = "least_squares"
    kernel: ClassVar[_engine.Kernel] = _engine.kernel("sliding_window")

    window_length: int = setting(doc="window length L in samples (>= n)", unit="samples")
    theta0: Any = setting(doc="estimate until the window determines it")

    def _validate(self) -> int:
        n, th0 = estimate_size(self.theta0)
        window_length = self.window_length
        if isinstance(window_length, bool) or int(window_length) != window_length:
            raise SettingError(f"window_length must be an integer, got {window_length!r}")
        L = int(window_length)
        if L < n:
            raise SettingError(
                f"window_length must be >= the number of parameters ({n}); a window of "
                f"{L} samples can never determine them"
            )
        # The window lives in the state (n(n+1)/2 + n floats per sample): refuse sizes
        # that could not be allocated rather than fail later with a MemoryError.
        floats = (n * (n + 1) // 2 + n) * (L + 1)
        if floats > _MAX_STATE_FLOATS:
            raise SettingError(
                f"window_length = {L} needs a state of {floats:.3g} floats (> "
                f"{_MAX_STATE_FLOATS:.0e}); use a shorter window or RLS with forgetting"
            )
        self._set("window_length", L)
        self._set("theta0", th0)
        return n

    def _pack(self) -> np.ndarray:
        return np.array([float(self.window_length)])

    def init(self, theta0: Any = None) -> np.ndarray:
        """State ``[theta, count, head, since_refresh, sums, ring buffer]``, buffer empty."""
        th = parameter_vector(self.theta0 if theta0 is None else theta0, self.n, "theta0")
        w = self.n * (self.n + 1) // 2 + self.n
        return np.concatenate([th, np.zeros(3 + w * (self.window_length + 1))])

    def least_squares_weights(self, state: np.ndarray, samples: int, sample_period: float
                              ) -> np.ndarray:
        """1 on the last $L$ samples, 0 before: the window's least-squares problem."""
        del state, sample_period
        w = np.zeros(int(samples))
        w[max(0, int(samples) - self.window_length):] = 1.0
        return w
