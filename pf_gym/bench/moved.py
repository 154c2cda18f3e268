"""The same problem in another world frame: a reference and starts moved by a rigid motion ``G = (g, t)``.

Moving the world origin (or turning the world) must not change any physical
result of a controller whose law is frame-invariant. :func:`moved_reference`
builds the reference ``G Γ``::

    p_d ↦ R p_d + t,   p_d^(k) ↦ R p_d^(k),   q_d ↦ g ∘ q_d,   ω_d ↦ R ω_d,   ω_d′ ↦ R ω_d′

with ``R = R(g)``; it evaluates the source reference (its frame, spline and
breakpoints), so it is the same curve and moving frame, exactly. Under ``G``
the state moves as ``p ↦ R p + t``, ``ṗ ↦ R ṗ``, ``q ↦ g ∘ q``, while the
body-frame ``ω``, θ and θ̇ are unchanged (:func:`moved_options`). A
disturbance given in the path or body frame moves with the problem; one in the
world frame does not turn with ``g`` (a world-frame torque is still a free
vector, so a pure translation leaves it unchanged).
"""

from __future__ import annotations

import numpy as np

from pf_gym._validate import vector
from pf_gym.algebra import quat
from pf_gym.model.references import Frame, Path, Reference


def rigid_motion(rotation=None, translation=(0.0, 0.0, 0.0)):
    """``(g, R, t)`` of a rigid motion from a unit quaternion ``rotation`` (wxyz; default identity) and ``translation``."""
    g = quat.identity() if rotation is None else quat.normalize(vector(rotation, 4, "rotation"), "rotation")
    t = vector(translation, 3, "translation")
    return g, quat.to_matrix(g), t


class MovedPath(Path):
    """``R p_d(θ) + t`` of a source path (derivatives rotated; same domain and breakpoints)."""

    def __init__(self, source: Path, rotation_matrix, translation):
        self.source = source
        self.R = np.asarray(rotation_matrix, dtype=np.float64)
        self.t = np.asarray(translation, dtype=np.float64)
        self.theta0, self.thetaf, self.closed = source.theta0, source.thetaf, source.closed
        self.name = f"{source.name} (moved)"

    @property
    def breakpoints(self) -> np.ndarray:
        return self.source.breakpoints

    def _rot(self, v):
        return np.asarray(v) @ self.R.T

    def p(self, theta):
        return self._rot(self.source.p(theta)) + self.t

    def dp(self, theta):
        return self._rot(self.source.dp(theta))

    def ddp(self, theta):
        return self._rot(self.source.ddp(theta))

    def dddp(self, theta):
        return self._rot(self.source.dddp(theta))


class MovedFrame(Frame):
    """``g ∘ q_d(θ)`` of a source reference's (bound) moving frame; ``ω_d``, ``ω_d′`` rotated by ``R(g)``."""

    def __init__(self, source: Frame, rotation):
        self.source = source
        self.g = np.asarray(rotation, dtype=np.float64)
        self.R = quat.to_matrix(self.g)

    def attitude(self, theta):
        return quat.mul(self.g, self.source.attitude(theta))

    def omega(self, theta):
        return np.asarray(self.source.omega(theta)) @ self.R.T

    def d_omega(self, theta):
        return np.asarray(self.source.d_omega(theta)) @ self.R.T


def moved_reference(reference: Reference, rotation=None, translation=(0.0, 0.0, 0.0)) -> Reference:
    """The reference ``G Γ``: ``reference`` turned by the unit quaternion ``rotation`` and shifted by ``translation`` (m)."""
    if not isinstance(reference, Reference):
        raise TypeError(f"reference must be a pf_gym.model.references.Reference, got {type(reference).__name__}")
    g, R, t = rigid_motion(rotation, translation)
    return Reference(MovedPath(reference.path, R, t), MovedFrame(reference.moving_frame, g), name=f"{reference.name} (moved)")


def moved_options(options: dict, rotation=None, translation=(0.0, 0.0, 0.0)) -> dict:
    """Env reset options of a start, moved with the problem (``p``, ``v``, ``q``; the rest unchanged).

    A start without an explicit ``p`` (and ``q``) is placed on the moved reference by the env itself.
    ``random_start`` draws in world coordinates and cannot be moved: ``ValueError``.
    """
    if "random_start" in options:
        raise ValueError("moved_options: a random_start cannot be moved with the problem; give explicit p, q")
    g, R, t = rigid_motion(rotation, translation)
    out = dict(options)
    if "p" in out:
        out["p"] = (R @ np.asarray(out["p"], dtype=np.float64) + t).tolist()
    if "v" in out:
        out["v"] = (R @ np.asarray(out["v"], dtype=np.float64)).tolist()
    if "q" in out:
        out["q"] = quat.mul(g, np.asarray(out["q"], dtype=np.float64)).tolist()
    return out
