"""Excitation signals and schedules."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hopfield_id import SettingError
from hopfield_id.signals import (
    PRBS,
    PRBS_TAPS,
    Chirp,
    Constant,
    Multisine,
    PiecewiseConstant,
    Ramp,
    Step,
    crest_factor,
    maximal_length_sequence,
    schroeder_phases,
)


def test_equal_power_phases_follow_closed_form() -> None:
    # Schroeder eq. 11 with p_l = 1/N reduces to phi_k = -pi k (k - 1) / N.
    for N in (1, 3, 7, 20):
        k = np.arange(1, N + 1)
        np.testing.assert_allclose(schroeder_phases(np.ones(N)), -np.pi * k * (k - 1) / N,
                                   atol=1e-12)


def test_general_powers_follow_eq11() -> None:
    p = np.array([4.0, 1.0, 2.0, 3.0])
    phases = schroeder_phases(p, phi1=0.3)
    q = p / p.sum()
    expected = [0.3 - 2 * np.pi * sum((n - j) * q[j - 1] for j in range(1, n))
                for n in range(1, 5)]
    np.testing.assert_allclose(phases, expected, atol=1e-12)


def test_three_harmonic_crest_factor_matches_reference() -> None:
    # REFERENCE.md 4: three equal harmonics, crest about 2.14 with Schroeder phases (cosines),
    # 2.45 with zero phases (sqrt(6)).
    t = np.linspace(0, 1, 200_001)
    sch = Multisine(frequencies=(1.0, 2.0, 3.0), amplitudes=1.0)
    assert crest_factor(sch(t)) == pytest.approx(2.14, abs=0.01)
    zero = sum(np.cos(2 * np.pi * f * t) for f in (1.0, 2.0, 3.0))
    assert crest_factor(zero) == pytest.approx(np.sqrt(6), rel=1e-4)
    assert crest_factor(sch(t)) < crest_factor(zero)


def test_piecewise_constant_schedule() -> None:
    s = PiecewiseConstant(times=(1.0, 2.0), values=((0, 0), (1, 2), (3, 4)))
    np.testing.assert_array_equal(s(np.array([0.0, 0.999, 1.0, 1.5, 2.0, 9.0])),
                                  [[0, 0], [0, 0], [1, 2], [1, 2], [3, 4], [3, 4]])
    assert s.breakpoints == (1.0, 2.0)
    with pytest.raises(SettingError, match="increasing"):
        PiecewiseConstant(times=(2.0, 1.0), values=((0,), (1,), (2,)))
    with pytest.raises(SettingError, match=r"len\(times\) \+ 1"):
        PiecewiseConstant(times=(1.0,), values=((0,),))


def test_step_and_ramp() -> None:
    np.testing.assert_array_equal(Step(time=1.0, before=2.0, after=5.0)([0.5, 1.0]), [2.0, 5.0])
    np.testing.assert_allclose(Ramp(1.0, 3.0, 0.0, 4.0)([0.0, 2.0, 5.0]), [0.0, 2.0, 4.0])
    with pytest.raises(SettingError):
        Ramp(3.0, 1.0, 0.0, 1.0)


def test_bad_multisine() -> None:
    with pytest.raises(SettingError, match="frequencies"):
        Multisine(frequencies=(0.0, 1.0))
    with pytest.raises(SettingError, match="amplitudes"):
        Multisine(frequencies=(1.0, 2.0), amplitudes=(1.0, 2.0, 3.0))


# -- PRBS and chirp (issue 16, part 6) -------------------------------------------------------


@pytest.mark.parametrize("order", sorted(PRBS_TAPS))
def test_prbs_is_a_maximal_length_sequence(order: int) -> None:
    # The defining property: the 2^n - 1 cyclic windows of n bits are every non-zero n-bit
    # word exactly once (so the register runs through all its non-zero states and the
    # period is exactly 2^n - 1, the taps are primitive). Hence 2^(n-1) ones.
    bits = maximal_length_sequence(order).astype(np.int64)
    P = 2**order - 1
    assert bits.shape == (P,)
    cyc = np.concatenate([bits, bits[: order - 1]])
    words = sum(cyc[i: i + P] << i for i in range(order))
    assert np.array_equal(np.sort(words), np.arange(1, 2**order))
    assert bits.sum() == 2 ** (order - 1)


@pytest.mark.parametrize("order", [3, 7, 10])
def test_prbs_spectrum_is_flat_up_to_the_clock_frequency(order: int) -> None:
    P = 2**order - 1
    # One period at the clock rate, levels +-1: two-valued autocorrelation, i.e. every
    # DFT line but DC carries exactly P + 1 (DC: the one extra "one", X_0 = 1).
    x = 2.0 * maximal_length_sequence(order) - 1.0
    X = np.fft.fft(x)
    assert X[0].real == pytest.approx(1.0)
    np.testing.assert_allclose(np.abs(X[1:]) ** 2, P + 1, rtol=1e-9)
    # The held signal, L samples per bit: line j is the sequence's line times the
    # hold's Dirichlet kernel |sin(pi j/P) / sin(pi j/(P L))| (the sampled sinc(f Tc)),
    # exactly; so the lines below 0.26/Tc are within 1 dB of the first one and the power
    # vanishes at the clock frequency j = P.
    L, Tc = 8, 0.01
    sig = PRBS(order=order, clock_period=Tc, amplitude=2.0, offset=0.5)
    t = (np.arange(P * L) + 0.5) * Tc / L
    u = sig(t)
    assert set(np.unique(u)) == {-1.5, 2.5}
    U = np.fft.fft(u - 0.5) / 2.0
    j = np.arange(1, P * L)
    j = j[j % P != 0]
    dirichlet = np.abs(np.sin(np.pi * j / P) / np.sin(np.pi * j / (P * L)))
    np.testing.assert_allclose(np.abs(U[j]) ** 2 / dirichlet**2, P + 1, rtol=1e-8)
    power = np.abs(U[: P * L // 2]) ** 2
    f = np.arange(P * L // 2) / (P * Tc)
    low = (f > 0) & (f <= 0.26 / Tc)
    assert 10 * np.log10(power[low].min() / power[1]) > -1.0
    assert power[P] < 1e-18 * power[1]


def test_prbs_levels_breakpoints_and_crest_factor() -> None:
    sig = PRBS(order=5, clock_period=0.1, amplitude=1.0, periods=2)
    assert sig.duration == pytest.approx(2 * 31 * 0.1)
    bp = np.asarray(sig.breakpoints)
    assert bp[0] == 0.0 and bp[-1] == pytest.approx(sig.duration)
    # constant between breakpoints, switching at each (inner) one
    mid = 0.5 * (bp[:-1] + bp[1:])
    values = sig(mid)
    assert np.all(values[1:] != values[:-1])
    for a, b, v in zip(bp[:-1], bp[1:], values, strict=True):
        np.testing.assert_array_equal(sig(np.linspace(a, b, 7)[:-1] + 1e-12), v)
    t = np.arange(0, sig.duration, 0.01)
    assert crest_factor(sig(t)) == pytest.approx(1.0)
    # a finite test signal: the offset outside [0, duration)
    np.testing.assert_array_equal(sig(np.array([-1.0, sig.duration, 99.0])), 0.0)
    assert sig.describe()["type"] == "prbs" and sig.describe()["taps"] == [5, 3]
    for bad in ({"order": 1}, {"order": 21}, {"clock_period": 0.0}, {"periods": 0}):
        with pytest.raises(SettingError):
            PRBS(**{"order": 5, "clock_period": 0.1, **bad})


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_instantaneous_frequency(method: str) -> None:
    from scipy.signal import hilbert

    sig = Chirp(f0=0.5, f1=20.0, duration=30.0, method=method, amplitude=2.0)
    # the phase's derivative is the declared frequency (central differences, exact for a
    # quadratic phase up to rounding)
    t = np.linspace(0.0, 30.0, 3001)[1:-1]
    h = 1e-5
    dphi = (sig.sweep_phase(t + h) - sig.sweep_phase(t - h)) / (2 * h)
    np.testing.assert_allclose(dphi / (2 * np.pi), sig.instantaneous_frequency(t), rtol=1e-6)
    assert sig.instantaneous_frequency(0.0) == pytest.approx(0.5)
    assert sig.instantaneous_frequency(30.0) == pytest.approx(20.0)
    if method == "logarithmic":  # equal time per octave
        assert sig.instantaneous_frequency(15.0) == pytest.approx(np.sqrt(0.5 * 20.0))
    # and what the signal actually does: the analytic signal's phase rate, away from the
    # ends of the record, within 2 %
    fs = 500.0
    ts = np.arange(0.0, 30.0, 1 / fs)
    u = sig(ts)
    phase = np.unwrap(np.angle(hilbert(u)))
    f_est = np.gradient(phase, ts) / (2 * np.pi)
    mid = (ts > 3.0) & (ts < 27.0)
    np.testing.assert_allclose(f_est[mid], sig.instantaneous_frequency(ts[mid]), rtol=0.02)
    assert crest_factor(u) == pytest.approx(np.sqrt(2.0), rel=0.01)
    # the sweep's power sits in its band: flat for a linear sweep, ~1/f for a log sweep
    U = np.abs(np.fft.rfft(u)) ** 2
    f = np.fft.rfftfreq(ts.size, 1 / fs)
    assert U[(f >= 0.5) & (f <= 20.0)].sum() / U.sum() > 0.98
    edges = np.linspace(2.0, 18.0, 9)
    density = np.array([U[(f >= a) & (f < b)].mean() * (1.0 if method == "linear" else a)
                        for a, b in itertools.pairwise(edges)])
    assert density.max() / density.min() < (1.2 if method == "linear" else 1.6)


def test_chirp_is_smooth_at_its_ends_and_holds_its_frequencies() -> None:
    sig = Chirp(f0=1.0, f1=4.0, duration=2.0)
    assert sig.breakpoints == (0.0, 2.0)
    eps = 1e-7
    for b in sig.breakpoints:  # continuous with a continuous derivative
        assert sig(b - eps) == pytest.approx(sig(b + eps), abs=1e-5)
        d_left = (sig(b - eps) - sig(b - 2 * eps)) / eps
        d_right = (sig(b + 2 * eps) - sig(b + eps)) / eps
        assert d_left == pytest.approx(d_right, abs=1e-3 * 2 * np.pi * 4)
    np.testing.assert_allclose(sig.instantaneous_frequency([-1.0, 5.0]), [1.0, 4.0])
    with pytest.raises(SettingError):
        Chirp(f0=0.0, f1=1.0, duration=1.0)
    with pytest.raises(SettingError):
        Chirp(f0=1.0, f1=2.0, duration=1.0, method="quadratic")


def test_scenario_files_accept_prbs_and_chirp() -> None:
    from hopfield_id.studies.scenarios import signal_from_spec

    p = signal_from_spec({"type": "prbs", "order": 6, "clock_period": 0.05,
                          "amplitude": 2.0, "periods": 3}, "scenario.inputs.u")
    assert isinstance(p, PRBS) and p.periods == 3
    c = signal_from_spec({"type": "chirp", "f0": 0.1, "f1": 2.0, "duration": 10.0},
                         "scenario.inputs.u")
    assert isinstance(c, Chirp) and c.describe()["f1_hz"] == 2.0


@pytest.mark.parametrize("value", [(5.0, 0.8, 1.5), [1.0], None, "fast"])
def test_constant_refuses_what_is_not_one_number_when_built(value) -> None:
    # A tuple used to be accepted and fail at the first call with "TypeError: float()
    # argument must be ...".
    with pytest.raises(SettingError, match=r"Constant takes one real number; got .*"
                       r"for a constant vector \(e\.g\. theta\) use PiecewiseConstant"):
        Constant(value)
    assert Constant(np.float32(2.0))(np.zeros(3)).tolist() == [2.0, 2.0, 2.0]
