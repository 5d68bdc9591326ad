"""Argument checks shared by the public entry points: bad types become an `HstrajError`.

numpy converts too much too quietly for a public API: ``np.asarray(x, dtype=float)`` takes
``"1.5"`` and ``True`` as numbers, drops the imaginary part of a complex number (with a
warning only), and raises a bare ``ValueError`` or ``TypeError`` for a ragged list or
``None``. `float_array` accepts real numbers only (ints, floats, numpy real dtypes) and
turns everything else into the caller's error class with the argument's name.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hstraj.errors import HstrajError

FloatArray = NDArray[np.float64]

__all__ = ["float_array", "optional_positive_float", "positive_int"]


def _refused(value: Any) -> str | None:
    """Why ``value`` is not array data of real numbers (None when it may be)."""
    if value is None:
        return "is None"
    if isinstance(value, (str, bytes, dict, set)):
        return f"is a {type(value).__name__}, not numbers"
    if isinstance(value, np.ndarray):
        kind = value.dtype.kind
        if kind == "b":
            return "holds booleans, not numbers"
        if kind == "c":
            return "holds complex numbers"
        if kind not in "iuf":
            return f"holds {value.dtype} values, not numbers"
        return None
    if isinstance(value, (bool, np.bool_)):
        return "is a boolean, not a number"
    if isinstance(value, numbers.Complex) and not isinstance(value, numbers.Real):
        return "is a complex number"
    if isinstance(value, (list, tuple)):
        for item in value:
            why = _refused(item)
            if why is not None:
                return f"has an entry that {why}"
        return None
    if isinstance(value, numbers.Real):
        return None
    return f"is a {type(value).__name__}, not numbers"


def float_array(
    value: Any,
    name: str,
    error: type[HstrajError],
    *,
    ndim: int | None = None,
    finite: bool = True,
) -> FloatArray:
    """``value`` as a float array, or ``error`` naming ``name`` and what is wrong.

    Args:
        value: real numbers: a number, a (nested) list or tuple, or a real numpy array.
        name: the argument's name, for the message.
        error: the `HstrajError` subclass to raise.
        ndim: the required number of dimensions, or None for any.
        finite: refuse NaN and infinities.

    Raises:
        HstrajError: (``error``) None, strings, booleans, complex numbers, objects, a
            ragged list, the wrong number of dimensions, or non-finite entries.
    """
    why = _refused(value)
    if why is not None:
        raise error(f"{name} {why}; give numeric values (real numbers)")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name} is not a regular numeric array (a ragged list?)") from None
    if ndim is not None and arr.ndim != ndim:
        raise error(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise error(f"{name} holds NaN or inf; give finite numbers")
    return arr


def positive_int(value: Any, name: str, error: type[HstrajError], *, minimum: int = 1) -> int:
    """``value`` as an int >= ``minimum``; booleans and non-integers are refused."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise error(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def optional_positive_float(value: Any, name: str, error: type[HstrajError]) -> float | None:
    """None, or ``value`` as a finite float > 0; strings and booleans are refused."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise error(f"{name} must be a number > 0 or None, got {value!r}")
    number = float(value)
    if not (math.isfinite(number) and number > 0):
        raise error(f"{name} must be a finite number > 0, got {value!r}")
    return number
