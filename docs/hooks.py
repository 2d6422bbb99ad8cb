"""MkDocs hook: tables generated from the code at build time, so they never drift.

A page writes ``<!-- settings: NAME -->`` (NAME a key of
:data:`hopfield_id.estimators.registry.ESTIMATORS`) and gets the table of that estimator's
declared settings (doc and unit from each ``setting()``'s metadata, default, and what
``compare`` and ``estimate`` use); ``<!-- estimators -->`` gives the table of the registry.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

_MARKER = re.compile(
    r"<!--\s*(settings:\s*(?P<name>[a-z_]+)|(?P<what>estimators|public-api))\s*-->")
_PROBLEM = ("lower", "upper", "theta0", "model")


def _value(v: Any) -> str:
    if v is dataclasses.MISSING:
        return "**required**"
    if v is None:
        return "`None`"
    return f"`{v!r}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def settings_table(name: str) -> str:
    """The Markdown table of the settings of registry entry ``name``."""
    from hopfield_id.estimators.registry import ESTIMATORS

    entry = ESTIMATORS[name]
    rows = ["| setting | meaning | unit | default | set by the problem / entry | "
            "`compare` | `estimate` |",
            "|---|---|---|---|---|---|---|"]
    for f in entry.cls.settings():
        meta = f.metadata
        fixed = ("the model's box / start" if f.name in _PROBLEM
                 else f"`{entry.identity[f.name]!r}` (this entry)" if f.name in entry.identity
                 else "")
        if f.name == entry.main or (entry.main == "window_seconds"
                                    and f.name == "window_length") or (
                entry.main == "gain_scale" and f.name == "gain"):
            unit = f" {entry.unit}" if entry.unit else ""
            via = f" (as `{entry.main}`)" if entry.main != f.name else ""
            compare = f"main setting{via}, default `{entry.default:g}`{_cell(unit)}"
        else:
            compare = _value(entry.study[f.name]) if f.name in entry.study else ""
        est = (_value(entry.cli_defaults[f.name]) if f.name in entry.cli_defaults
               else "" if f.name in _PROBLEM or f.name in entry.identity
               else f"`--{f.name.replace('_', '-')}`")
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        rows.append(f"| `{f.name}` | {_cell(meta.get('doc', ''))} | "
                    f"{_cell(meta.get('unit', '')) or '—'} | {_value(default)} | {fixed} | "
                    f"{compare} | {est} |")
    grid = ", ".join(f"{v:g}" for v in entry.grid)
    unit = f" ({entry.unit})" if entry.unit else ""
    rows.append("")
    rows.append(f"Registry entry `{name}` ({entry.cls.__name__}, family `{entry.family}`"
                f"{', bounded' if entry.bounded else ''}): main setting `{entry.main}`{unit}, "
                f"comparison default `{entry.default:g}`, `compare --tune` grid {grid}.")
    return "\n".join(rows)


def estimators_table() -> str:
    """The Markdown table of every registry entry, linking its page."""
    from hopfield_id.estimators.registry import ESTIMATORS

    rows = ["| name | class | family | bounded | main setting | summary |",
            "|---|---|---|---|---|---|"]
    for name, e in ESTIMATORS.items():
        page = _PAGE.get(name, name)
        unit = f" [{e.unit}]" if e.unit else ""
        rows.append(f"| [`{name}`]({page}.md) | `{e.cls.__name__}` | {e.family} | "
                    f"{'yes' if e.bounded else 'no'} | `{e.main}`{_cell(unit)} | "
                    f"{_cell(e.summary)} |")
    return "\n".join(rows)


# The three high-order entries share one page.
_PAGE = {"highorder_hopfield_exact": "highorder_hopfield",
         "highorder_hopfield_moving": "highorder_hopfield"}


_SHADOWED = {"hopfield_id.simulation.measure": "hopfield_id.simulation.measure.measure"}


def public_api() -> str:
    """The names of ``hopfield_id.__all__``, each linked to where the reference renders it
    (the module it is imported from, as in ``hopfield_id._LAZY``)."""
    import hopfield_id

    where = {**hopfield_id._LAZY,
             **{k: v.replace(":", ".").rsplit(".", 1)[0]
                for k, v in hopfield_id.OPTIONAL_NAMES.items()}}
    attribute = {k: v.rsplit(":", 1)[1] for k, v in hopfield_id.OPTIONAL_NAMES.items()}
    rows = ["| name | documented in |", "|---|---|"]
    for name in sorted({*hopfield_id.__all__, *hopfield_id.OPTIONAL_NAMES}, key=str.lower):
        module = where.get(name)
        if module is None:
            rows.append(f"| `{name}` | `hopfield_id` |")
            continue
        target = f"{module}.{attribute.get(name, name)}"
        # A function named like its module (``simulation.measure``) is found by the
        # path of its definition.
        target = _SHADOWED.get(target, target)
        rows.append(f"| [`{name}`][{target}] | `{module}` |")
    return "\n".join(rows)


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """Replace the markers of a page by the generated tables."""

    def replace(match: re.Match[str]) -> str:
        name = match.group("name")
        if name:
            return settings_table(name)
        return estimators_table() if match.group("what") == "estimators" else public_api()

    return _MARKER.sub(replace, markdown)
