"""Unit-quaternion algebra on float64 arrays of shape ``(..., 4)``.

Conventions (used everywhere in pf_gym):

* layout ``[w, x, y, z]`` -- scalar first (Hamilton convention, ``ij = k``);
* a unit quaternion ``q`` *rotates body-frame vectors into the world frame*:
  ``v_world = q ∘ [0, v_body] ∘ q*`` (:func:`rotate`);
* every function broadcasts over leading batch axes, so a single rotation is a
  batch of shape ``()`` and ``N`` rotations a batch of shape ``(N,)``.

Functions that need a *unit* quaternion validate it (``ValueError`` naming the
argument) only where the caller asks for it through :func:`check_unit`; the
algebra itself never normalises silently.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "identity",
    "mul",
    "conj",
    "norm",
    "normalize",
    "check_unit",
    "rotate",
    "to_matrix",
    "from_matrix",
    "from_axis_angle",
    "from_rotvec",
    "to_rotvec",
    "log",
    "exp",
    "angle",
    "canonical",
    "as_array",
]

#: Below this sine of the half angle the log / exp use their Taylor branches.
_SMALL = 1e-8


def as_array(x, name: str = "q", last: int = 4) -> np.ndarray:
    """Return ``x`` as a finite float64 array whose last axis has length ``last``.

    Raises ``ValueError`` naming ``name`` for a wrong shape or a non-finite entry.
    """
    try:
        a = np.asarray(x)
    except (TypeError, ValueError):  # ragged
        a = None
    if a is None or a.dtype.kind not in "iuf" or isinstance(x, (str, bytes)):  # no strings, booleans, complex numbers
        raise ValueError(f"{name} must be an array of real numbers of shape (..., {last}), got {x!r}")
    a = a.astype(np.float64, copy=False)
    if a.ndim == 0 or a.shape[-1] != last:
        raise ValueError(f"{name} must have shape (..., {last}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a!r}")
    return a


def identity(shape=()) -> np.ndarray:
    """Identity rotation(s) ``[1, 0, 0, 0]`` of batch shape ``shape``."""
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    q = np.zeros(shape + (4,))
    q[..., 0] = 1.0
    return q


def mul(a, b) -> np.ndarray:
    """Hamilton product ``a ∘ b`` (broadcasts)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def conj(q) -> np.ndarray:
    """Conjugate ``[w, -x, -y, -z]``; the inverse of a unit quaternion."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def norm(q) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.linalg.norm(np.asarray(q, dtype=np.float64), axis=-1)


def normalize(q, name: str = "q") -> np.ndarray:
    """``q / ‖q‖``; ``ValueError`` for a (near-)zero quaternion."""
    q = np.asarray(q, dtype=np.float64)
    n = norm(q)
    if np.any(~np.isfinite(n)) or np.any(n < 1e-12):
        raise ValueError(f"{name} cannot be normalised: its norm is zero or not finite")
    return q / n[..., None]


def check_unit(q, name: str = "q", tol: float = 1e-6) -> np.ndarray:
    """Validate that ``q`` is a finite ``(..., 4)`` array with ``|‖q‖ − 1| ≤ tol``."""
    q = as_array(q, name, 4)
    err = np.abs(norm(q) - 1.0)
    if np.any(err > tol):
        raise ValueError(f"{name} must be a unit quaternion [w, x, y, z] (|‖q‖ − 1| ≤ {tol:g}); got ‖q‖ = {norm(q)!r}")
    return q


def rotate(q, v) -> np.ndarray:
    """Rotate vectors ``v`` (``(..., 3)``) by unit quaternions ``q``: ``R(q) v``.

    Uses ``v' = v + 2w (u × v) + 2 u × (u × v)`` with ``u`` the vector part,
    which equals ``q ∘ [0, v] ∘ q*`` for a unit ``q``.
    """
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def to_matrix(q) -> np.ndarray:
    """Rotation matrix ``R(q)`` of shape ``(..., 3, 3)`` (body → world)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def from_matrix(r) -> np.ndarray:
    """Unit quaternion (``w ≥ 0``) of rotation matrices ``(..., 3, 3)``.

    Shepperd's method: take the largest of ``w², x², y², z²`` to avoid the
    cancellation of the trace formula near a rotation of π.
    """
    r = np.asarray(r, dtype=np.float64)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrix must have shape (..., 3, 3), got {r.shape}")
    m = r.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=-1)
    k = np.argmax(cand, axis=-1)
    q = np.empty((m.shape[0], 4))
    for i in range(4):
        sel = k == i
        if not np.any(sel):
            continue
        a = m[sel]
        if i == 0:
            s = 2.0 * np.sqrt(1.0 + tr[sel])
            q[sel] = np.stack(
                [0.25 * s, (a[:, 2, 1] - a[:, 1, 2]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s, (a[:, 1, 0] - a[:, 0, 1]) / s], -1
            )
        elif i == 1:
            s = 2.0 * np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2])
            q[sel] = np.stack(
                [(a[:, 2, 1] - a[:, 1, 2]) / s, 0.25 * s, (a[:, 0, 1] + a[:, 1, 0]) / s, (a[:, 0, 2] + a[:, 2, 0]) / s], -1
            )
        elif i == 2:
            s = 2.0 * np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2])
            q[sel] = np.stack(
                [(a[:, 0, 2] - a[:, 2, 0]) / s, (a[:, 0, 1] + a[:, 1, 0]) / s, 0.25 * s, (a[:, 1, 2] + a[:, 2, 1]) / s], -1
            )
        else:
            s = 2.0 * np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1])
            q[sel] = np.stack(
                [(a[:, 1, 0] - a[:, 0, 1]) / s, (a[:, 0, 2] + a[:, 2, 0]) / s, (a[:, 1, 2] + a[:, 2, 1]) / s, 0.25 * s], -1
            )
    q = canonical(q / np.linalg.norm(q, axis=-1, keepdims=True))
    return q.reshape(r.shape[:-2] + (4,))


