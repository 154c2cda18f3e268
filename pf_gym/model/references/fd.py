"""Finite-difference stencils for user-supplied callables (:class:`~.curves.CallablePath`,
:class:`~.frames.AttitudeFunction`).

Weights come from the Vandermonde system solved in exact rational arithmetic,
and differences are taken relative to the first stencil value, so constants
differentiate to exactly zero.
"""

from __future__ import annotations

import functools
import math
from fractions import Fraction

import numpy as np

__all__ = ["FD_REL_STEP", "fd_derivative"]

#: Steps (× domain length) for the 1st, 2nd and 3rd derivative, tuned on sines of
#: 0.5 to 6 periods per domain (balance of O(h⁶) truncation and O(ε/h^k) round-off).
FD_REL_STEP = {1: 1e-3, 2: 2e-3, 3: 4e-3}
_FD_HALF = {1: 3, 2: 3, 3: 4}  # central stencils with 2m+1 points: all 6th order


@functools.lru_cache(maxsize=256)
def _fd_weights_exact(offsets: tuple, k: int) -> np.ndarray:
    """Weights for integer ``offsets`` in exact rational arithmetic (Vandermonde system)."""
    n = len(offsets)
    a = [[Fraction(o) ** i for o in offsets] + [Fraction(math.factorial(k) if i == k else 0)] for i in range(n)]
    for c in range(n):  # Gauss-Jordan, exact
        piv = next(r for r in range(c, n) if a[r][c] != 0)
        a[c], a[piv] = a[piv], a[c]
        inv = 1 / a[c][c]
        a[c] = [v * inv for v in a[c]]
        for r in range(n):
            if r != c and a[r][c] != 0:
                f = a[r][c]
                a[r] = [vr - f * vc for vr, vc in zip(a[r], a[c])]
    return np.array([float(a[i][n]) for i in range(n)])


def _fd_weights(offsets, k: int) -> np.ndarray:
    """Weights ``w`` with ``f^(k)(x) ≈ Σ_j w_j f(x + o_j h) / h^k`` (exact for degree < len(o))."""
    return _fd_weights_exact(tuple(int(o) for o in offsets), k)


def fd_derivative(f, theta, k: int, lo: float, hi: float, h: float, extrapolate: bool = False):
    """k-th derivative (k = 1, 2, 3) of ``f`` at ``theta`` by finite differences.

    ``f`` maps a 1-D float array ``(n,)`` to ``(n, d)``. Central stencils (7, 7 and
    9 points for k = 1, 2, 3; truncation ``O(h⁶)``) are used where they fit in
    ``[lo, hi]``; closer to an end the stencil is shifted inside the domain and
    gets two extra points (truncation ``O(h⁸)``, ``O(h⁷)``, ``O(h⁸)``, larger
    constants), so ``f`` is never evaluated outside the domain unless
    ``extrapolate`` is true (then always central, up to ``4h`` outside).
    Returns ``theta.shape + (d,)``.
    """
    th = np.asarray(theta, dtype=np.float64)
    flat = th.reshape(-1)
    m = _FD_HALF[k]
    if extrapolate:
        groups = [(np.ones(flat.shape, bool), None)]
    else:
        central = (flat - m * h >= lo) & (flat + m * h <= hi)
        n_s = 2 * m + 3
        s_lo = np.ceil((lo - flat) / h).astype(np.int64)  # first offset >= lo
        s_hi = np.floor((hi - flat) / h).astype(np.int64) - (n_s - 1)  # last offset <= hi
        groups = [(central, None), (~central, np.where(flat - m * h < lo, s_lo, s_hi))]
    out = None
    for mask, sh in groups:
        idx = np.nonzero(mask)[0]
        if idx.size == 0:
            continue
        if sh is None:
            offs = np.arange(-m, m + 1, dtype=np.float64)[None, :].repeat(idx.size, 0)
            wts = _fd_weights(offs[0], k)[None, :].repeat(idx.size, 0)
        else:
            si = sh[idx]
            offs = (si[:, None] + np.arange(2 * m + 3)[None, :]).astype(np.float64)
            uniq, inv = np.unique(si, return_inverse=True)
            table = np.stack([_fd_weights(u + np.arange(2 * m + 3), k) for u in uniq])
            wts = table[inv.reshape(-1)]
        pts = flat[idx, None] + offs * h
        vals = np.asarray(f(pts.reshape(-1)), dtype=np.float64)
        vals = vals.reshape(idx.size, offs.shape[1], -1)
        vals = vals - vals[:, :1]  # Σ w_j = 0: exact for constants despite rounded weights
        der = np.einsum("nj,njd->nd", wts, vals) / h**k
        if out is None:
            out = np.empty((flat.size, der.shape[-1]))
        out[idx] = der
    if out is None:  # empty theta
        out = np.empty((0, np.asarray(f(np.array([lo]))).reshape(1, -1).shape[1]))
    return out.reshape(th.shape + (out.shape[-1],))
