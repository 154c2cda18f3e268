"""Built-in paths whose curvature varies: a closed race track with a climb, a 3-D figure-eight, a climb.

* :class:`CurvatureTrack` -- a closed track built from its curvature profile
  (straights and turns of given radii joined by smooth curvature ramps), with an
  optional smooth climb and descent; parametrised by arc length of its plan view,
  so a constant ``θ̇`` is a nearly constant speed;
* :class:`FigureEight` -- a lemniscate whose two lobes cross at different heights;
* :class:`ClimbPath` -- a path that rises ``height`` over its length while weaving sideways.

All are C³ (``p‴`` continuous, so a tangent frame's ``ω_d′`` has no jumps) with
analytic derivatives up to third order (the track's plan view by quadrature of
its exact heading).
"""

from __future__ import annotations

import math

import numpy as np

from pf_gym._validate import finite_number, float_array, shown, vector
from pf_gym.model.references.base import Path

__all__ = ["CurvatureTrack", "FigureEight", "ClimbPath", "TRACK_HALF"]

#: half of the default track, as (length m, turn angle rad) segments: the other half repeats it turned by π
TRACK_HALF = ((3.0, 0.0), (0.6 * math.pi / 2, math.pi / 2), (2.0, 0.0), (2.0 * math.pi / 2, math.pi / 2), (3.0, 0.0))
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)


def _ramp(t):
    """Smoothstep ``R(t) = 3t² − 2t³`` on [0, 1] (0 before, 1 after), its derivative and its integral from −∞."""
    c = np.clip(t, 0.0, 1.0)
    r = c * c * (3.0 - 2.0 * c)
    dr = np.where((t > 0.0) & (t < 1.0), 6.0 * c * (1.0 - c), 0.0)
    integral = np.where(t >= 1.0, t - 0.5, c**3 - 0.5 * c**4)
    return r, dr, integral


class CurvatureTrack(Path):
    """A closed track from its curvature profile, θ ∈ [0, 1], starting at the origin heading along +x.

    ``half`` lists ``(length, turn angle)`` segments (a straight has angle 0, a
    turn of angle φ over length ℓ has radius ℓ/φ) whose angles sum to π; the
    second half repeats the first turned by π about the midpoint, which closes
    the track exactly (each half's displacement is the other's negative). The
    curvature steps between segments are smoothed by ramps ``R(t) = 3t² − 2t³``
    of length ``ramp`` (m) centred on the segment ends, which keep each turn's
    angle; so ``κ(s)`` is C¹ and ``p‴`` continuous. The heading
    ``ψ(s) = ∫κ`` is exact, the plan view ``∫(cos ψ, sin ψ) ds`` is integrated
    by 10-point Gauss–Legendre on 2048 intervals (error ~1e-14 m). Height:
    ``z(θ) = climb (1 − cos 2πθ) / 2`` (a climb over the first half, a descent
    over the second). θ is the plan-view arc length over its total, so
    ``‖p_d′‖ = L √(1 + (dz/ds)²)``.
    """

    def __init__(self, half=TRACK_HALF, ramp: float = 0.3, climb: float = 1.5, name: str = "track"):
        seg = float_array(half)
        if seg is None or seg.ndim != 2 or seg.shape[1] != 2 or seg.shape[0] < 1 or not np.all(np.isfinite(seg)):
            raise ValueError(f"half must be a sequence of (length, turn angle) pairs of real numbers, got {shown(half)}")
        if np.any(seg[:, 0] <= 0):
            raise ValueError(f"half: every segment length must be positive, got {seg[:, 0].tolist()}")
        if abs(seg[:, 1].sum() - math.pi) > 1e-9:
            raise ValueError(f"half: the turn angles must sum to pi (half a loop), got {seg[:, 1].sum()!r}")
        self.ramp = finite_number(ramp, "ramp")
        if not 1e-6 <= self.ramp <= seg[:, 0].min():
            raise ValueError(f"ramp must lie in [1e-6, shortest segment = {seg[:, 0].min():g}] m, got {ramp!r}")
        self.climb = finite_number(climb, "climb")
        self.half = tuple(map(tuple, seg.tolist()))
        ends = np.concatenate([[0.0], np.cumsum(seg[:, 0])])
        self._a, self._b, self._k = ends[:-1], ends[1:], seg[:, 1] / seg[:, 0]
        self.half_length = float(ends[-1])
        self.plan_length = 2.0 * self.half_length
        self.theta0, self.thetaf, self.closed, self.name = 0.0, 1.0, True, name
        nodes = np.linspace(0.0, self.half_length, 2049)
        self._nodes = nodes
        self._cum = np.concatenate([[np.zeros(2)], np.cumsum(self._gl(nodes[:-1], nodes[1:]), axis=0)])
        self._end = self._cum[-1].copy()

    @property
    def breakpoints(self) -> np.ndarray:
        """θ of the ramps' ends (both halves), where ``κ″`` (hence ``p⁗``) jumps; and the domain's ends."""
        e = 0.5 * self.ramp
        s = np.concatenate([self._a - e, self._a + e, self._b - e, self._b + e])
        s = np.concatenate([s, s + self.half_length]) / self.plan_length
        return np.unique(np.clip(np.concatenate([[0.0, 1.0], s]), 0.0, 1.0))

    # -- plan view of one half, in arc length s
    def _heading(self, s):
        """``(ψ, κ, κ′)`` of the half at arc length ``s``."""
        s = np.asarray(s, dtype=np.float64)[..., None]
        e = self.ramp
        ra, dra, ia = _ramp((s - self._a) / e + 0.5)
        rb, drb, ib = _ramp((s - self._b) / e + 0.5)
        psi = np.sum(self._k * e * (ia - ib), axis=-1)
        kap = np.sum(self._k * (ra - rb), axis=-1)
        dkap = np.sum(self._k * (dra - drb), axis=-1) / e
        return psi, kap, dkap

    def _gl(self, lo, hi):
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        pts = mid[..., None] + half[..., None] * _GL_X
        psi = self._heading(pts)[0]
        return half[..., None] * np.stack([np.cos(psi) @ _GL_W, np.sin(psi) @ _GL_W], axis=-1)

    def _plan(self, s):
        k = np.clip(np.searchsorted(self._nodes, s, side="right") - 1, 0, self._nodes.size - 2)
        return self._cum[k] + self._gl(self._nodes[k], s)

    def _split(self, t):
        """Arc length within its half, and whether it is the second half, of each θ."""
        s = np.asarray(t, dtype=np.float64) * self.plan_length
        second = s > self.half_length
        return np.where(second, s - self.half_length, s), second

    # -- the path, per unit θ
    def p(self, t):
        t = np.asarray(t, dtype=np.float64)
        sh, second = self._split(t)
        xy = self._plan(sh)
        xy = np.where(second[..., None], self._end - xy, xy)
        z = 0.5 * self.climb * (1.0 - np.cos(2.0 * math.pi * t))
        return np.concatenate([xy, z[..., None]], axis=-1)

    def _derivs(self, t):
        t = np.asarray(t, dtype=np.float64)
        sh, second = self._split(t)
        psi, kap, dkap = self._heading(sh)
        psi = psi + math.pi * second
        c, s = np.cos(psi), np.sin(psi)
        L = self.plan_length
        w = 2.0 * math.pi
        h = 0.5 * self.climb
        d1 = L * np.stack([c, s, 0.0 * c], -1)
        d2 = L**2 * kap[..., None] * np.stack([-s, c, 0.0 * c], -1)
        d3 = L**3 * (dkap[..., None] * np.stack([-s, c, 0.0 * c], -1) - (kap**2)[..., None] * np.stack([c, s, 0.0 * c], -1))
        d1[..., 2] = h * w * np.sin(w * t)
        d2[..., 2] = h * w**2 * np.cos(w * t)
        d3[..., 2] = -h * w**3 * np.sin(w * t)
        return d1, d2, d3

    def dp(self, t):
        return self._derivs(t)[0]

    def ddp(self, t):
        return self._derivs(t)[1]

    def dddp(self, t):
        return self._derivs(t)[2]


