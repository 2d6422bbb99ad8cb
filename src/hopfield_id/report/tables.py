"""Writing result tables.

Long numeric time series (tens of thousands of rows) are written with
`numpy.savetxt`, about four times faster than `pandas.DataFrame.to_csv`
with a float format, which formats each value in Python; the file is the same CSV.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._safe_write import open_output

__all__ = ["json_default", "strict_json", "write_csv"]


def write_csv(table: pd.DataFrame, path: str | Path, *, significant: int = 10,
              root: str | Path | None = None) -> None:
    """Write ``table`` as CSV with a header row and no index, through
    `hopfield_id._safe_write.open_output` (never through a link).

    Parameters
    ----------
    table : pandas.DataFrame
    path : path
    significant : int
        Significant digits of floating-point values (``%.<significant>g``).
    root : path, optional
        The output folder ``path`` lies in (default: its own folder).
    """
    # pandas extension dtypes (strings, categories) are not NumPy dtypes.
    numeric = all(isinstance(dt, np.dtype) and dt.kind in "iuf" for dt in table.dtypes)
    with open_output(path, "w", root=root, newline="", what="table") as f:
        if not numeric or any("," in str(c) or '"' in str(c) for c in table.columns):
            table.to_csv(f, index=False, float_format=f"%.{significant}g", lineterminator="\n")
            return
        np.savetxt(f, table.to_numpy(dtype=float), delimiter=",", fmt=f"%.{significant}g",
                   header=",".join(str(c) for c in table.columns), comments="")


def finite_for_json(obj: Any) -> Any:
    """``obj`` with non-finite floats (at any depth of dicts, lists, tuples and arrays) as
    strings, so that ``json.dumps`` writes valid JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, dict):
        return {k: finite_for_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_for_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return finite_for_json(obj.tolist())
    return obj


def json_default(obj: Any) -> Any:
    """``json.dumps(default=...)`` for NumPy values and non-finite floats (as strings)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def strict_json(obj: Any) -> Any:
    """``obj`` with every non-finite float written as a string (``"inf"``, ``"nan"``), the
    convention of [`json_default`][hopfield_id.report.tables.json_default], which ``json.dumps``
    never calls for a float: the
    file is then strict JSON (e.g. ``memory = inf``, no forgetting, in a config)."""
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict_json(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj
