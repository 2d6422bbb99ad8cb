"""Excitation signals and schedules."""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id import SettingError
from hopfield_id.signals import (
    Multisine,
    PiecewiseConstant,
    Ramp,
    Step,
    crest_factor,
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