class _ClosedForm(Path):
    """A path given in closed form by ``_d(θ, k)``, its k-th θ-derivative (k = 0 … 3)."""

    def p(self, t):
        return self._d(t, 0)

    def dp(self, t):
        return self._d(t, 1)

    def ddp(self, t):
        return self._d(t, 2)

    def dddp(self, t):
        return self._d(t, 3)


class FigureEight(_ClosedForm):
    """``p_d(θ) = center + [a sin φ, (b/2) sin 2φ, h cos φ]``, ``φ = 2πθ``, θ ∈ [0, 1] (closed).

    A lemniscate of Gerono in the x-y plane whose two passes through the
    crossing ``x = y = 0`` are ``2h`` apart in height (at ``φ = 0`` and ``π``),
    so it never meets itself; its curvature peaks at the ends of the lobes.
    """

    def __init__(self, a: float = 2.5, b: float = 2.0, h: float = 0.5, center=(0.0, 0.0, 0.0)):
        self.a, self.b, self.h = (finite_number(v, n) for v, n in ((a, "a"), (b, "b"), (h, "h")))
        if self.a <= 0 or self.b <= 0 or self.h <= 0:
            raise ValueError(f"a, b and h must be positive, got {a!r}, {b!r}, {h!r}")
        self.center = vector(center, 3, "center")
        self.theta0, self.thetaf, self.closed, self.name = 0.0, 1.0, True, "figure8"

    def _d(self, t, k):
        """k-th θ-derivative."""
        t = np.asarray(t, dtype=np.float64)
        w = 2.0 * math.pi
        ph = w * t + 0.5 * math.pi * k  # d^k/dφ^k sin φ = sin(φ + kπ/2)
        x = self.a * w**k * np.sin(ph)
        y = 0.5 * self.b * (2.0 * w) ** k * np.sin(2.0 * w * t + 0.5 * math.pi * k)
        z = self.h * w**k * np.cos(ph)
        out = np.stack([x, y, z], axis=-1)
        return out + self.center if k == 0 else out


class ClimbPath(_ClosedForm):
    """``p_d(θ) = [length θ, weave sin 2πθ, height (θ − sin(2πθ)/(2π))]``, θ ∈ [0, 1].

    It starts and ends level (``z′ = 0``), climbs steepest half-way (slope
    ``2 height / length`` in the vertical plane) and weaves ``±weave`` sideways.
    """

    def __init__(self, length: float = 6.0, height: float = 3.0, weave: float = 1.0):
        self.length, self.height, self.weave = (
            finite_number(v, n) for v, n in ((length, "length"), (height, "height"), (weave, "weave"))
        )
        if self.length <= 0:
            raise ValueError(f"length must be positive, got {length!r}")
        self.theta0, self.thetaf, self.closed, self.name = 0.0, 1.0, False, "climb"

    def _d(self, t, k):
        t = np.asarray(t, dtype=np.float64)
        w = 2.0 * math.pi
        s = np.sin(w * t + 0.5 * math.pi * k) * w**k
        ramp = t if k == 0 else (1.0 + 0.0 * t if k == 1 else 0.0 * t)  # d^k θ / dθ^k
        x = self.length * ramp
        y = self.weave * s
        z = self.height * (ramp - s / w)
        return np.stack([x, y, z], axis=-1)
