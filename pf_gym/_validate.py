"""Validation of scalar, integer and vector arguments, shared by every public constructor.

Each helper returns the value in canonical form (``float``, ``int`` or a float64
array) or raises ``ValueError`` naming the argument, saying what was expected
and what was given. Booleans and strings are never numbers here.
"""

from __future__ import annotations

import math

import numpy as np


def finite_number(value, name: str) -> float:
    """``value`` as a finite float (booleans and strings are rejected)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def positive_number(value, name: str) -> float:
    """``value`` as a positive finite float."""
    try:
        v = finite_number(value, name)
    except ValueError:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from None
    if not v > 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def integer(value, name: str, lo: int | None = None, hi: int | None = None, allow_none: bool = False) -> int | None:
    """``value`` as an ``int`` in ``[lo, hi]`` (either bound optional); ``None`` passes if ``allow_none``."""
    if value is None and allow_none:
        return None
    bounds = ""
    if lo is not None and hi is not None:
        bounds = f" in [{lo}, {hi}]"
    elif lo is not None:
        bounds = f" >= {lo}"
    elif hi is not None:
        bounds = f" <= {hi}"
    what = f"{'None or ' if allow_none else ''}an integer{bounds}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def float_array(value):
    """``value`` as a float64 array, or ``None`` if it is not an array of real numbers.

    Strings, booleans and complex numbers are not real numbers here (numpy would
    convert ``"1"`` and ``True`` and drop an imaginary part).
    """
    if isinstance(value, (str, bytes)):
        return None
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if raw.dtype.kind not in "iuf":
        return None
    return raw.astype(np.float64)


def vector(value, n: int, name: str) -> np.ndarray:
    """``value`` as a float64 array of ``n`` finite numbers."""
    a = float_array(value)
    if a is None or a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return a
