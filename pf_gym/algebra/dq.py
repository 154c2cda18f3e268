"""Dual-quaternion algebra on float64 arrays of shape ``(..., 8)``.

Layout ``[w x y z | w' x' y' z']``: the real part ``r`` (a quaternion, scalar
first) then the dual part ``d``, so ``q̂ = r + ε d`` with ``ε² = 0``. This is
the layout of DQ Robotics. Every function broadcasts over leading batch axes.

A *unit* dual quaternion encodes a pose (paper, Appendix A):

    q̂ = q + ε ½ p ∘ q                                   (eq. 13a)

with ``q`` the unit quaternion rotating body to world and ``p`` the position in
the world frame. A *dual vector* (twist, wrench, gain) has zero scalar slots:
``[0, a | 0, b]``.

The logarithm is the one of Wang, Han & Yu [21], [22] used by the paper's
feedback (10):

    ln q̂ = ½ ( [0, φ n] + ε [0, p] )        for  q̂ = r + ε ½ p ∘ r,  r = exp(½ φ n)

i.e. a rotation vector and the translation, *not* the screw logarithm of SE(3).
:func:`exp` is its exact inverse.
"""

from __future__ import annotations

import numpy as np

from pf_gym.algebra import quat

__all__ = [
    "identity",
    "real",
    "dual",
    "make",
    "mul",
    "conj",
    "norm",
    "normalize",
    "check_unit",
    "from_pose",
    "to_pose",
    "translation",
    "from_matrix",
    "to_matrix",
    "log",
    "exp",
    "Ad",
    "cross",
    "twist",
    "twist_inverse",
    "gain",
    "dual_vector",
    "hamiplus8",
    "haminus8",
    "as_array",
]


def as_array(x, name: str = "q̂") -> np.ndarray:
    """``x`` as a finite float64 ``(..., 8)`` array, else ``ValueError`` naming ``name``."""
    return quat.as_array(x, name, 8)


def identity(shape=()) -> np.ndarray:
    """``Î = [1, 0, 0, 0] + ε[0, 0, 0, 0]`` of batch shape ``shape``."""
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    x = np.zeros(shape + (8,))
    x[..., 0] = 1.0
    return x


def real(x) -> np.ndarray:
    """Real part ``r`` (``(..., 4)``)."""
    return np.asarray(x, dtype=np.float64)[..., :4]


def dual(x) -> np.ndarray:
    """Dual part ``d`` (``(..., 4)``)."""
    return np.asarray(x, dtype=np.float64)[..., 4:]


def make(r, d) -> np.ndarray:
    """Assemble ``r + ε d`` from two ``(..., 4)`` arrays (broadcasts)."""
    r, d = np.broadcast_arrays(np.asarray(r, dtype=np.float64), np.asarray(d, dtype=np.float64))
    return np.concatenate([r, d], axis=-1)


def mul(a, b) -> np.ndarray:
    """Product ``a ∘ b = ra∘rb + ε (ra∘db + da∘rb)``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ra, da, rb, db = a[..., :4], a[..., 4:], b[..., :4], b[..., 4:]
    return make(quat.mul(ra, rb), quat.mul(ra, db) + quat.mul(da, rb))


def conj(x) -> np.ndarray:
    """Conjugate ``q̂* = r* + ε d*`` (so ``(a∘b)* = b*∘a*``; the inverse of a unit ``q̂``)."""
    x = np.asarray(x, dtype=np.float64)
    return x * np.array([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])


def norm(x) -> np.ndarray:
    """Dual-number norm ``‖q̂‖ = ‖r‖ + ε (r·d)/‖r‖``, returned as ``(..., 2)``.

    A dual quaternion is unit iff this is ``[1, 0]``.
    """
    x = np.asarray(x, dtype=np.float64)
    nr = np.linalg.norm(x[..., :4], axis=-1)
    nd = np.sum(x[..., :4] * x[..., 4:], axis=-1) / nr
    return np.stack([nr, nd], axis=-1)


def normalize(x, name: str = "q̂") -> np.ndarray:
    """Closest unit dual quaternion: ``r/‖r‖ + ε (d/‖r‖ − r (r·d)/‖r‖³)``."""
    x = np.asarray(x, dtype=np.float64)
    r, d = x[..., :4], x[..., 4:]
    nr = np.linalg.norm(r, axis=-1, keepdims=True)
    if np.any(~np.isfinite(nr)) or np.any(nr < 1e-12):
        raise ValueError(f"{name} cannot be normalised: its real part is zero or not finite")
    rd = np.sum(r * d, axis=-1, keepdims=True)
    return make(r / nr, d / nr - r * rd / nr**3)


def check_unit(x, name: str = "q̂", tol: float = 1e-6) -> np.ndarray:
    """Validate a unit dual quaternion (finite, ``(..., 8)``, ``‖r‖ = 1``, ``r·d = 0``)."""
    x = as_array(x, name)
    n = norm(x)
    bad = (np.abs(n[..., 0] - 1.0) > tol) | (np.abs(n[..., 1]) > tol)
    if np.any(bad):
        raise ValueError(f"{name} must be a unit dual quaternion (‖r‖ = 1 and r·d = 0 within {tol:g}); got dual norm {n!r}")
    return x


def _pure(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)


def from_pose(p, q) -> np.ndarray:
    """``q̂ = q + ε ½ [0, p] ∘ q`` (eq. 13a) from positions ``(..., 3)`` and unit quaternions."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    return make(q, 0.5 * quat.mul(_pure(p), q))


def translation(x) -> np.ndarray:
    """Position ``p = 2 d ∘ r*`` (vector part) of unit dual quaternions."""
    x = np.asarray(x, dtype=np.float64)
    return 2.0 * quat.mul(x[..., 4:], quat.conj(x[..., :4]))[..., 1:]


def to_pose(x):
    """Inverse of :func:`from_pose`: ``(p, q)``."""
    x = np.asarray(x, dtype=np.float64)
    return translation(x), x[..., :4].copy()


def from_matrix(t) -> np.ndarray:
    """Unit dual quaternion of homogeneous transforms ``(..., 4, 4)`` (real part with ``w ≥ 0``)."""
    t = np.asarray(t, dtype=np.float64)
    if t.shape[-2:] != (4, 4):
        raise ValueError(f"homogeneous matrix must have shape (..., 4, 4), got {t.shape}")
    return from_pose(t[..., :3, 3], quat.from_matrix(t[..., :3, :3]))


def to_matrix(x) -> np.ndarray:
    """Homogeneous transform ``[[R(r), p], [0, 1]]`` of unit dual quaternions."""
    p, q = to_pose(x)
    t = np.zeros(p.shape[:-1] + (4, 4))
    t[..., :3, :3] = quat.to_matrix(q)
    t[..., :3, 3] = p
    t[..., 3, 3] = 1.0
    return t


def log(x) -> np.ndarray:
    """``ln q̂ = [0, ½ φ n | 0, ½ p]`` (see the module docstring).

    ``φ ∈ [0, 2π]`` is the angle of the real part as given -- the caller picks the
    hemisphere (the paper's λ switch, eq. 10, is ``log(λ q̂)``). Safe at zero
    rotation; near ``φ = 2π`` (real part ``≈ −1``) the axis, hence the log, is
    ill-conditioned by nature.
    """
    x = np.asarray(x, dtype=np.float64)
    out = np.zeros(x.shape)
    out[..., 1:4] = quat.log(x[..., :4])
    out[..., 5:8] = 0.5 * translation(x)
    return out


def exp(v) -> np.ndarray:
    """Inverse of :func:`log`: ``exp([0, a | 0, b]) = r + ε [0, b] ∘ r`` with ``r = exp(a)``."""
    v = np.asarray(v, dtype=np.float64)
    r = quat.exp(v[..., 1:4])
    return make(r, quat.mul(_pure(v[..., 5:8]), r))


def Ad(x, v) -> np.ndarray:
    """Adjoint ``Ad_x v = x ∘ v ∘ x*``: expresses a dual vector of one frame in another."""
    return mul(mul(x, v), conj(x))


