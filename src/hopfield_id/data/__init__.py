"""Data: bundled benchmark files, recordings, derivatives and the measured record.

* [`data_path`][hopfield_id.data.data_path] — the bundled files (EMPS, cascaded tanks; citations in
  ``SOURCE.md``);
* [`load_recording`][hopfield_id.data.load_recording] / [`Recording`][hopfield_id.data.Recording] —
  CSV, Parquet and MAT files, validated;
* `derivatives` — Butterworth, Savitzky-Golay and the state-variable filter;
* [`Record`][hopfield_id.data.Record] — the measured record every estimator is replayed on.
"""

from .bundled import data_path
from .derivatives import StateVariableFilter, butterworth_derivatives, savgol_derivatives
from .record import Record
from .recordings import Recording, load_recording

__all__ = [
    "Record",
    "Recording",
    "StateVariableFilter",
    "butterworth_derivatives",
    "data_path",
    "load_recording",
    "savgol_derivatives",
]
