"""The summary table of ``docs/performance.md`` (and the README's) quote ``latest.json``.

Every row of the table under "## Results (latest.json)" is listed in :data:`ROWS` with the
``latest.json`` values its value cell prints, in order; each printed number must be the
JSON value rounded to the digits printed (``10.4`` matches 10.43 and 10.36, not 10.5).
A row the table gains without an entry here, or a re-measured ``latest.json`` whose
numbers the page no longer shows, fails; the README's performance table is a subset of
the same rows, checked the same way. Nothing is timed; the test reads three files.

(The alternative, generating the table at build time like ``docs/hooks.py`` does for the
settings tables, would leave the Markdown source without numbers for readers of the
repository, and the docs build copies ``docs/`` only, not ``benchmarks/``.)
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "performance.md"
README = ROOT / "README.md"
LATEST = ROOT / "benchmarks" / "results" / "latest.json"

Values = Callable[[dict[str, Any]], list[float]]


def _b7(r: dict[str, Any], m: int, names: tuple[str, ...], key: str) -> list[float]:
    rows = r["B7"]["estimators"]
    if key == "crossing":
        return [rows[f"{n}/m{m}"]["realtime_1khz"]["n"] for n in names]
    if key == "x_baseline_1000":
        return [rows[f"{n}/m{m}"]["x_baseline"][r["B7"]["n"].index(1000)] for n in names]
    return [rows[f"{n}/m{m}"][key] for n in names]


_SEVEN = ("recommended", "hopfield", "gradient", "rls", "projected_rls", "kf", "nlms")
_SQUARE = ("recommended", "rls", "projected_rls", "kf")

#: (bench cell, start of the metric cell) -> the values the value cell prints, in order.
ROWS: dict[tuple[str, str], Values] = {
    ("B1", "Hopfield `run`"): lambda r: [r["B1"]["default"]["steps_per_s"] / 1e6],
    ("B1", "NumPy per-sample loop"): lambda r: [r["B1"]["default"]["ratio_vs_numpy"]],
    ("B1", "ours / the same maths in C"): lambda r: [r["B1"]["default"]["ratio_vs_c"]],
    ("B1", "same with 4 fixed sub-steps"): lambda r: [
        r["B1"]["fixed_4"]["steps_per_s"] / 1e6, r["B1"]["fixed_4"]["ratio_vs_c"]],
    ("B2", "`update()` per sample"): lambda r: [
        r["B2"]["hopfield_us"], r["B2"]["gradient_us"], r["B2"]["rls_us"]],
    ("B2", "`Stream.update()`"): lambda r: [r["B2"]["hopfield_stream_us"]],
    ("B2", "padasip `FilterRLS.adapt`"): lambda r: [
        r["B2"]["padasip_rls_us"], r["B2"]["filterpy_kf_us"]],
    ("B2", "padasip RLS / our"): lambda r: [
        r["B2"]["padasip_rls_over_hopfield"], r["B2"]["padasip_rls_over_hopfield_stream"]],
    ("B2", "`OnlineEstimator.update(t, dict)`"): lambda r: [
        r["B2"]["online_update_us"], r["B2"]["online_over_update"],
        r["B2"]["online_over_regressor_plus_update"]],
    ("B3", "1000 × 30 000 batch"): lambda r: [
        r["B3"]["traj_steps_per_s_1_thread"], r["B3"]["traj_steps_per_s_2_threads"]],
    ("B3", "same, `record_every=N`"): lambda r: [
        r["B3"]["summary_traj_steps_per_s_1_thread"],
        r["B3"]["summary_traj_steps_per_s_2_threads"]],
    ("B3", "the vectorised kernel alone"): lambda r: [
        r["B3"]["lanes_traj_steps_per_s_1_thread"],
        r["B3"]["lanes_traj_steps_per_s_2_threads"]],
    ("B3", "C batch time / ours"): lambda r: [
        r["B3"]["ratio_vs_c_batch_1_thread"], r["B3"]["ratio_vs_c_batch_2_threads"]],
    ("B3", "vectorised / per-trajectory"): lambda r: [
        r["B3"]["lanes_over_scalar_1_thread"], r["B3"]["lanes_over_scalar_2_threads"]],
    ("B4", "m = 1, n = 1000"): lambda r: [
        r["B4"]["m1"]["rls"][-1] / r["B4"]["m1"]["hopfield"][-1],
        r["B4"]["m1"]["rls"][-1] / r["B4"]["m1"]["gradient"][-1]],
    ("B4", "m = 1 log-log slopes"): lambda r: [
        r["B4"]["m1_loglog_slope"][k] for k in ("hopfield", "gradient", "rls", "kalman")],
    ("B4", "m = n/3, n = 1000"): lambda r: [
        r["B4"]["m_n_over_3"]["rls"][-1] / r["B4"]["m_n_over_3"]["hopfield"][-1],
        r["B4"]["m_n_over_3"]["rls"][-1] / r["B4"]["m_n_over_3"]["gradient"][-1]],
    ("B5", "`nonlip`"): lambda r: [1e6 * r["B5"]["nonlip"][k] for k in ("1", "2", "3", "exact")],
    ("B5", "6-parameter model"): lambda r: [
        1e6 * r["B5"]["six"][k] for k in ("1", "2", "3", "exact")],
    ("B6", "import of the dependencies"): lambda r: [
        r["B6"]["import_s"], r["B6"]["cold_s"], r["B6"]["warm_s"]],
    ("B6", "warm / import"): lambda r: [r["B6"]["warm_over_import"]],
    ("B6", "warm `reproduce manipulator`"): lambda r: [r["B6"]["warm_manipulator_s"]],
    ("B7", "m = 1: exponent"): lambda r: _b7(r, 1, _SEVEN, "exponent_large_n"),
    ("B7", "m = 7: exponent"): lambda r: _b7(r, 7, _SEVEN, "exponent_large_n"),
    ("B7", "m = 1: n at which"): lambda r: _b7(r, 1, _SQUARE, "crossing"),
    ("B7", "m = 7: n at which"): lambda r: _b7(r, 7, _SQUARE, "crossing"),
    ("B7", "n = 1000, m = 1, per sample / baseline"): lambda r: _b7(
        r, 1, ("gradient", "nlms", "hopfield", "rls", "recommended"), "x_baseline_1000"),
    ("cold", "`reproduce manipulator --quick`"): lambda r: [
        r["cold_start"]["reproduce_manipulator_quick_s"]],
}

_NUMBER = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?)(?:e([+-]?\d+))?")


def summary_rows(text: str, heading: str = "## Results (latest.json)") -> list[list[str]]:
    """The cells of the rows of the first table after ``heading``."""
    lines = text.split(heading, 1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start + 2:]:  # after the header and its rule
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def matches(printed: str, exponent: str | None, value: float) -> bool:
    """Whether ``value`` rounds to ``printed`` (mantissa of ``printed``e``exponent``)."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    scale = 10.0 ** int(exponent) if exponent else 1.0
    return abs(value / scale - float(printed)) <= 0.5 * 10.0**-decimals * (1 + 1e-9)


