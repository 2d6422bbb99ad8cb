"""Golden outputs of the robot wing: ``example panda``, ``example panda --closed-loop`` and
``compare panda``, all ``--quick``.

The files ``tests/golden/panda_*.json`` were written by the code at commit f158387, before
the robot plant, its noise, its controller and its file reader moved into the one pipeline
(``simulation/``, ``control/``, ``data/``). The computations are the same floating-point
operations in the same order, so every number must be *equal*, not merely close; measured
when the move was made: a relative difference of 0 on every golden number. The fields of
the recommended estimator (keys naming ``recommended``, its row of the compare table) were
rewritten when its rules changed since (CHANGELOG.md), and the closed loop's consistent
controllers (not in the golden files) are checked against their targets instead; every other number
is still the one of f158387. Timings (``*_us``, ``us_per_sample``) depend on the machine
and are left out of the files, which are compared key by key over the golden keys.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("pinocchio")

from hopfield_id.cli import main

GOLDEN = Path(__file__).parent / "golden"
_ALIASES = {"kf": "kalman", "cls": "continuous_ls", "bgf": "bounded_gain_forgetting"}
#: Keys holding a timing of this machine, not a computed result.
TIMING = ("regressor_plus_replay_us", "regressor_us_per_sample", "us_per_sample",
          "us_per_sample_replay")


def without_timings(value: Any) -> Any:
    """``value`` with every timing key (:data:`TIMING`) removed, at any depth."""
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if k not in TIMING}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def _equal(golden: Any, now: Any, where: str) -> None:
    if isinstance(golden, dict):
        assert isinstance(now, dict), where
        missing = set(golden) - set(now)
        assert not missing, f"{where}: keys missing now: {sorted(missing)}"
        for k in golden:
            _equal(golden[k], now[k], f"{where}.{k}")
        return
    if isinstance(golden, list):
        assert isinstance(now, list) and len(golden) == len(now), where
        for i, (a, b) in enumerate(zip(golden, now, strict=True)):
            _equal(a, b, f"{where}[{i}]")
        return
    if isinstance(golden, float) and math.isnan(golden):
        assert isinstance(now, float) and math.isnan(now), f"{where}: golden nan, now {now!r}"
        return
    if isinstance(golden, str) and golden in _ALIASES:
        golden = _ALIASES[golden]  # an estimator's short name, now its entry's name
    assert golden == now, f"{where}: {golden!r} != {now!r}"


def _check(args: list[str], out: Path, written: str, golden: str,
           added: tuple[str, ...] = ()) -> dict[str, Any]:
    """Run ``args --quick``, compare the file ``written`` with ``golden``; returns the file's
    content as written."""
    assert main([*args, "--quick", "--no-progress", "--out", str(out)]) == 0
    written_now = json.loads((out / written).read_text())
    now = json.loads((out / written).read_text())
    if added:
        # Controllers added since the golden file: they run after the golden ones, whose
        # numbers must not move; the list is compared without them.
        assert now["controllers"][-len(added):] == list(added)
        now["controllers"] = now["controllers"][:-len(added)]
    _equal(json.loads((GOLDEN / golden).read_text()), without_timings(now), golden)
    return written_now


def test_example_panda_summary(tmp_path: Path) -> None:
    _check(["example", "panda"], tmp_path, "summary.json", "panda_example_quick.json")


#: The physically consistent estimator's controllers, appended to the golden ones.
CONSISTENT = ("ce_consistent_unguarded", "ce_consistent_cold_unguarded")
#: The same, never told of the grasp, finding it from their residuals.
DETECTING = ("ce_consistent_detect_unguarded", "ce_consistent_detect_cold_unguarded")


def test_example_panda_closed_loop_metrics(tmp_path: Path) -> None:
    s = _check(["example", "panda", "--closed-loop"], tmp_path, "metrics.json",
               "panda_closed_loop_quick.json", added=CONSISTENT + DETECTING)
    m = s["metrics"]
    # sym(M_hat) is positive definite exactly when the generalised eigenvalues of
    # (M_hat, M) are positive (M is): the two minima over the same samples share their sign.
    for name, v in m.items():
        assert (v["inertia_eigenvalue_min"] > 0) == (v["inertia_ratio_min"] > 0), name
        if v["inertia_ratio_min_estimate"] is not None:
            assert (v["inertia_eigenvalue_min_estimate"] > 0) == (
                v["inertia_ratio_min_estimate"] > 0), name
    # The consistent estimator in the loop without a guard (docs/real-robot.md, "In the
    # control loop"), warm and cold, told of the grasp (PandaClosedLoop.announce_grasp),
    # measured on this run: every estimate a realisable robot, so sym(M_hat) > 0 along the
    # run (smallest eigenvalue 3.7e-3 to 5.6e-3 kg m^2); the payload mass within the 5 %
    # target (0.03 % and 0.05 %); the after-grasp tracking RMS within the 1.5x target of the
    # true-parameter controller's (1.001x and 1.023x).
    true_after = m["fixed_true"]["tracking_rms_after"]
    for name in CONSISTENT:
        c = m[name]
        assert c["status"] == "completed" and c["guard"] is None, name
        assert c["inertia_eigenvalue_min"] == c["inertia_eigenvalue_min_estimate"] > 1e-3, name
        assert c["inertia_ratio_min"] > 0.05, name
        assert c["payload_mass_error_end"] < 0.01, name
        assert c["tracking_rms_after"] / true_after < 1.1, name
    assert s["design"]["consistent"]["announce_grasp"] is True
    assert s["design"]["consistent"]["memory_s"] is None
    # Not told, detecting the grasp (PhysicallyConsistentLS.changeable, the last link, a
    # 10-sample window from the 20 ms delay at 500 Hz), measured on this run: one alarm each,
    # 2 samples (4 ms) after the grasp, none before it nor on the open-loop record of the
    # warm start; 0.994x and 1.015x the true-parameter tracking after the grasp, payload
    # mass within 0.03 % and 0.05 %, sym(M_hat) >= 3.7e-3 kg m^2.
    assert s["design"]["consistent_detect"]["change_window"] == 10
    assert s["design"]["consistent_detect"]["alarms_open_loop_record_before_grasp"] == 0
    for name in DETECTING:
        c = m[name]
        assert c["status"] == "completed" and c["guard"] is None, name
        assert c["alarms"] == 1 and c["alarms_before_grasp"] == 0, name
        assert 1 <= c["detection_delay_samples"] <= 10, name
        assert c["inertia_eigenvalue_min"] == c["inertia_eigenvalue_min_estimate"] > 1e-3, name
        assert c["payload_mass_error_end"] < 0.01, name
        assert c["tracking_rms_after"] / true_after < 1.1, name


@pytest.mark.slow
def test_compare_panda_table_and_identifiability(tmp_path: Path) -> None:
    # 13 min of CPU: kept out of the default run. The table is compared as written
    # (metrics.csv, 6 significant digits, without the timing column us_per_update), the
    # record's identifiability at full precision (its information matrix left out of the
    # file for size: its eigenvalues, condition number and excitation are compared).
    assert main(["compare", "panda", "--quick", "--no-progress", "--out", str(tmp_path)]) == 0
    golden = json.loads((GOLDEN / "panda_compare_quick.json").read_text())
    # The file names three estimators by their aliases (ALIASES: kf, cls, bgf); the rows
    # now carry the entries' names.
    from hopfield_id.estimators.registry import ALIASES

    golden["metrics_csv"] = [{k: ALIASES.get(v, v) if isinstance(v, str) else v
                              for k, v in r.items()} for r in golden["metrics_csv"]]
    with (tmp_path / "metrics.csv").open(newline="") as f:
        rows = [{k: v for k, v in r.items() if k != "us_per_update"} for r in csv.DictReader(f)]
    _equal(golden["metrics_csv"], rows, "metrics.csv")
    now = json.loads((tmp_path / "summary.json").read_text())
    _equal(golden["identifiability_record"], now["identifiability"]["record"],
           "identifiability.record")
