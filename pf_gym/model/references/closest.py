"""The closest point of a reference table's path to a position: the contour error, compiled.

The path is the table's cubic-Hermite interpolant of ``p_d`` (the curve every
kernel evaluates); :func:`closest_point` searches a window of θ, and
:func:`closest_point_wrapped` crosses the seam of a closed path.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT, NJIT_NORC
from pf_gym.model.references.table import DDP, DP, NCH, P, hermite_weights

# One signature each, given explicitly: the callers pass their sample counts as constants (256, 1024, 2, ...),
# and numba would otherwise compile a copy of the search for every constant (a "literal" type) it is called with.
_F8 = nb.types.float64
_ARGS = (_F8[:, ::1], _F8, _F8, _F8, nb.types.UniTuple(_F8, 3), _F8, _F8, nb.types.int64)


@nb.njit(**NJIT_NORC)
def _vector3(a, b, h00, h10, h01, h11, c):
    """The three channels ``c, c+1, c+2`` between the nodes ``a``, ``b`` with the weights of :func:`hermite_weights`."""
    return (
        h00 * a[c] + h10 * a[NCH + c] + h01 * b[c] + h11 * b[NCH + c],
        h00 * a[c + 1] + h10 * a[NCH + c + 1] + h01 * b[c + 1] + h11 * b[NCH + c + 1],
        h00 * a[c + 2] + h10 * a[NCH + c + 2] + h01 * b[c + 2] + h11 * b[NCH + c + 2],
    )


@nb.njit(**NJIT_NORC)
def _hermite_geometry(data, theta0, h, theta):
    """``(p_d, p_d′, p_d″)`` at ``theta`` (clamped): the position channels of :func:`eval_into` only."""
    i, h00, h10, h01, h11 = hermite_weights(data.shape[0], theta0, h, theta)
    a = data[i]
    b = data[i + 1]
    return _vector3(a, b, h00, h10, h01, h11, P), _vector3(a, b, h00, h10, h01, h11, DP), _vector3(a, b, h00, h10, h01, h11, DDP)


@nb.njit(**NJIT_NORC)
def _hermite_position(data, theta0, h, theta):
    """``p_d`` at ``theta`` (clamped), the same arithmetic as :func:`_hermite_geometry`'s first part: the samples
    of the search need no derivatives (a third of the work; the search's cost was most of a body-step's)."""
    i, h00, h10, h01, h11 = hermite_weights(data.shape[0], theta0, h, theta)
    return _vector3(data[i], data[i + 1], h00, h10, h01, h11, P)


@nb.njit(**NJIT_NORC)
def _dist2(p, q):
    return (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2


@nb.njit(_ARGS, **NJIT_NORC)
def closest_point(data, theta0, h, thetaf, p, theta_c, half_window, n_coarse):
    """``(θ*, ‖p − p_d(θ*)‖)``: the point of the path closest to ``p`` within ``θ_c ± half_window``.

    The search interval is ``[θ_c − half_window, θ_c + half_window] ∩ [θ0, θf]``
    (no wrap-around on closed paths). ``n_coarse + 1`` equally spaced samples
    give the best bracket, then Newton on ``g(θ) = −(p − p_d)·p_d′`` (with
    ``g′ = ‖p_d′‖² − (p − p_d)·p_d″``) refines it inside the bracket; the refined
    point is kept only if it is closer than the best sample. The path is the
    table's (cubic Hermite) interpolant, the curve every kernel evaluates.
    """
    lo = max(theta0, theta_c - half_window)
    hi = min(thetaf, theta_c + half_window)
    if hi <= lo:
        lo = min(max(theta_c, theta0), thetaf)
        hi = lo
    best_t = lo
    pd = _hermite_position(data, theta0, h, lo)
    best_d2 = _dist2(p, pd)
    step = (hi - lo) / n_coarse if n_coarse > 0 else 0.0
    for k in range(1, n_coarse + 1):
        tk = lo + k * step
        pd = _hermite_position(data, theta0, h, tk)
        d2 = _dist2(p, pd)
        if d2 < best_d2:
            best_d2 = d2
            best_t = tk
    a = max(lo, best_t - step)
    b = min(hi, best_t + step)
    t = best_t
    for _ in range(12):
        pd, d1, d2v = _hermite_geometry(data, theta0, h, t)
        r = (p[0] - pd[0], p[1] - pd[1], p[2] - pd[2])
        g = -(r[0] * d1[0] + r[1] * d1[1] + r[2] * d1[2])
        gp = d1[0] ** 2 + d1[1] ** 2 + d1[2] ** 2 - (r[0] * d2v[0] + r[1] * d2v[1] + r[2] * d2v[2])
        if gp <= 0.0:
            break
        tn = min(b, max(a, t - g / gp))
        if abs(tn - t) <= 1e-15 * max(1.0, abs(t)):
            t = tn
            break
        t = tn
    pd = _hermite_position(data, theta0, h, t)
    d2 = _dist2(p, pd)
    if d2 < best_d2:
        best_d2 = d2
        best_t = t
    return best_t, math.sqrt(best_d2)


@nb.njit((*_ARGS, nb.types.boolean), **NJIT_NORC)
def closest_point_wrapped(data, theta0, h, thetaf, p, theta_c, half_window, n_coarse, closed):
    """:func:`closest_point` on a closed path, where θ and θ + k·span are the same point: θ is *unwrapped*.

    ``theta_c`` may lie in any lap; the window ``θ_c ± half_window`` crosses the
    seam ``θf ≡ θ0`` where it reaches it, and the returned ``θ*`` is the
    unwrapped parameter nearest to ``theta_c`` (so a point followed from
    period to period keeps counting laps, and one just behind ``θ0`` has
    ``θ* < θ0``). With ``closed`` false it is :func:`closest_point`.
    """
    if not closed:
        return closest_point(data, theta0, h, thetaf, p, theta_c, half_window, n_coarse)
    span = thetaf - theta0
    k = math.floor((theta_c - theta0) / span)
    base = theta_c - k * span
    lo = base - half_window
    hi = base + half_window
    share = n_coarse / (2.0 * half_window) if half_window > 0.0 else 0.0
    t, d = closest_point(data, theta0, h, thetaf, p, base, half_window, n_coarse)
    if lo < theta0:  # the part of the window before the seam: the end of the previous lap
        a = max(theta0, thetaf - (theta0 - lo))
        n2 = max(2, int((thetaf - a) * share + 0.5))
        t2, d2 = closest_point(data, theta0, h, thetaf, p, 0.5 * (a + thetaf), 0.5 * (thetaf - a), n2)
        if d2 < d:
            t, d = t2 - span, d2
    if hi > thetaf:  # the part after the seam: the start of the next lap
        b = min(thetaf, theta0 + (hi - thetaf))
        n2 = max(2, int((b - theta0) * share + 0.5))
        t2, d2 = closest_point(data, theta0, h, thetaf, p, 0.5 * (theta0 + b), 0.5 * (b - theta0), n2)
        if d2 < d:
            t, d = t2 + span, d2
    return t + k * span, d


@nb.njit(**NJIT)
def closest_points(data, theta0, h, thetaf, points, theta_c, half_window, n_coarse, closed, theta_out, dist_out):
    """:func:`closest_point_wrapped` for each row of ``points`` (N, 3) and ``theta_c`` (N,)."""
    for i in range(points.shape[0]):
        theta_out[i], dist_out[i] = closest_point_wrapped(
            data, theta0, h, thetaf, (points[i, 0], points[i, 1], points[i, 2]), theta_c[i], half_window, n_coarse, closed
        )


def closest(table, points, theta_c, half_window: float | None = None, n_coarse: int = 32, closed: bool = False):
    """``(θ*, distance)`` of the points of ``table``'s path closest to ``points`` (…, 3) near ``theta_c`` (…)
    (:func:`closest_point` for each).

    ``table`` is a :class:`~pf_gym.model.references.table.ReferenceTable`; ``half_window`` defaults to 10 % of
    its domain. With ``closed`` the window wraps around the seam and θ* is unwrapped
    (:func:`closest_point_wrapped`).
    """
    pts = np.asarray(points, dtype=np.float64)
    shape = pts.shape[:-1]
    flat = np.ascontiguousarray(pts.reshape(-1, 3))
    tc = np.ascontiguousarray(np.broadcast_to(np.asarray(theta_c, dtype=np.float64), shape).reshape(-1))
    w = 0.1 * (table.thetaf - table.theta0) if half_window is None else float(half_window)
    th, d = np.empty(flat.shape[0]), np.empty(flat.shape[0])
    closest_points(table.data, table.theta0, table.h, table.thetaf, flat, tc, w, int(n_coarse), bool(closed), th, d)
    return th.reshape(shape), d.reshape(shape)
