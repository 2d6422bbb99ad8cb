"""The identifiability and uncertainty diagnostics of the EMPS example (issue 16, part 2):
the numbers docs/emps.md quotes, from the same regression."""

from __future__ import annotations

import numpy as np
import pytest

from hopfield_id.report.emps import identifiability_text
from hopfield_id.studies.emps import excitation, run_emps


@pytest.fixture(scope="module")
def result() -> dict:
    return run_emps(diagnostics=False)


def test_emps_identifiability_agrees_with_the_excitation_evidence(result: dict) -> None:
    ident = result["identifiability"].identifiability
    ev = np.array(excitation(result["A"])["eigenvalues_DRD"])
    np.testing.assert_allclose(ident.eigenvalues, ev, rtol=1e-10)
    assert ident.rank == 4 and ident.identified
    assert ident.condition_number == pytest.approx(ev[-1] / ev[0], rel=1e-12)
    # the least excited direction: Fv against Fc (docs/emps.md)
    weak = dict(ident.weakest[0].dominant(0.2))
    assert set(weak) == {"Fv", "Fc"} and weak["Fv"] * weak["Fc"] < 0
    assert ident.window_seconds == pytest.approx(5.0)


def test_emps_deviations_are_the_sandwich_of_coloured_residuals(result: dict) -> None:
    # The record's Fisher deviations are the textbook least-squares ones,
    # sqrt(sigma^2 diag (A^T A)^-1), for every estimator. The residuals of this real
    # record are strongly coloured (a Bartlett bandwidth of hundreds of samples), so the
    # sandwich deviations of RLS (P0 = 1e4 I, a weak prior, least squares over the whole
    # record) are several times larger. The recommended estimator's drift rule shortens
    # its memory here (the residual variance grows along the record), and its sandwich
    # deviations grow like the square root of the record over its effective samples.
    A, y = result["A"], result["y"]
    G = np.linalg.inv(A.T @ A)
    theta = G @ A.T @ y
    s2 = np.sum((y - A @ theta) ** 2) / (A.shape[0] - 4)
    formula = np.sqrt(s2 * np.diag(G))
    names = ("M", "Fv", "Fc", "offset")
    diag = result["identifiability"].estimators
    for name in ("rls", "recommended", "hopfield"):
        np.testing.assert_allclose([diag[name].fisher_std[p] for p in names], formula,
                                   rtol=1e-3, err_msg=name)
        assert diag[name].box_warnings == (), name
    rls, rec = diag["rls"], diag["recommended"]
    assert rls.std_source == rec.std_source == "hac_newey_west"
    assert rls.hac_bandwidth > 100
    std = np.array([rls.std[p] for p in names])
    assert np.all(std > 3 * formula)
    assert rls.effective_samples == A.shape[0]
    assert rec.effective_samples < 0.5 * A.shape[0]
    ratio = np.array([rec.std[p] for p in names]) / std
    expected = np.sqrt(A.shape[0] / rec.effective_samples)
    # measured 0.91-1.09 of it: the coloured residuals differ between the two windows
    np.testing.assert_allclose(ratio / expected, 1.0, atol=0.15)
    assert diag["hopfield"].std_source == "not_available"


def test_emps_table_is_readable(result: dict) -> None:
    text = identifiability_text(result)
    assert "rank 4 of 4" in text and "true" in text and "published" in text
    assert all(len(line) <= 100 for line in text.splitlines())
    summary = result["summary"]
    assert summary["identifiability"]["record"]["rank"] == 4
    assert summary["validation"]["rls"]["force_fit_percent"] == pytest.approx(
        100 * (1 - summary["validation"]["rls"]["force_nrmse"]))
