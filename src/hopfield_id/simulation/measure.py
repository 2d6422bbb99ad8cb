"""Measure a simulated plant: seeded additive white noise on its signals.

Second stage of the pipeline ``simulate_plant -> measure -> replay``. The one noise
convention of the project lives here: one generator ``numpy.random.default_rng(seed)``,
one draw of N normals per noisy signal in the order given, each with its own standard
deviation (given, or set by an SNR against that signal's own power). A sensor that
records a group of signals together (a robot's joint torques) draws them sample by sample
instead (``by="sample"``), and a quantiser ([`quantise`][hopfield_id.simulation.measure.quantise])
models an encoder count or
a current-sensor LSB; [`MeasurementNoise`][hopfield_id.simulation.measure.MeasurementNoise] is that
measurement of a robot record.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..data.record import Record
from ..errors import SettingError
from .plant import PlantRecord

__all__ = ["MeasurementNoise", "draw_noise", "joint_vector", "measure", "noise_std_for_snr",
           "quantise"]


def noise_std_for_snr(signal: np.ndarray, snr_db: float) -> float:
    """Standard deviation of white noise giving ``snr_db`` against ``signal``'s power."""
    power = float(np.mean(np.asarray(signal, dtype=float) ** 2))
    return float(np.sqrt(power / 10 ** (snr_db / 10)))


