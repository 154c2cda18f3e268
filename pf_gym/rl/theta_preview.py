"""Preview features of a θ-policy: the time-optimal speed ahead and the actuators' clip state.

Opt-in (``ThetaPolicy-v0(preview=True)``): appended after the
:data:`~pf_gym.rl.theta_features.FEATURE_NAMES` of :class:`~pf_gym.rl.theta_features.ThetaFeatures`.

* ``θ̇*(θ + Δ)`` for ``Δ ∈`` :data:`PREVIEW` × the domain, and the minimum of
  ``θ̇*`` over the window ``[θ, θ + PREVIEW_WINDOW·(θf − θ0)]``, all divided by
  ``v_max`` (the top θ̇ command). ``θ̇*`` is the time-optimal profile of
  :func:`pf_gym.model.time_optimal.time_optimal` on the env's *nominal* plant
  (its force and torque limits, mass, inertia, gravity): the fastest exact
  traversal from rest at ``θ0``. Where the reference curves, ``θ̇*`` drops --
  ``p̈ = p_d′ θ̈ + p_d″ θ̇²`` must stay inside the force box -- so the minimum
  over the window is the speed the body must be down to by the next turn.
* the clip state over the last decision period, from the commanded actions
  ``u_k`` and the bounds ``high`` of the env: the fraction of control periods
  in which some force component was clipped (``|f_i| > high_i``), the same for
  the torque, and the largest ratios ``max_k max_i |f_i|/high_i`` and
  ``max_k max_i |τ_i|/high_i`` (1 = at the limit; clipped at ``FEATURE_CLIP``).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT
from pf_gym.model.dynamics import THETA

#: θ fractions (of the domain) ahead of θ at which the time-optimal speed θ̇* is observed
PREVIEW = (0.0, 0.01, 0.02, 0.04, 0.08)
#: the window (a fraction of the domain) ahead of θ over which the minimum of θ̇* is observed
PREVIEW_WINDOW = 0.05
PREVIEW_NAMES = (
    tuple(f"theta_dot_star_{k}" for k in range(len(PREVIEW)))
    + ("theta_dot_star_min",)
    + ("force_clip_fraction", "torque_clip_fraction", "force_ratio_max", "torque_ratio_max")
)
PREVIEW_DIM = len(PREVIEW_NAMES)
#: first index of each group, relative to the start of the preview block
P_STAR, P_STAR_MIN, P_CLIP = 0, len(PREVIEW), len(PREVIEW) + 1


class Preview:
    """The time-optimal profile of a plant on a uniform grid, and the clip accumulators of ``n`` rows.

    ``plant`` is the env's nominal :class:`~pf_gym.model.plant.Plant`; ``high``
    the 7-D action bounds the env clips to; ``v_max`` the top θ̇ command.
    """

    def __init__(self, plant, high, v_max: float, n_grid: int = 2000):
        from pf_gym.model.time_optimal import time_optimal

        prof = time_optimal(plant, n_grid=n_grid)
        self.n_grid = int(n_grid)
        self.theta0 = float(prof.theta[0])
        self.h = float(prof.theta[1] - prof.theta[0])
        self.star = np.ascontiguousarray(prof.theta_dot, dtype=np.float64)
        self.total_time = prof.total_time
        ref = plant.reference
        self.span = float(ref.thetaf - ref.theta0)
        self.high = np.ascontiguousarray(np.asarray(high, dtype=np.float64)[:6])
        self.v_max = float(v_max)
        self._look = np.asarray(PREVIEW, dtype=np.float64) * self.span
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        self.n = n
        self.acc = np.zeros((n, 5))  # force-clipped periods, torque-clipped periods, max ratios f, τ, periods

    def reset_rows(self, n: int, rows) -> None:
        if n != self.n:
            self._alloc(n)
            rows = np.arange(n)
        self.acc[np.asarray(rows, dtype=np.int64)] = 0.0

    def record(self, action, rows) -> None:
        clip_rows(np.ascontiguousarray(action, dtype=np.float64), np.asarray(rows, dtype=np.int64), self.high, self.acc)

    def into(self, obs, rows, out, col: int, clip: float) -> None:
        """Preview features of ``obs[rows]`` into ``out[rows, col:col + PREVIEW_DIM]``; restarts the clip accumulation."""
        preview_rows(
            obs,
            rows,
            self.star,
            self.theta0,
            self.h,
            self._look,
            PREVIEW_WINDOW * self.span,
            self.v_max,
            self.acc,
            out,
            col,
            clip,
        )


@nb.njit(**NJIT)
def star_at(star, th0, h, th):
    """``θ̇*`` at ``th`` by linear interpolation on the uniform grid (clamped to its ends)."""
    s = (th - th0) / h
    n = star.shape[0] - 1
    if s <= 0.0:
        return star[0]
    if s >= n:
        return star[n]
    i = int(s)
    w = s - i
    return (1.0 - w) * star[i] + w * star[i + 1]


@nb.njit(**NJIT)
def clip_rows(act, rows, high, acc):
    for i in rows:
        rf = 0.0
        rt = 0.0
        for k in range(3):
            rf = max(rf, abs(act[i, k]) / high[k])
            rt = max(rt, abs(act[i, 3 + k]) / high[3 + k])
        acc[i, 0] += 1.0 if rf > 1.0 else 0.0
        acc[i, 1] += 1.0 if rt > 1.0 else 0.0
        acc[i, 2] = max(acc[i, 2], rf)
        acc[i, 3] = max(acc[i, 3], rt)
        acc[i, 4] += 1.0


@nb.njit(**NJIT)
def preview_rows(obs, rows, star, th0, h, look, window, v_max, acc, out, col, clip):
    for i in rows:
        th = obs[i, THETA]
        f = out[i]
        for j in range(look.shape[0]):
            f[col + P_STAR + j] = star_at(star, th0, h, th + look[j]) / v_max
        # minimum over the window: the interpolant's minimum is at a node or at an end
        m = min(star_at(star, th0, h, th), star_at(star, th0, h, th + window))
        k0 = int(np.ceil((th - th0) / h))
        k1 = int(np.floor((th + window - th0) / h))
        for k in range(max(k0, 0), min(k1, star.shape[0] - 1) + 1):
            m = min(m, star[k])
        f[col + P_STAR_MIN] = m / v_max
        periods = acc[i, 4]
        f[col + P_CLIP] = acc[i, 0] / periods if periods > 0 else 0.0
        f[col + P_CLIP + 1] = acc[i, 1] / periods if periods > 0 else 0.0
        f[col + P_CLIP + 2] = acc[i, 2]
        f[col + P_CLIP + 3] = acc[i, 3]
        for k in range(col, col + P_CLIP + 4):
            f[k] = min(clip, max(-clip, f[k]))
        for k in range(5):
            acc[i, k] = 0.0
