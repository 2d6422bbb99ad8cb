"""`hopfield-id estimate` on a real recording from a model file alone (EMPS, DDM form)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hopfield_id.cli import main
from hopfield_id.data import data_path

ROOT = Path(__file__).resolve().parents[1]
PUBLISHED = {"M": 95.1089, "Fv": 203.5034, "Fc": 20.3935, "offset": -3.1648}


def test_estimate_emps_ddm_file_with_rls(tmp_path: Path) -> None:
    out = tmp_path / "emps"
    code = main(
        [
            "estimate",
            str(ROOT / "examples" / "emps_ddm.toml"),
            str(data_path("DATA_EMPS.mat")),
            "--method",
            "rls",
            "--forgetting-factor",
            "1.0",
            "--derivatives",
            "butterworth",
            "--cutoff",
            "100",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    final = summary["final"]
    M = 1.0 / final["a"]
    physical = {"M": M, "Fv": final["b"] * M, "Fc": final["c"] * M, "offset": final["d"] * M}
    # Undecimated 1 kHz data and the acceleration (DDM) residual rather than the force
    # residual of IDIM-LS: measured 0.37 %, 0.45 %, 0.4 %, 0.003 N from the published values.
    assert physical["M"] == pytest.approx(PUBLISHED["M"], rel=0.01)
    assert physical["Fv"] == pytest.approx(PUBLISHED["Fv"], rel=0.01)
    assert physical["Fc"] == pytest.approx(PUBLISHED["Fc"], rel=0.02)
    assert physical["offset"] == pytest.approx(PUBLISHED["offset"], abs=0.1)
    assert summary["signals"]["differentiated"]["qddot"] == {"of": "q", "order": 2}
    assert summary["samples"] == 24841