def draw_noise(signal_names: Sequence[str], n_samples: int, noise_std: Mapping[str, Any],
               seed: int | np.random.Generator | None, *,
               by: Literal["signal", "sample"] = "signal") -> np.ndarray:
    """The noise matrix (N, p) of the project's convention (module docs).

    Parameters
    ----------
    signal_names : sequence of str
        The p columns of the result.
    n_samples : int
        N, its rows.
    noise_std : mapping of str to float
        Standard deviation per noisy signal, in the order the draws are made.
    seed : int or numpy.random.Generator or None
        Seed of ``numpy.random.default_rng`` (required with noise), or a generator that
        several draws share in turn.
    by : {"signal", "sample"}
        ``"signal"``: N normals per signal, one signal after the other. ``"sample"``: one
        standard normal per named signal and sample, sample after sample (the draws of a
        sensor that records the named signals together), each column scaled by its
        standard deviation (every named signal is drawn, a zero one too).
    """
    noise = np.zeros((n_samples, len(signal_names)))
    if not noise_std:
        return noise
    if seed is None:
        raise SettingError("seed is required when noise is added, so runs are reproducible")
    if by not in ("signal", "sample"):
        raise SettingError(f"by must be 'signal' or 'sample', got {by!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    names = list(signal_names)
    for name, std in noise_std.items():
        if name not in names:
            raise SettingError(f"noise names signal {name!r}; signals are {tuple(signal_names)}")
        if not (np.isfinite(std) and std >= 0):
            raise SettingError(f"noise_std[{name!r}] must be finite and >= 0; got {std}")
    if by == "sample":
        cols = [names.index(name) for name in noise_std]
        stds = np.array([float(v) for v in noise_std.values()])
        noise[:, cols] = stds * rng.standard_normal((n_samples, len(cols)))
        return noise
    for name, std in noise_std.items():
        noise[:, names.index(name)] += rng.normal(0.0, std, size=n_samples)
    return noise


def quantise(values: np.ndarray, step: float | None) -> np.ndarray:
    r"""Mid-tread quantiser $Q_\Delta(x) = \Delta\,\mathrm{round}(x/\Delta)$ (an
    encoder count, a current-sensor LSB); ``step`` None leaves ``values`` as they are."""
    return values if step is None else step * np.round(values / step)


def joint_vector(value: Any, n: int, name: str, *, nonnegative: bool = False) -> np.ndarray:
    """``value`` (a number or ``n`` numbers, one per joint) as a checked array (n,)."""
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise SettingError(
            f"{name} must be a number or an array of {n} numbers (one per joint), got {value!r}"
        ) from None
    if not np.all(np.isfinite(a)) or (nonnegative and np.any(a < 0)):
        raise SettingError(
            f"{name} must be finite{' and >= 0' if nonnegative else ''}, got {a}"
        )
    return a


def measure(
    plant: PlantRecord,
    *,
    noise_std: Mapping[str, float] | None = None,
    snr_db: float | None = None,
    noisy_signals: Sequence[str] | None = None,
    seed: int | None = None,
) -> Record:
    """The measured record of ``plant``: its signals plus seeded white noise.

    Parameters
    ----------
    plant : PlantRecord
        From [`simulate_plant`][hopfield_id.simulation.simulate_plant].
    noise_std : mapping of str to float, optional
        Standard deviation of the noise on each named signal.
    snr_db : float, optional
        Instead of ``noise_std``: the same signal-to-noise ratio on every signal of
        ``noisy_signals``, each against its own power (``inf`` or None: noise free).
    noisy_signals : sequence of str, optional
        With ``snr_db``: which signals are noisy (default every signal that is not an
        input: inputs are commanded, hence known exactly).
    seed : int, optional
        Seed of the noise; required when noise is added.

    Returns
    -------
    Record
        With regression samples when the model is affine, and the true parameters.
    """
    model = plant.model
    Z = plant.signals()
    names = tuple(model.signals)
    if noise_std and snr_db is not None:
        raise SettingError("give noise_std or snr_db, not both")
    stds: dict[str, float] = dict(noise_std or {})
    if snr_db is not None and np.isfinite(snr_db):
        chosen = tuple(noisy_signals) if noisy_signals else tuple(
            s for s in names if s not in model.inputs)
        for s in chosen:
            if s not in names:
                raise SettingError(f"noisy_signals names {s!r}; signals are {names}")
        stds = {s: noise_std_for_snr(Z[:, names.index(s)], snr_db) for s in chosen}
    elif noisy_signals and snr_db is None:
        raise SettingError("noisy_signals needs snr_db")
    if stds:
        Z = Z + draw_noise(names, Z.shape[0], stds, seed)
    regression = model.linear_regression().samples(Z) if model.is_affine else None
    return Record(model=model, t=plant.t, signals=Z, sample_period=float(plant.sample_period),
                  regression=regression, theta=plant.theta, noise_std=stds)


@dataclass(frozen=True)
class MeasurementNoise:
    """Measurement noise on the recorded joint torques and positions.

    Torques: $\\tilde\\tau = Q_{\\Delta_\\tau}(\\tau + \\sigma_\\tau\\varepsilon)$,
    positions likewise, with $\\varepsilon$ standard normal (independent per sample and
    joint) and $Q_\\Delta(x) = \\Delta\\,\\mathrm{round}(x/\\Delta)$ a mid-tread
    quantiser (an encoder count, a current-sensor LSB).

    Attributes
    ----------
    seed : int
        Seed of the noise (required: no hidden randomness).
    torque_std : float or array_like (N,)
        $\\sigma_\\tau$ in N m (or N), absolute.
    torque_relative : float
        Alternatively $\\sigma_{\\tau,j}$ as a fraction of joint $j$'s RMS torque
        over the record (0.01 is "1 % torque noise"); at most one of the two may be set.
    position_std : float or array_like (N,)
        $\\sigma_q$ in rad (or m).
    torque_quantum, position_quantum : float, optional
        Quantisation steps $\\Delta$, or None.
    """

    seed: int
    torque_std: Any = 0.0
    torque_relative: float = 0.0
    position_std: Any = 0.0
    torque_quantum: float | None = None
    position_quantum: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise SettingError(f"MeasurementNoise.seed must be an integer, got {self.seed!r}")
        if not (isinstance(self.torque_relative, (int, float))
                and 0 <= self.torque_relative < math.inf):
            raise SettingError(
                f"MeasurementNoise.torque_relative must be >= 0, got {self.torque_relative!r}")
        if self.torque_relative > 0 and np.any(np.asarray(self.torque_std) != 0):
            raise SettingError("give torque_std or torque_relative, not both")
        for field in ("torque_quantum", "position_quantum"):
            v = getattr(self, field)
            if v is not None and not (isinstance(v, (int, float)) and 0 < v < math.inf):
                raise SettingError(f"MeasurementNoise.{field} must be None or > 0, got {v!r}")

    def apply(self, q: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured ``(q, tau)`` from exact arrays of shape (S, N):
        [`draw_noise`][hopfield_id.simulation.measure.draw_noise] by
        sample on the torques, then on the positions, from one generator, and
        [`quantise`][hopfield_id.simulation.measure.quantise]."""
        rng = np.random.default_rng(self.seed)
        S, N = q.shape
        if self.torque_relative > 0:
            s_tau = self.torque_relative * np.sqrt(np.mean(tau**2, axis=0))
        else:
            s_tau = joint_vector(self.torque_std, N, "torque_std", nonnegative=True)
        s_q = joint_vector(self.position_std, N, "position_std", nonnegative=True)
        joints = [str(j) for j in range(N)]
        # Both draws always happen, so the torque noise does not depend on position_std.
        tau_m = tau + draw_noise(joints, S, dict(zip(joints, s_tau, strict=True)), rng,
                                 by="sample")
        q_m = q + draw_noise(joints, S, dict(zip(joints, s_q, strict=True)), rng, by="sample")
        return quantise(q_m, self.position_quantum), quantise(tau_m, self.torque_quantum)
