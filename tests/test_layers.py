"""The package's layers, read from the source with ``ast`` (nothing is imported).

The layout follows the pipeline; a layer may import only itself and the layers before
it, so ``paper/`` (the reproductions) could be deleted without breaking the library:

    ground (errors, signals, version, cache) -> model -> robots -> data -> estimators
    -> simulation -> control -> studies -> report -> paper -> cli

Also checked: no import cycle between modules; no module imports the package's face
(``hopfield_id/__init__.py``); no module outside ``estimators/`` reads an estimator's
private fields or its compiled engine; estimators never import SymPy, plotting or the
layers that feed them; only ``report/`` and ``paper/`` draw figures.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "hopfield_id"

LAYERS: dict[str, int] = {
    "_version": 0, "errors": 0, "signals": 0, "_numba_cache": 0, "_safe_write": 0,
    "progress": 0,
    "model": 1,
    "robots": 2,
    "data": 3,
    "estimators": 4,
    "simulation": 5,
    # Controllers run in the closed-loop simulator (whose interface they implement) and
    # wrap estimators for python-control; studies and reproductions use them.
    "control": 6,
    "studies": 7,
    "report": 8,
    "paper": 9,
    "cli": 10,
}
#: Private state of estimator objects (set in ``estimators/base.py``).
ESTIMATOR_PRIVATE = {"_hp", "_state_size", "_module", "_expo", "_box", "_energy",
                     "_checked_state", "_pack", "_validate", "_set", "_set_box"}


def modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imported(module: str, path: Path) -> Iterator[tuple[str, int]]:
    """Absolute names of every module ``module`` imports (top level or inside
    functions), with the line."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            yield target, node.lineno
            for alias in node.names:  # "from . import x" may name a module
                yield f"{target}.{alias.name}", node.lineno


def layer_of(name: str) -> int | None:
    parts = name.split(".")
    if parts[0] != "hopfield_id":
        return None
    if len(parts) == 1:
        return 100  # the package's face
    return LAYERS.get(parts[1])


MODULES = modules()


def test_every_module_has_a_layer() -> None:
    for name in MODULES:
        if name == "hopfield_id":
            continue
        assert layer_of(name) is not None, f"{name} belongs to no layer; add it to LAYERS"


@pytest.mark.parametrize("module", [m for m in MODULES if m != "hopfield_id"])
def test_no_module_imports_a_layer_above_it(module: str) -> None:
    own = layer_of(module)
    assert own is not None
    for target, line in imported(module, MODULES[module]):
        other = layer_of(target)
        if other is None or (target not in MODULES and target.rsplit(".", 1)[0] not in MODULES):
            continue
        assert other <= own, (f"{module} (layer {own}) imports {target} (layer {other}) at "
                              f"line {line}: an upward import")


def test_no_import_cycles() -> None:
    graph: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        deps = set()
        for target, _ in imported(module, path):
            if target in MODULES and target != module:
                deps.add(target)
        graph[module] = deps
    # The package faces (__init__) re-export their submodules: edges from a package to
    # its own children are how Python loads them, not a design dependency.
    for module in graph:
        graph[module] = {d for d in graph[module] if not d.startswith(module + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = [*stack[stack.index(nxt):], nxt]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


@pytest.mark.parametrize("module", [m for m in MODULES if m != "hopfield_id"])
def test_nothing_imports_the_package_face(module: str) -> None:
    for target, line in imported(module, MODULES[module]):
        assert target != "hopfield_id", f"{module} imports the package face at line {line}"


@pytest.mark.parametrize("module", [m for m in MODULES
                                    if not m.startswith("hopfield_id.estimators")])
def test_only_estimators_read_estimator_internals(module: str) -> None:
    tree = ast.parse(MODULES[module].read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in ESTIMATOR_PRIVATE:
            pytest.fail(f"{module} reads .{node.attr} at line {node.lineno}")
    for target, line in imported(module, MODULES[module]):
        private = target.split(".")[2:3]
        assert not (target.startswith("hopfield_id.estimators.") and private
                    and private[0].startswith("_")), (
            f"{module} imports the private {target} at line {line}")


@pytest.mark.parametrize("module", [m for m in MODULES
                                    if m.startswith("hopfield_id.estimators")])
def test_estimators_see_samples_only(module: str) -> None:
    for target, line in imported(module, MODULES[module]):
        top = target.split(".")[0]
        assert top not in ("sympy", "matplotlib", "scipy"), (
            f"{module} imports {target} at line {line}: symbolic work belongs to model/, "
            "figures to report/")


@pytest.mark.parametrize("module", [m for m in MODULES if layer_of(m) is not None
                                    and layer_of(m) < LAYERS["report"]])
def test_only_report_and_paper_draw(module: str) -> None:
    for target, line in imported(module, MODULES[module]):
        assert not target.startswith("matplotlib"), (
            f"{module} imports {target} at line {line}: plotting belongs to report/")


@pytest.mark.parametrize("module", [m for m in MODULES if m.startswith("hopfield_id.cli.")])
def test_commands_are_thin(module: str) -> None:
    # A command parses, calls the library and prints: no numerics, no drawing.
    for target, line in imported(module, MODULES[module]):
        top = target.split(".")[0]
        assert top not in ("numpy", "scipy", "sympy", "numba", "matplotlib"), (
            f"{module} imports {target} at line {line}")
