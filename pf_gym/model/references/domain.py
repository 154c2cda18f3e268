"""The θ domain of a reference: validation and clamping of pose parameters and points."""

from __future__ import annotations

import numpy as np

from pf_gym._validate import float_array, shown
from pf_gym.algebra import quat

#: θ may exceed the domain by this much (then it is clamped); beyond → ValueError.
THETA_TOL = 1e-9


def _summary(a: np.ndarray) -> str:
    a = np.asarray(a)
    if a.size <= 6:
        return np.array2string(a, precision=17) if a.ndim else repr(float(a))
    bad = a[~np.isfinite(a)]
    if bad.size:
        return f"an array containing {bad[0]!r} (shape {a.shape})"
    return f"an array with min {a.min()!r}, max {a.max()!r} (shape {a.shape})"


def as_theta(theta, theta0: float, thetaf: float, name: str = "theta") -> np.ndarray:
    """θ as a float64 array clamped to ``[θ0, θf]``.

    Values outside ``[θ0 − 1e-9, θf + 1e-9]`` or non-finite raise ``ValueError``.
    """
    t = float_array(theta)  # strings, booleans and complex numbers are not pose parameters
    if t is None:
        raise ValueError(f"{name} must be a real number or array of reals, got {shown(theta)}")
    if not np.all(np.isfinite(t)) or np.any(t < theta0 - THETA_TOL) or np.any(t > thetaf + THETA_TOL):
        raise ValueError(f"{name} must lie in [θ0, θf] = [{theta0!r}, {thetaf!r}], got {_summary(t)}")
    return np.clip(t, theta0, thetaf)


def as_points(p, name: str = "p") -> np.ndarray:
    return quat.as_array(p, name, 3)
