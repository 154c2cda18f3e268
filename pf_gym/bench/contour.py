"""Contour and lag errors: the closest path point near the body's own θ, tracked from period to period.

For a body at ``p`` with pose parameter ``θ`` on the reference table's path
``p_d`` (the cubic-Hermite curve every kernel evaluates):

    θ* = argmin_{|ϑ − θ| ≤ W} ‖p − p_d(ϑ)‖,   contour error e_c = ‖p − p_d(θ*)‖,
    lag error e_l = s(θ) − s(θ*)   (s the table's arc-length channel; m, signed)

``e_l > 0`` when the body is behind the point its θ refers to. The window
``W`` (:data:`WINDOW` of the θ domain) keeps θ* on the stretch of path the
body is following, so a path that comes back near itself (the spatial loop of
study 2) does not make θ* jump to another pass; when the minimum lies on the
window's edge the search continues beyond it (:func:`search_full`), so a body
that falls far behind its own θ still gets its true distance and lag. On a closed path the window
wraps around the seam and ``e_l`` is wrapped into ``[−L/2, L/2)`` (``L`` the
length). Both errors are invariant under a rigid change of the world frame:
distances and arc lengths are.

The *full* search is :func:`pf_gym.model.references.closest.closest_point` on
the window (``N_FULL`` coarse samples, then Newton). Between two full searches
(every ``check_every`` periods) θ* is *tracked*: Newton from the previous θ*
inside ±``LOCAL`` table intervals, accepted only when the minimum lies strictly
inside that small window and inside the full window; otherwise the full
search runs. Tracking finds the same minimum as the full search unless another
stretch of the window becomes closer between two checks; ``tests/test_metrics.py``
checks that both give the same metrics on the reproduced studies.
"""

from __future__ import annotations

import math

import numba as nb

from pf_gym.algebra.compiled import NJIT
from pf_gym.model.references.closest import closest_point
from pf_gym.model.references.table import S, eval_channel

#: half-width of the search window around θ, as a fraction of the θ domain
WINDOW = 0.1
#: coarse samples of the full search
N_FULL = 32
#: half-width of the tracking window, in table intervals, and its coarse samples
LOCAL = 8.0
N_LOCAL = 2
#: periods between two full searches (1: a full search every period)
CHECK_EVERY = 16


@nb.njit(inline="always")
def arc_length(data, theta0, h, theta):
    """``s(θ)``: the table's arc-length channel at ``θ`` (clamped), as every kernel interpolates it."""
    return eval_channel(data, theta0, h, theta, S)


@nb.njit(inline="always")
def _search(data, theta0, h, thetaf, p, a, b, n):
    """Closest point on ``[a, b]`` with ``n`` coarse samples."""
    return closest_point(data, theta0, h, thetaf, p, 0.5 * (a + b), 0.5 * (b - a), max(2, n))


@nb.njit(inline="always")
def _search_span(data, theta0, h, thetaf, closed, p, lo, hi, n):
    """Closest point on ``[lo, hi]`` with about ``n`` coarse samples: clipped to the domain, or wrapped on a closed path."""
    t, d = _search(data, theta0, h, thetaf, p, max(lo, theta0), min(hi, thetaf), n)
    if closed:
        share = n / (hi - lo)
        if lo < theta0:
            a = max(theta0, thetaf - (theta0 - lo))
            t2, d2 = _search(data, theta0, h, thetaf, p, a, thetaf, int((thetaf - a) * share + 0.5))
            if d2 < d:
                t, d = t2, d2
        if hi > thetaf:
            b = min(thetaf, theta0 + (hi - thetaf))
            t2, d2 = _search(data, theta0, h, thetaf, p, theta0, b, int((b - theta0) * share + 0.5))
            if d2 < d:
                t, d = t2, d2
    return t, d


@nb.njit(inline="always")
def _offset(t, th, closed, span):
    off = t - th
    if closed:
        off -= span * math.floor(off / span + 0.5)
    return off


@nb.njit(**NJIT)
def search_full(data, theta0, h, thetaf, closed, p, theta, window, n):
    """``(θ*, e_c)``: the closest point on ``θ ± window`` (wrapping around the seam of a closed path).

    When it lies on an edge of the window (not an end of an open path), the
    distance still decreases beyond it: the search continues window by window
    in that direction, so that a body far behind (or ahead of) its own θ gets
    its true contour and lag errors, not the window's edge.
    """
    th = min(max(theta, theta0), thetaf)
    span = thetaf - theta0
    t, d = _search_span(data, theta0, h, thetaf, closed, p, th - window, th + window, n)
    eps = 1e-9 * window
    for _ in range(int(span / window) + 1):
        off = _offset(t, th, closed, span)
        if off <= -window + eps and (closed or t > theta0 + eps):
            lo, hi = t - window, t
        elif off >= window - eps and (closed or t < thetaf - eps):
            lo, hi = t, t + window
        else:
            break
        t2, d2 = _search_span(data, theta0, h, thetaf, closed, p, lo, hi, n)
        if not d2 < d:
            break
        t, d = t2, d2
    return t, d


@nb.njit(inline="always")
def _in_window(t, th, window, closed, span):
    off = t - th
    if closed:
        off -= span * math.floor(off / span + 0.5)
    return abs(off) <= window


@nb.njit(**NJIT)
def contour_lag(data, theta0, h, thetaf, closed, length, p, theta, theta_prev, window, local, full):
    """``(θ*, e_c, e_l)`` of a body (module docstring); ``theta_prev`` is the last θ* (NaN: none), ``full`` forces the full search."""
    th = min(max(theta, theta0), thetaf)
    span = thetaf - theta0
    ok = False
    t = th
    d = 0.0
    if not full and theta_prev == theta_prev:
        t, d = closest_point(data, theta0, h, thetaf, p, theta_prev, local, N_LOCAL)
        a = max(theta0, theta_prev - local)
        b = min(thetaf, theta_prev + local)
        eps = 1e-6 * local
        inside_a = t > a + eps or (a == theta0 and not closed)
        inside_b = t < b - eps or (b == thetaf and not closed)
        # a tracked minimum outside the window is kept only if the last one was outside too (found beyond its edge)
        ok = (
            inside_a
            and inside_b
            and (_in_window(t, th, window, closed, span) or not _in_window(theta_prev, th, window, closed, span))
        )
    if not ok:
        t, d = search_full(data, theta0, h, thetaf, closed, p, th, window, N_FULL)
    lag = arc_length(data, theta0, h, th) - arc_length(data, theta0, h, t)
    if closed:
        lag -= length * math.floor(lag / length + 0.5)
    return t, d, lag
