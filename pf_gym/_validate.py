"""Validation of scalar arguments, shared by every public constructor.

Each helper returns the value as a ``float`` or raises ``ValueError`` naming the
argument and saying what was expected.
"""

from __future__ import annotations

import math


def finite_number(value, name: str) -> float:
    """``value`` as a finite float (booleans and strings are rejected)."""
    if isinstance(value, (bool, str, bytes)):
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
