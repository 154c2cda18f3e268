"""Validation of scalar, integer and vector arguments, shared by every public constructor.

Each helper returns the value in canonical form (``float``, ``int`` or a float64
array) or raises ``ValueError`` naming the argument, saying what was expected
and what was given. Booleans, strings and complex numbers are never real
numbers here (numpy would turn ``"1"`` and ``True`` into 1.0 and drop an
imaginary part with only a warning).
"""

from __future__ import annotations

import math
import os
import reprlib

import numpy as np

_REPR = reprlib.Repr()
_REPR.maxlist = _REPR.maxtuple = 8
_REPR.maxstring = _REPR.maxother = 80


def shown(value) -> str:
    """A short ``repr`` of ``value`` for messages (long sequences and strings abbreviated)."""
    if isinstance(value, np.ndarray):
        return np.array2string(value, threshold=12, max_line_width=200) if value.dtype.kind in "biufc" else _REPR.repr(value)
    return _REPR.repr(value)


def finite_number(value, name: str) -> float:
    """``value`` as a finite float (booleans, strings and complex numbers are rejected)."""
    if isinstance(value, (bool, np.bool_, str, bytes, complex, np.complexfloating)):
        raise ValueError(f"{name} must be a number, got {shown(value)}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {shown(value)}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {shown(value)}")
    return v


def positive_number(value, name: str, lo: float | None = None, hi: float | None = None, why: str = "") -> float:
    """``value`` as a positive finite float, optionally in ``[lo, hi]`` (``why``: the reason for the bounds, for the message)."""
    what = "a positive finite number"
    if lo is not None and hi is not None:
        what += f" in [{lo:g}, {hi:g}]"
    elif lo is not None:
        what += f" >= {lo:g}"
    elif hi is not None:
        what += f" <= {hi:g}"
    try:
        v = finite_number(value, name)
    except ValueError:
        raise ValueError(f"{name} must be {what}, got {shown(value)}") from None
    if not v > 0 or (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f"{name} must be {what}{why}, got {shown(value)}")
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
        raise ValueError(f"{name} must be {what}, got {shown(value)}")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f"{name} must be {what}, got {shown(value)}")
    return v


def boolean(value, name: str) -> bool:
    """``value`` as a ``bool`` (only ``True``/``False``, incl. numpy's; not ``0``, ``1`` or ``"yes"``)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {shown(value)}")
    return bool(value)


def float_array(value):
    """``value`` as a float64 array, or ``None`` if it is not an array of real numbers.

    Strings, booleans, complex numbers, ``None``, ragged sequences and objects
    are not arrays of real numbers here (numpy would convert ``"1"`` and
    ``True`` and drop an imaginary part).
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


def real_array(value, name: str, expected: str) -> np.ndarray:
    """``value`` as a float64 array of real numbers (any shape), else ``ValueError``: "``name`` must be ``expected``"."""
    a = float_array(value)
    if a is None:
        raise ValueError(f"{name} must be {expected}, got {shown(value)}")
    return a


def vector(value, n: int, name: str) -> np.ndarray:
    """``value`` as a float64 array of ``n`` finite numbers."""
    a = float_array(value)
    if a is None or a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite numbers, got {shown(value)}")
    return a


def available_memory() -> int | None:
    """Bytes this process may still allocate: Linux ``MemAvailable``, capped by a cgroup-v2 memory limit.

    ``None`` where neither can be read (then callers apply only their stated limits).
    """
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, AttributeError):
            avail = None
    try:
        with open("/sys/fs/cgroup/memory.max") as f:
            limit = f.read().strip()
        with open("/sys/fs/cgroup/memory.current") as f:
            used = int(f.read().strip())
        if limit != "max":
            room = max(0, int(limit) - used)
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    return avail