def check_rows(rows: list[list[str]], latest: dict[str, Any]) -> set[tuple[str, str]]:
    """Assert that every row prints its ``latest.json`` values; return the keys seen."""
    seen = set()
    for bench, metric, value, *_ in rows:
        keys = [k for k in ROWS if k[0] == bench and metric.startswith(k[1])]
        assert len(keys) == 1, f"no (or more than one) ROWS entry for row {bench} | {metric}"
        seen.add(keys[0])
        expected = ROWS[keys[0]](latest)
        printed = _NUMBER.findall(value)
        assert len(printed) == len(expected), (bench, metric, value, expected)
        for (mantissa, exponent), v in zip(printed, expected, strict=True):
            assert matches(mantissa, exponent, v), (
                f"{bench} | {metric}: prints {mantissa}{'e' + exponent if exponent else ''}, "
                f"latest.json has {v:.6g}")
    return seen


def test_every_summary_number_is_latest_json() -> None:
    latest = json.loads(LATEST.read_text(encoding="utf-8"))
    rows = summary_rows(DOC.read_text(encoding="utf-8"))
    seen = check_rows(rows, latest)
    assert seen == set(ROWS), f"rows missing from the table: {sorted(set(ROWS) - seen)}"


def test_readme_performance_table_is_latest_json() -> None:
    # The README quotes a subset of the rows, the same metrics in the same words.
    latest = json.loads(LATEST.read_text(encoding="utf-8"))
    rows = summary_rows(README.read_text(encoding="utf-8"), "## Performance")
    assert len(check_rows(rows, latest)) >= 10


@pytest.mark.parametrize(("printed", "exponent", "value", "ok"), [
    ("10.4", None, 10.43, True), ("10.4", None, 10.36, True), ("10.4", None, 10.46, False),
    ("149", None, 148.7, True), ("1.9", "7", 1.88e7, True), ("1.9", "7", 2.0e7, False),
])
def test_rounding_rule(printed: str, exponent: str | None, value: float, ok: bool) -> None:
    assert matches(printed, exponent, value) is ok
