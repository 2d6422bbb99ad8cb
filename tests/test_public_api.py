"""Everything the README and the docs teach is importable from the top level."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import hopfield_id

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.+?)\n```", path.read_text(), re.S)


def _names(code: str) -> set[str]:
    """Names imported from ``hopfield_id`` or any of its modules in a code block."""
    out: set[str] = set()
    tree = ast.parse(code)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("hopfield_id"):
            out |= {a.name for a in node.names}
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_names_in_code_blocks_are_top_level(page: Path) -> None:
    for code in _python_blocks(page):
        for name in _names(code):
            assert hasattr(hopfield_id, name), (
                f"{page.name} teaches {name!r}, which is not importable from hopfield_id")
            assert name in hopfield_id.__all__ or name in hopfield_id.OPTIONAL_NAMES, (
                f"{name!r} is missing from hopfield_id.__all__")


def test_all_is_complete_and_real() -> None:
    for name in hopfield_id.__all__:
        assert hasattr(hopfield_id, name), name
    # Every estimator class of the registry is exported.
    for entry in hopfield_id.ESTIMATORS.values():
        assert getattr(hopfield_id, entry.cls.__name__) is entry.cls


def test_the_recommended_estimator_is_top_level() -> None:
    # Issue 13: the default estimator, its class and its competitor.
    from hopfield_id.estimators import BoxLeastSquares, ProjectedRLS, recommended_estimator

    assert hopfield_id.recommended_estimator is recommended_estimator
    assert hopfield_id.BoxLeastSquares is BoxLeastSquares
    assert hopfield_id.ProjectedRLS is ProjectedRLS
    for name in ("BoxLeastSquares", "ProjectedRLS", "recommended_estimator"):
        assert name in hopfield_id.__all__
