"""Golden outputs: the numbers the project produced before the redesign of issue 10.

The files in ``tests/golden/`` were written by the code at commit c6ef574 (the last commit
before the modules moved) from ``reproduce all --quick``, ``compare manipulator|nonlip
--quick`` (default estimators), ``sweep examples/sweep_beta_k.toml`` and ``example emps``.
Every later change to the layout must leave them unchanged: each number is compared to
a relative tolerance of 1e-6, and numbers below 1e-10 in magnitude (errors at the rounding
level of their computation) to an absolute one of 1e-10. The cosimulations compile every
estimator's step into one module with the plant, so a change to one kernel moves the last
bits of the others' numbers through the compiler's code generation; measured when the
recommended estimator's kernel was rewritten: 6e-9 relative at most above 1e-10, up to
0.3 relative on numbers of order 1e-11 (an overshoot of 9e-12 % against 1.2e-11 %).
Settings chosen later as new defaults are pinned here explicitly, so these
tests keep guarding the old computations. Entries added later, for estimators that did
not exist then, are marked where they were added: the ``recommended`` entries of
``emps_summary.json`` (issue 13; the numbers of branch ``recommended``, also in
``benchmarks/results/emps_recommended.json``). Files are compared key by key over the
golden keys, so an addition guards itself and leaves the old numbers as they were.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from hopfield_id.cli import main
from hopfield_id.estimators.registry import ALIASES

GOLDEN = Path(__file__).parent / "golden"
ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-6
#: Numbers at the rounding level of their computation (below 1e-10 in magnitude).
ATOL = 1e-10
#: One registry of estimators (issue 10) gave the signal family names of their own; the
#: computations behind them are unchanged.
RENAMED = {"hopfield": "highorder_hopfield", "hopfield_exact": "highorder_hopfield_exact",
           "hopfield_moving": "highorder_hopfield_moving", "gradient": "nonlinear_gradient"}


def _close(a: Any, b: Any, where: str) -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict), where
        missing = set(a) - set(b)
        assert not missing, f"{where}: keys missing now: {sorted(missing)}"
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
        return
    if isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{where}[{i}]")
        return
    if isinstance(a, str) and a in ("nan", "inf", "-inf"):
        a = float(a)
    if isinstance(b, str) and b in ("nan", "inf", "-inf"):
        b = float(b)
    if isinstance(a, float) or isinstance(b, float):
        a, b = float(a), float(b)
        if math.isnan(a):
            assert math.isnan(b), f"{where}: golden nan, now {b}"
            return
        assert math.isclose(a, b, rel_tol=RTOL, abs_tol=ATOL), f"{where}: {a!r} != {b!r}"
        return
    assert a == b, f"{where}: {a!r} != {b!r}"


def _golden(name: str) -> Any:
    return json.loads((GOLDEN / name).read_text())


@pytest.mark.parametrize("experiment", ["manipulator", "nonlip"])
def test_reproduce_quick_metrics(tmp_path: Path, experiment: str) -> None:
    # Issue 12 made the paper's own networks the default; the settings these files were
    # written with are the variant `wide-box`, pinned here.
    assert main(["reproduce", experiment, "--quick", "--variant", "wide-box", "--out",
                 str(tmp_path)]) == 0
    now = json.loads((tmp_path / "metrics.json").read_text())
    golden = _golden(f"reproduce_{experiment}_quick_metrics.json")
    # The claims are decided by the criteria of issue 12 (docs/high-order.md) and written
    # as {key: bool}; the old list of verdicts is not a computation, so it is not compared.
    # Every number the verdicts were read from is.
    golden.pop("claims", None)
    _close(golden, now, experiment)


@pytest.mark.parametrize("scenario", ["manipulator", "nonlip"])
def test_compare_quick_table(tmp_path: Path, scenario: str) -> None:
    assert main(["compare", scenario, "--quick", "--out", str(tmp_path)]) == 0
    now = pd.read_csv(tmp_path / "metrics.csv")
    golden = _golden(f"compare_{scenario}_quick.json")
    # The golden files name three regression estimators by their aliases (ALIASES);
    # their computations are unchanged.
    renamed = RENAMED if scenario == "nonlip" else dict(ALIASES)
    golden = [{**row, "estimator": renamed.get(row["estimator"], row["estimator"])}
              for row in golden]
    # metrics.csv is written with 6 significant digits; the full-precision table is the
    # library's, compared below. Issue 13 added the recommended estimator to the default
    # set of an affine model, in front: the golden rows are those of the others, which must
    # be unchanged, in their order.
    names = [row["estimator"] for row in golden]
    added = ["recommended"] if scenario == "manipulator" else []
    assert list(now["estimator"]) == [*added, *names]
    from hopfield_id.studies.comparison import compare, default_estimators
    from hopfield_id.studies.scenarios import get_scenario

    s = get_scenario(scenario, quick=True)
    result = compare(s, list(default_estimators(s)), timing_repeats=0)
    rows = [{k: v for k, v in r.row().items() if k != "us_per_update"}
            for r in result.metrics if r.estimator in names]
    _close(golden, json.loads(json.dumps(rows, default=float)), scenario)


def test_sweep_example_table(tmp_path: Path) -> None:
    assert main(["sweep", str(ROOT / "examples" / "sweep_beta_k.toml"), "--out",
                 str(tmp_path)]) == 0
    path = tmp_path / "runs.parquet"
    table = pd.read_parquet(path) if path.exists() else pd.read_csv(tmp_path / "runs.csv")
    golden = _golden("sweep_example_quick.json")
    cols = list(golden[0])
    table = table[cols].sort_values(["estimator", "settings", "snr_db", "seed"])
    now = [{k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
           for row in table.to_dict(orient="records")]
    _close(golden, now, "sweep")


def test_example_emps_summary(tmp_path: Path) -> None:
    assert main(["example", "emps", "--quick", "--out", str(tmp_path)]) == 0
    now = json.loads((tmp_path / "summary.json").read_text())
    _close(_golden("emps_summary.json"), now, "emps")
