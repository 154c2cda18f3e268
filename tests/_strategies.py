"""Shared hypothesis strategies and *independent* reference formulas for the
quaternion / dual-quaternion tests.

Nothing in the reference section calls ``pf_gym``: rotation matrices come from
Rodrigues' formula, quaternions from axis-angle via ``[cos θ/2, sin θ/2 n]`` and
the Hamilton product from the basis multiplication table, so the tests
cross-check the library against formulas written independently of it.

(Named ``_strategies.py`` rather than ``conftest.py`` so it cannot clash with
another test suite's conftest.)
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

# --------------------------------------------------------------------------
# hypothesis strategies
# --------------------------------------------------------------------------

_SEEDS = st.integers(min_value=0, max_value=2**63 - 1)


def _gauss_unit(seed: int, dim: int) -> np.ndarray:
    v = np.random.default_rng(seed).standard_normal(dim)
    return v / np.linalg.norm(v)


def unit_quats():
    """Unit quaternions: normalised Gaussian 4-vectors (uniform on S³)."""
    return _SEEDS.map(lambda s: _gauss_unit(s, 4))


def gauss_vecs(dim: int):
    """Unnormalised Gaussian vectors of length ``dim`` (general, non-unit elements)."""
    return _SEEDS.map(lambda s: np.random.default_rng(s).standard_normal(dim))


def unit_vecs():
    """Unit 3-vectors (rotation axes), uniform on S²."""
    return _SEEDS.map(lambda s: _gauss_unit(s, 3))


def vec3(bound: float = 10.0):
    """3-vectors with components in ``[-bound, bound]``."""
    c = st.floats(min_value=-bound, max_value=bound, allow_nan=False, allow_infinity=False)
    return st.tuples(c, c, c).map(lambda t: np.array(t, dtype=np.float64))


def positions():
    """Positions with components in ``[-10, 10]``."""
    return vec3(10.0)


def poses():
    """``(p, q)`` pairs: position in [-10, 10]³ and a random unit quaternion."""
    return st.tuples(positions(), unit_quats())


def dual_vectors(bound: float = 5.0):
    """Dual vectors ``[0, a | 0, b]`` with components of ``a, b`` in ``[-bound, bound]``."""
    return st.tuples(vec3(bound), vec3(bound)).map(lambda ab: dvec(*ab))


def angles(lo: float = 0.0, hi: float = 2.0 * np.pi):
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False)


# --------------------------------------------------------------------------
# independent reference formulas (no pf_gym inside)
# --------------------------------------------------------------------------


def skew(v) -> np.ndarray:
    """``skew(v) @ u == v × u``."""
    x, y, z = np.asarray(v, dtype=np.float64)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rodrigues(axis, theta) -> np.ndarray:
    """Rotation matrix of ``theta`` about ``axis``: ``I + sinθ K + (1 − cosθ) K²``."""
    n = np.asarray(axis, dtype=np.float64)
    n = n / np.linalg.norm(n)
    k = skew(n)
    return np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)


def quat_ref(axis, theta) -> np.ndarray:
    """Unit quaternion ``[cos θ/2, sin θ/2 n]`` (scalar first)."""
    n = np.asarray(axis, dtype=np.float64)
    n = n / np.linalg.norm(n)
    return np.concatenate([[np.cos(0.5 * theta)], np.sin(0.5 * theta) * n])


def axis_angle_ref(q):
    """``(n, θ)`` with ``θ ∈ [0, 2π]`` of a unit quaternion (inverse of :func:`quat_ref`)."""
    q = np.asarray(q, dtype=np.float64)
    s = np.linalg.norm(q[1:])
    if s == 0.0:
        return np.array([1.0, 0.0, 0.0]), 0.0
    return q[1:] / s, 2.0 * np.arctan2(s, q[0])


def rot_ref(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion via its axis-angle and Rodrigues."""
    n, theta = axis_angle_ref(q)
    return rodrigues(n, theta)


def homogeneous(rot, p) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = p
    return t


def adjoint6(rot, p) -> np.ndarray:
    """SE(3) adjoint ``[[R, 0], [p̂ R, R]]`` acting on ``(ω, v)``."""
    a = np.zeros((6, 6))
    a[:3, :3] = rot
    a[3:, 3:] = rot
    a[3:, :3] = skew(p) @ rot
    return a


def dvec(a, b) -> np.ndarray:
    """``[0, a | 0, b]``."""
    return np.concatenate([[0.0], np.asarray(a, float), [0.0], np.asarray(b, float)])


# Hamilton basis table: E[i] ∘ E[j] = SIGN[i, j] · E[IDX[i, j]], basis (1, i, j, k).
_TABLE = {
    (0, 0): (1, 0),
    (0, 1): (1, 1),
    (0, 2): (1, 2),
    (0, 3): (1, 3),
    (1, 0): (1, 1),
    (1, 1): (-1, 0),
    (1, 2): (1, 3),
    (1, 3): (-1, 2),  # i i = -1, i j = k, i k = -j
    (2, 0): (1, 2),
    (2, 1): (-1, 3),
    (2, 2): (-1, 0),
    (2, 3): (1, 1),  # j i = -k, j j = -1, j k = i
    (3, 0): (1, 3),
    (3, 1): (1, 2),
    (3, 2): (-1, 1),
    (3, 3): (-1, 0),  # k i = j, k j = -i, k k = -1
}


def quat_mul_ref(a, b) -> np.ndarray:
    """Hamilton product from the basis multiplication table (bilinear extension)."""
    out = np.zeros(4)
    for (i, j), (sign, k) in _TABLE.items():
        out[k] += sign * a[i] * b[j]
    return out


def assert_pm_close(a, b, atol: float) -> None:
    """``a == b`` or ``a == −b`` elementwise within ``atol`` (quaternion double cover)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    e_plus = np.max(np.abs(a - b))
    e_minus = np.max(np.abs(a + b))
    assert min(e_plus, e_minus) <= atol, f"{a} != ±{b} (errors {e_plus:.3g}, {e_minus:.3g})"
