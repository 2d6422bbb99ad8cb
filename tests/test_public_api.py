"""Everything the README and the docs teach is importable from the top level."""

from __future__ import annotations

import ast
import importlib
import re
import types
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


# -- one public face ------------------------------------------------------------------------
def _gallery_scripts() -> list[Path]:
    """The scripts of the documentation's gallery (``examples_dirs`` in mkdocs.yml)."""
    config = (ROOT / "mkdocs.yml").read_text()
    dirs = re.findall(r"^\s*examples_dirs:\s*(\S+)\s*$", config, re.M)
    assert dirs, "mkdocs.yml names no gallery folder"
    return sorted(p for d in dirs for p in (ROOT / d).glob("*.py"))


def _documented_modules() -> set[str]:
    """Modules the API reference renders (``::: module``), and the command's entry
    module (``[project.scripts]``)."""
    targets = {m for page in (ROOT / "docs" / "api").glob("*.md")
               for m in re.findall(r"^::: (hopfield_id[\w.]*)\s*$", page.read_text(), re.M)}
    scripts = re.findall(r'^\S+ = "(hopfield_id[\w.]*):\w+"', (ROOT / "pyproject.toml")
                         .read_text(), re.M)
    return targets | set(scripts)


def _imports(code: str) -> list[tuple[str, str]]:
    """(module, name) of every ``hopfield_id`` import in ``code`` (``import a.b``: (a.b, ""))."""
    out: list[tuple[str, str]] = []
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("hopfield_id"):
            out += [(str(node.module), a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names if a.name.startswith("hopfield_id")]
    return out


def _examples() -> list[tuple[str, str]]:
    """(where, code) of every Python example: the pages' code blocks and the gallery."""
    blocks = [(page.name, code) for page in PAGES for code in _python_blocks(page)]
    return blocks + [(p.name, p.read_text()) for p in _gallery_scripts()]


def test_the_gallery_is_found() -> None:
    names = {p.name for p in _gallery_scripts()}
    assert {"first_model.py", "small_sweep.py", "dc_motor_csv.py"} <= names, names


def test_every_import_of_an_example_is_public() -> None:
    documented = _documented_modules()
    bad = []
    for where, code in _examples():
        for module, name in _imports(code):
            if module == "hopfield_id":
                if name not in hopfield_id.__all__ and name not in hopfield_id.OPTIONAL_NAMES:
                    bad.append(f"{where}: {name} is not in hopfield_id.__all__")
                continue
            if module not in documented:
                bad.append(f"{where}: {module} is not a documented module")
                continue
            if name and name not in getattr(importlib.import_module(module), "__all__", ()):
                bad.append(f"{where}: {module}.{name} is not in its module's __all__")
    assert not bad, "\n".join(bad)


def test_the_executed_examples_import_only_from_the_top_level() -> None:
    # The gallery shows the public face: everything it uses is one import away.
    for path in _gallery_scripts():
        if path.name == "dc_motor_csv.py" or path.name == "emps_real_data.py":
            continue  # the command line's entry point, and the EMPS study
        for module, name in _imports(path.read_text()):
            assert module == "hopfield_id", f"{path.name} imports {name} from {module}"


def test_no_typing_or_stdlib_name_is_exported() -> None:
    for name in {*hopfield_id.__all__, *dir(hopfield_id)} - {"__version__", "OPTIONAL_NAMES"}:
        assert name not in {"Any", "TYPE_CHECKING", "annotations", "importlib"}, name
        assert not name.startswith("_"), name
        value = getattr(hopfield_id, name)
        assert not isinstance(value, types.ModuleType), name
        if isinstance(value, type | types.FunctionType):
            assert value.__module__.startswith("hopfield_id."), (name, value.__module__)


def test_the_public_names_are_written_once() -> None:
    tree = ast.parse((ROOT / "src" / "hopfield_id" / "__init__.py").read_text())
    listed = [node.value.partition("=")[0] for node in ast.walk(tree)
              if isinstance(node, ast.Constant) and isinstance(node.value, str)
              and re.fullmatch(r"[A-Za-z_]\w*(=\w+)?", node.value)
              and not node.value.startswith("hopfield_id")]
    public = {*hopfield_id.__all__, *hopfield_id.OPTIONAL_NAMES} - {"__version__"}
    counts = {name: listed.count(name) for name in public}
    assert all(c == 1 for c in counts.values()), {n: c for n, c in counts.items() if c != 1}
    assert hopfield_id.__all__ == ["__version__", *sorted(public - set(
        hopfield_id.OPTIONAL_NAMES))]
    assert not set(hopfield_id.__all__) & set(hopfield_id.OPTIONAL_NAMES)


def test_the_names_the_examples_reached_inside_are_top_level() -> None:
    from hopfield_id.estimators._stream import Stream
    from hopfield_id.report.diagnostics import diagnostics_text
    from hopfield_id.studies.sweep import run_sweep

    assert hopfield_id.Stream is Stream
    assert hopfield_id.run_sweep is run_sweep
    assert hopfield_id.diagnostics_text is diagnostics_text


def test_star_import_gives_every_name() -> None:
    namespace: dict[str, object] = {}
    exec("from hopfield_id import *", namespace)
    assert set(hopfield_id.__all__) <= set(namespace)
