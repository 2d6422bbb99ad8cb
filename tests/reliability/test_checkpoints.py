"""Hostile online-estimator checkpoints: bounded reading and validated values.

A checkpoint is a NumPy ``.npz`` (a zip file) with a SHA-256 checksum over its fields. The
checksum says the fields are the ones written, not that whoever wrote them was honest:
anyone can recompute it. So :meth:`OnlineEstimator.load` checks the zip members' declared
sizes and names before reading any of them, and every field's type, shape and range after.
Each case runs in a forked child bounded to :data:`~._guard.TIME_LIMIT` seconds and
:data:`~._guard.MEMORY_LIMIT` bytes.
"""

from __future__ import annotations

import re
import struct
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hopfield_id.errors import DataError
from hopfield_id.estimators import Hopfield
from hopfield_id.model.builtin import get_model
from hopfield_id.simulation.online import OnlineEstimator, _checksum

from ._guard import TIME_LIMIT, run_guarded

FOUR_GB = 4_000_000_000  # below 2**32: a plain (not zip64) size field holds it


def _setup() -> tuple[Any, Hopfield]:
    model = get_model("manipulator")
    return model, Hopfield(beta=2.0, lower=model.box.lower, upper=model.box.upper,
                           theta0=model.theta_nominal)


def _valid(path: Path, samples: int = 5) -> Path:
    model, est = _setup()
    online = OnlineEstimator(model, est)
    rng = np.random.default_rng(0)
    for k in range(samples):
        online.update(1e-3 * k, dict(zip(online.required, rng.normal(size=len(
            online.required)), strict=True)))
    online.save(path)
    return path


def _load(path: Path) -> int:
    model, est = _setup()
    return OnlineEstimator.load(path, model, est).samples


def _declare_size(path: Path, member: str, size: int) -> None:
    """Make ``member`` declare ``size`` uncompressed bytes in both of its zip headers (its
    data stay a few bytes: the file is small, and whoever trusts the header is fooled)."""
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(member)
        local, central = info.header_offset, zf.start_dir
    assert data[local:local + 4] == b"PK\x03\x04"
    struct.pack_into("<I", data, local + 22, size)
    pos = central
    while data[pos:pos + 4] == b"PK\x01\x02":
        n, m, k = struct.unpack_from("<HHH", data, pos + 28)
        if data[pos + 46:pos + 46 + n].decode() == member:
            struct.pack_into("<I", data, pos + 24, size)
            break
        pos += 46 + n + m + k
    else:
        raise AssertionError(f"{member} not in the central directory")
    path.write_bytes(bytes(data))


def _with_member(path: Path, member: str, payload: bytes = b"\0" * 64) -> None:
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(member, payload)


@pytest.mark.parametrize("case", ["extra member of 4 GB", "state member of 4 GB",
                                  "extra small member", "member outside the format"])
def test_a_checkpoint_with_hostile_members_is_refused_unread(case: str,
                                                             tmp_path: Path) -> None:
    path = _valid(tmp_path / "ck.npz")
    if case == "extra member of 4 GB":
        _with_member(path, "zeros.npy")
        _declare_size(path, "zeros.npy", FOUR_GB)
        expected = r"'zeros.npy' declares 4000000000 bytes uncompressed.*refusing to read"
    elif case == "state member of 4 GB":
        _declare_size(path, "estimator_state.npy", FOUR_GB)
        expected = r"'estimator_state.npy' declares 4000000000 bytes"
    elif case == "extra small member":
        _with_member(path, "evil.npy")
        expected = r"members; an online-estimator checkpoint has"
    else:
        # Same count of members, one renamed: a name np.load would also accept.
        data = path.read_bytes().replace(b"pending_y.npy", b"pendinq_y.npy")
        path.write_bytes(data)
        expected = r"unknown member 'pendinq_y.npy'"
    assert path.stat().st_size < 1 << 20
    outcome = run_guarded(_load, path)
    assert outcome.kind == "raised" and outcome.error_type is DataError, outcome.describe()
    assert re.search(expected, outcome.message), outcome.message
    assert outcome.seconds < 1.0 and outcome.peak_bytes < 64 << 20, outcome.describe()


def _edited(path: Path, **fields: Any) -> Path:
    """``path`` with ``fields`` replaced and the checksum recomputed (it then matches)."""
    with np.load(path) as data:
        arrays = {k: np.array(data[k]) for k in data.files}
    arrays.update({k: np.asarray(v) for k, v in fields.items()})
    arrays.pop("checksum")
    arrays["checksum"] = np.array(_checksum(arrays))
    out = path.with_name("edited.npz")
    np.savez(out, **arrays)
    return out


def _state(path: Path, value: float) -> np.ndarray:
    with np.load(path) as data:
        state = np.array(data["estimator_state"])
    state.flat[0] = value
    return state


EDITS: dict[str, tuple[Any, str]] = {
    "NaN state": (lambda p: {"estimator_state": _state(p, np.nan)},
                  r"'estimator_state' holds a non-finite value"),
    "infinite state": (lambda p: {"estimator_state": _state(p, np.inf)},
                       r"'estimator_state' holds a non-finite value"),
    "count -5": (lambda p: {"count": np.array(-5)}, r"'count' must be an integer >= 0"),
    "count as float": (lambda p: {"count": np.array(5.0)}, r"'count' must be an integer"),
    "NaN state and count -5": (lambda p: {"estimator_state": _state(p, np.nan),
                                          "count": np.array(-5)}, r"refusing to resume"),
    "t_last infinite": (lambda p: {"t_last": np.array(np.inf)},
                        r"'t_last' is inf after 5 samples"),
    "t_last as text": (lambda p: {"t_last": np.array("0.1")}, r"'t_last' must be a float"),
    "state of another shape": (lambda p: {"estimator_state": np.zeros(
        _state(p, 0).size + 1)},
                               r"'estimator_state'.*shape"),
    "state as integers": (lambda p: {"estimator_state": np.zeros(
        _state(p, 0).shape, dtype=np.int64)}, r"'estimator_state' must be a \d-d float"),
    "pending of another width": (lambda p: {"pending_A": np.zeros((1, 2))},
                                 r"'pending_A' has shape \(1, 2\)"),
    "NaN pending sample": (lambda p: {"pending_y": np.array([np.nan])},
                           r"'pending_y' holds a non-finite value"),
    "filter state without a filter": (lambda p: {"has_filter_state": np.array(True),
                                                 "filter_state": np.zeros((2, 2)),
                                                 "filter_input": np.zeros(2)},
                                      r"'has_filter_state' is set but this setup has no "
                                      r"filter"),
    "flag as integer": (lambda p: {"has_pending": np.array(1)},
                        r"'has_pending' must be a boolean"),
}


@pytest.mark.parametrize("case", sorted(EDITS))
def test_an_edited_checkpoint_with_a_recomputed_checksum_is_refused(
        case: str, tmp_path: Path) -> None:
    path = _valid(tmp_path / "ck.npz")
    make, expected = EDITS[case]
    edited = _edited(path, **make(path))
    outcome = run_guarded(_load, edited)
    assert outcome.kind == "raised" and outcome.error_type is DataError, outcome.describe()
    assert re.search(expected, outcome.message), outcome.message
    assert "ck" in outcome.message or "edited.npz" in outcome.message
    assert outcome.seconds < TIME_LIMIT


def test_the_valid_checkpoint_still_loads(tmp_path: Path) -> None:
    path = _valid(tmp_path / "ck.npz")
    assert _load(path) == 5
    assert _load(_edited(path)) == 5  # rewritten unchanged: still accepted