def cross(a, b) -> np.ndarray:
    """Dual cross product of dual vectors: ``[0, ra×rb | 0, ra×db + da×rb] = ½(a∘b − b∘a)``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ra, da, rb, db = a[..., 1:4], a[..., 5:8], b[..., 1:4], b[..., 5:8]
    out = np.zeros(np.broadcast_shapes(a.shape, b.shape))
    out[..., 1:4] = np.cross(ra, rb)
    out[..., 5:8] = np.cross(ra, db) + np.cross(da, rb)
    return out


def twist(p, v, w) -> np.ndarray:
    """Dual twist ``ω̂ = [0, ω] + ε [0, ṗ + p × ω]`` (eq. 12b).

    ``p``, ``v = ṗ`` and ``w = ω`` must all be in the **world** frame: this is the
    twist for which ``d/dt q̂ = ½ ω̂ ∘ q̂`` (eq. 12a) holds with ``q̂ = q + ε½ p∘q``.
    """
    p, v, w = (np.asarray(a, dtype=np.float64) for a in (p, v, w))
    p, v, w = np.broadcast_arrays(p, v, w)
    out = np.zeros(p.shape[:-1] + (8,))
    out[..., 1:4] = w
    out[..., 5:8] = v + np.cross(p, w)
    return out


def twist_inverse(tw, p):
    """Inverse of :func:`twist`: ``(ṗ, ω)`` from a dual twist and the position."""
    tw = np.asarray(tw, dtype=np.float64)
    w = tw[..., 1:4]
    return tw[..., 5:8] - np.cross(np.asarray(p, dtype=np.float64), w), w.copy()


def dual_vector(a, b) -> np.ndarray:
    """``[0, a | 0, b]`` from two ``(..., 3)`` arrays (scalars broadcast to all three slots)."""
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), np.broadcast_shapes(np.shape(a) or (3,), (3,)))
    b = np.broadcast_to(np.asarray(b, dtype=np.float64), np.broadcast_shapes(np.shape(b) or (3,), (3,)))
    a, b = np.broadcast_arrays(a, b)
    return make(_pure(a), _pure(b))


def gain(k, v) -> np.ndarray:
    """Gain product ``k ⊙ v`` of eq. (10): component-wise product of two dual vectors.

    ``k`` may be a scalar, a ``(..., 8)`` dual vector ``[0, kr | 0, kd]`` or any
    array broadcasting against ``v``; the scalar slots of a dual vector are unused.
    """
    return np.asarray(k, dtype=np.float64) * np.asarray(v, dtype=np.float64)


def _h4(q, sign: float) -> np.ndarray:
    """Closed-form ``(…, 4, 4)`` Hamilton matrix of a quaternion: ``H⁺`` (sign +1) or ``H⁻`` (sign −1)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    s = sign
    rows = [
        [w, -x, -y, -z],
        [x, w, -s * z, s * y],
        [y, s * z, w, -s * x],
        [z, -s * y, s * x, w],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def _h8(x, sign: float) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    r, d = _h4(x[..., :4], sign), _h4(x[..., 4:], sign)
    out = np.zeros(x.shape[:-1] + (8, 8))
    out[..., :4, :4] = r
    out[..., 4:, 4:] = r
    out[..., 4:, :4] = d
    return out


def hamiplus8(x) -> np.ndarray:
    """``(…, 8, 8)`` matrix ``H⁺(a)`` with ``vec(a ∘ b) = H⁺(a) vec(b)``: ``[[H⁺(r), 0], [H⁺(d), H⁺(r)]]`` (closed form)."""
    return _h8(x, 1.0)


def haminus8(x) -> np.ndarray:
    """``(…, 8, 8)`` matrix ``H⁻(b)`` with ``vec(a ∘ b) = H⁻(b) vec(a)``: ``[[H⁻(r), 0], [H⁻(d), H⁻(r)]]`` (closed form)."""
    return _h8(x, -1.0)
