"""The messages of a refused per-sample update (``update``, ``run``, ``Stream.update``).

A compiled step returns a status (``_kernels.OK``, ``NONFINITE``, ``WRONG_OUTPUTS``); every
non-zero status leaves the caller's state as it was and is turned into one
[`DataError`][hopfield_id.errors.DataError] here, so the three paths say the same thing.
"""

from __future__ import annotations

from ..errors import DataError

__all__ = ["NONFINITE", "OK", "UNDERFLOW", "WRONG_OUTPUTS", "diverged_run_error",
           "nonfinite_update_error", "overflow_run_error", "refusal_error",
           "underflow_run_error", "wrong_outputs_error"]

# The status codes of _kernels.py (repeated here so that this module stays free of Numba;
# tests/test_stream.py checks that they agree).
OK = 0
NONFINITE = 1
WRONG_OUTPUTS = 2
#: Largest regressor entry whose square is below the smallest normal float (2.2e-308):
#: |A|^2 and every gain built from it lose their digits to subnormals or zero.
UNDERFLOW = 2.2250738585072014e-308 ** 0.5


def nonfinite_update_error(whose: str = "the state") -> DataError:
    """The compiled step refused the sample: it was not finite, or its arithmetic
    overflowed (a finite sample of 1e200 squares to inf), so no new state exists."""
    return DataError(
        "update could not use the sample: it is not finite (NaN or inf in A or y), or the "
        "step overflows on it (|A|^2 or the gain beyond 1e308: rescale the signals) so "
        f"the new state would not be finite; {whose} was left unchanged"
    )


def overflow_run_error(label: str, sample: int, largest: float) -> DataError:
    """A run stopped at a finite sample whose magnitude overflows the step's arithmetic
    (the same step on the sample divided by its largest entry is finite)."""
    return DataError(
        f"{label}: the step overflowed at sample {sample}: its largest entry, "
        f"{largest:.3g}, makes |A|^2 or the gain exceed the float range (1.8e308), so the "
        "state would become non-finite; rescale the signals (e.g. units in which they are "
        "of moderate size); the run stopped there"
    )


def underflow_run_error(label: str, sample: int | None, largest: float) -> DataError:
    """A record (``sample`` None) or a sample whose regressors are so small that their
    squares underflow: the step would see zeros (and return its start) or divide by a
    subnormal number."""
    where = "the regressors A" if sample is None else f"sample {sample}"
    return DataError(
        f"{label}: {where} underflow: the largest entry, {largest:.3g}, is below "
        f"{UNDERFLOW:.3g}, so |A|^2 and the gain fall below the smallest normal float "
        "(2.2e-308) and the estimate would stay at its start or become non-finite; rescale "
        "the signals (e.g. units in which they are of moderate size)"
    )


def diverged_run_error(label: str, sample: int) -> DataError:
    """A run stopped at a finite sample of moderate size: the estimator's own state grew
    until the step overflowed."""
    return DataError(
        f"{label}: the state became non-finite at sample {sample}: the estimate diverged "
        "(the sample itself is finite and of a size the step handles); lower the gain or "
        "step size, or check that the regression matches the data; the run stopped there"
    )


def wrong_outputs_error(label: str, given: int, expected: int | None,
                        outcome: str = "the state was left unchanged") -> DataError:
    """The sample has another number of outputs than the estimator's state holds;
    ``outcome`` ends the message (what happened to the state, or where a run stopped)."""
    built = f"outputs = {expected}" if expected is not None else "another number of outputs"
    return DataError(
        f"{label} could not use the sample: it has {given} output(s) (rows of A, entries of "
        f"y), but the estimator was built for {built}, and its state keeps per-output "
        "scales and information; build it with outputs equal to the rows of A "
        f"(recommended_estimator reads them from the model); {outcome}"
    )


def refusal_error(status: int, *, label: str, given_outputs: int,
                  expected_outputs: int | None, whose: str = "the state") -> DataError:
    """The message of a non-zero kernel ``status``."""
    if status == WRONG_OUTPUTS:
        return wrong_outputs_error(label, given_outputs, expected_outputs,
                                   f"{whose} was left unchanged")
    return nonfinite_update_error(whose)