def from_axis_angle(axis, angle) -> np.ndarray:
    """Rotation by ``angle`` (rad) about ``axis`` (normalised here)."""
    axis = np.asarray(axis, dtype=np.float64)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(n < 1e-15):
        raise ValueError("axis must be a non-zero vector")
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis / n], axis=-1)


def exp(v) -> np.ndarray:
    """Quaternion exponential of a pure quaternion given by its vector ``v`` (``(..., 3)``).

    ``exp(v) = [cos‖v‖, sin‖v‖ · v/‖v‖]`` -- a rotation by ``2‖v‖`` about ``v``.
    The ``sin(x)/x`` factor uses its Taylor series below ``1e-8``.
    """
    v = np.asarray(v, dtype=np.float64)
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    small = a < _SMALL
    safe = np.where(small, 1.0, a)
    sinc = np.where(small, 1.0 - a * a / 6.0, np.sin(safe) / safe)
    return np.concatenate([np.cos(a), sinc * v], axis=-1)


def log(q) -> np.ndarray:
    """Vector part of the quaternion logarithm of unit ``q``: ``½ φ n`` (``(..., 3)``).

    ``φ = 2 atan2(‖u‖, w) ∈ [0, 2π]`` is the rotation angle of ``q`` itself, *not*
    of the closer of ``±q`` (apply :func:`canonical` first for that). The factor
    ``atan2(s, w)/s`` uses ``1/w`` below ``s = 1e-8`` when ``w > 0``. At
    exactly ``q = −1`` (a rotation of 2π) the axis is undefined and the result is
    the zero vector; just off it the log is exact but ill-conditioned.
    """
    q = np.asarray(q, dtype=np.float64)
    u = q[..., 1:]
    s = np.linalg.norm(u, axis=-1, keepdims=True)
    w = q[..., :1]
    # Taylor branch only near the identity (w > 0): near w = -1 the ratio
    # atan2(s, w)/s -> pi/s is large but exact, and must not be replaced by 1/w.
    small = (s < _SMALL) & (w > 0.0)
    safe = np.where(s == 0.0, 1.0, s)
    ratio = np.where(small, 1.0 / np.where(w > 0.0, w, 1.0), np.arctan2(s, w) / safe)
    return ratio * u


def to_rotvec(q) -> np.ndarray:
    """Rotation vector ``φ n`` of the closer of ``±q`` (angle in ``[0, π]``)."""
    return 2.0 * log(canonical(q))


def from_rotvec(r) -> np.ndarray:
    """Unit quaternion of a rotation vector ``φ n``."""
    return exp(0.5 * np.asarray(r, dtype=np.float64))


def angle(q) -> np.ndarray:
    """Rotation angle in ``[0, π]`` of the closer of ``±q``: ``2 atan2(‖u‖, |w|)``."""
    q = np.asarray(q, dtype=np.float64)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def canonical(q) -> np.ndarray:
    """``q`` or ``−q``, whichever has a non-negative scalar part (``w = 0`` is kept)."""
    q = np.asarray(q, dtype=np.float64)
    return np.where(q[..., :1] < 0.0, -q, q)
