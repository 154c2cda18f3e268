"""Closest-point projection of positions onto a reference's path (:meth:`Reference.project`)."""

from __future__ import annotations

import numpy as np

from pf_gym.model.references.domain import as_points, as_theta


def _samples(ref):
    """The shared coarse-search samples ``(θ, p_d(θ))`` of the whole path (computed once per reference)."""
    if ref._proj is None:
        th = ref.path.grid(ref.n_project, min_per_piece=8)
        ref._proj = (th, ref.path.p(th))
    return ref._proj


def project(ref, p, theta_guess=None, window=None):
    """Closest path point to positions ``p`` (…, 3) → ``(theta_star, distance)`` (…).

    1. Coarse search: distance to the polyline through ``n_project`` samples
       of the whole domain or, if ``theta_guess`` is given, through
       ``n_window`` samples of ``[guess − window, guess + window] ∩ [θ0, θf]``
       (``window`` defaults to 5 % of the domain; no wrap-around on closed
       paths). The three best local minima of the polyline distance are kept,
       so that near a self-crossing (the study-2 curve visits (0, 0, 3) twice)
       both branches are refined.
    2. Newton on ``g(θ) = −(p − p_d)·p_d′`` with
       ``g′ = ‖p_d′‖² − (p − p_d)·p_d″`` from each candidate, clamped to the
       search interval (a step is taken only where ``g′ > 0``).
    3. The best of the refined candidates and the coarse sample minimum wins,
       so a failed Newton run falls back to the coarse minimum.
    """
    p = as_points(p, "p")
    bshape = p.shape[:-1]
    pf = p.reshape(-1, 3)
    nb = pf.shape[0]
    span = ref.thetaf - ref.theta0
    if theta_guess is None:
        if window is not None:
            raise ValueError("window requires theta_guess")
        th_s, p_s = _samples(ref)
        lo = np.full(nb, ref.theta0)
        hi = np.full(nb, ref.thetaf)
        th_s, p_s = th_s[None], p_s[None]
    else:
        g = np.broadcast_to(as_theta(theta_guess, ref.theta0, ref.thetaf, "theta_guess"), bshape).reshape(-1)
        w = 0.05 * span if window is None else window
        w = np.asarray(w, dtype=np.float64)
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"window must be a positive finite number, got {window!r}")
        w = np.broadcast_to(w, bshape).reshape(-1)
        lo = np.maximum(ref.theta0, g - w)
        hi = np.minimum(ref.thetaf, g + w)
        th_s = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, ref.n_window)
        p_s = ref.path.p(th_s)
    cand = np.empty((nb, 3))
    best = np.empty(nb)
    chunk = max(1, 2_000_000 // max(th_s.shape[-1], 1))
    for i0 in range(0, nb, chunk):
        sl = slice(i0, min(nb, i0 + chunk))
        ts = th_s if th_s.shape[0] == 1 else th_s[sl]
        ps = p_s if p_s.shape[0] == 1 else p_s[sl]
        cand[sl], best[sl] = _coarse(pf[sl], ts, ps)
    cand = _newton(ref, pf[:, None, :], cand, lo[:, None], hi[:, None])
    allc = np.concatenate([cand, best[:, None]], axis=1)
    dist = np.linalg.norm(pf[:, None, :] - ref.path.p(allc), axis=-1)
    j = np.argmin(dist, axis=1)
    r = np.arange(nb)
    return allc[r, j].reshape(bshape), dist[r, j].reshape(bshape)


def _newton(ref, p, th, lo, hi, iters: int = 30):
    tol = 1e-15 * max(1.0, abs(ref.thetaf), abs(ref.theta0))
    for _ in range(iters):
        d = p - ref.path.p(th)
        d1, d2 = ref.path.dp(th), ref.path.ddp(th)
        g = -np.sum(d * d1, axis=-1)
        gp = np.sum(d1 * d1, axis=-1) - np.sum(d * d2, axis=-1)
        ok = gp > 0
        new = np.clip(th - np.where(ok, g / np.where(ok, gp, 1.0), 0.0), lo, hi)
        done = np.max(np.abs(new - th)) <= tol
        th = new
        if done:
            break
    return th


def _coarse(p, ts, ps, k: int = 3):
    """Best ``k`` local minima of the distance from ``p`` (B, 3) to the polyline ``ps``.

    ``ts`` (B or 1, K) sample θ, ``ps`` (B or 1, K, 3) positions. Returns candidate θ
    (B, k) (projections on the segments) and the θ of the closest sample (B,).
    Squared distances are expanded into dot products (matrix products when the
    samples are shared), accurate to ~ε‖p‖², enough to rank candidates.
    """
    nb = p.shape[0]

    def dot(x):  # p · x over the last axis → (B, K')
        return p @ x[0].T if x.shape[0] == 1 else np.einsum("bc,bkc->bk", p, x)

    a, ab = ps[:, :-1], np.diff(ps, axis=1)
    pp = np.sum(p * p, -1)[:, None]
    aa, abab, aab = np.sum(a * a, -1), np.sum(ab * ab, -1), np.sum(a * ab, -1)
    pa = dot(a)
    apab = dot(ab) - aab
    t = np.clip(apab / np.maximum(abab, 1e-300), 0.0, 1.0)
    d = (pp - 2.0 * pa + aa) - t * (2.0 * apab - t * abab)
    nseg = d.shape[1]
    left = np.concatenate([np.full((nb, 1), np.inf), d[:, :-1]], 1)
    right = np.concatenate([d[:, 1:], np.full((nb, 1), np.inf)], 1)
    dm = np.where((d <= left) & (d <= right), d, np.inf)
    kk = min(k, nseg)
    idx = np.argpartition(dm, kk - 1, axis=1)[:, :kk]
    rows = np.arange(nb)[:, None]
    idx = np.where(np.isfinite(dm[rows, idx]), idx, np.argmin(d, axis=1)[:, None])
    if kk < k:
        idx = np.concatenate([idx, np.repeat(idx[:, :1], k - kk, 1)], 1)
    tsb = np.broadcast_to(ts, (nb, ts.shape[1]))
    tb = np.broadcast_to(t, (nb, nseg))
    cand = tsb[rows, idx] + tb[rows, idx] * (tsb[rows, idx + 1] - tsb[rows, idx])
    dsamp = np.sum(ps * ps, -1) - 2.0 * dot(ps)
    best = tsb[np.arange(nb), np.argmin(dsamp, 1)]
    return cand, best
