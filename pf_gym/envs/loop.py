"""The closed loop in one compiled pass: a control law run inside the env's step, body by body.

A *row law* is a compiled function of one body

    law(x, r, c, e, out, data, seen, r2, xm)

writing the action ``[f, τ, θ̈]`` for the observation row ``x`` to ``out``:
``r`` is :func:`~pf_gym.model.references.table.eval_consistent` at ``x``'s θ,
``c`` the law's parameter record, ``e`` the body's entry of a per-body input
(a controller's external ``U_θ``, a θ̇ command), ``data`` the reference table,
``seen`` :func:`pf_gym.model.errors.body_error` of ``(x, r)`` -- the error
the env has just computed for the observation, so it is not computed twice --
and ``r2`` (NCH,), ``xm`` (NX,) scratch. The controllers' row laws live with
them (:mod:`baselines`); this module only runs one, so the envs need no
controller.

:func:`closed_loop_rows` advances the active bodies by one period under their
actions ``u`` (:func:`pf_gym.envs.kernel.step_row`, the env's step) and writes
each body's action for the *next* period from its new observation to
``unext``, while the reference evaluation and the error are still in hand;
:func:`law_rows` computes actions from observations alone (at reset), and
:func:`predict_rows` is a controller's ``predict`` over a batch of
observation rows (the one loop of every compiled built-in law). Per
body the operations and their order are exactly those of the env's step
followed by the controller's ``predict`` on the observation, so the results
are bit-identical to the two calls (``tests/baselines/test_fused.py``).

All three are inlined templates: a caller compiles them for one law (module-level
functions, so that numba caches them), with reference counting off
(:data:`~pf_gym.algebra.compiled.NJIT_NORC`) and the scratch arrays passed in.
"""

from __future__ import annotations

import math

import numba as nb

from pf_gym.envs.kernel import first_non_finite_action, step_row
from pf_gym.model.dynamics import NU, NX, THETA
from pf_gym.model.errors import body_error
from pf_gym.model.references.table import consistent_rates, eval_consistent


@nb.njit(inline="always")
def _finite_row(out):
    for k in range(NU):
        if not math.isfinite(out[k]):
            return False
    return True


@nb.njit(inline="always")
def closed_loop_rows(law, b, u, unext, active, data, cfg, prm, ext, r, r2, xold, xm, ua):
    """One period of the closed loop for the ``active`` bodies of ``b`` (:data:`~pf_gym.envs.layout.BodyArrays`).

    ``u`` (N, 7) are the actions of this period, ``unext`` (N, 7) receives the
    law's actions for the next one, ``prm`` is the law's parameter record and
    ``ext`` (N,) its per-body input. Inactive bodies are not touched. Returns
    ``(bad, bad_next)``: the first active row whose action ``u`` is not finite
    (nothing is stepped then), and the first row whose next action is not
    finite (every active body was stepped); −1 for none.
    """
    c = cfg[0]
    bad = first_non_finite_action(u, active)
    if bad >= 0:
        return bad, -1
    bad_next = -1
    lc = prm[0]
    for i in range(b.x.shape[0]):
        if not active[i]:
            continue
        moved, seen = step_row(b, i, u, data, c, r, xold, ua)
        consistent_rates(data, c.theta0, c.h, b.x[i, THETA], r)  # r is now eval_consistent at the new θ
        x = b.obs[i, :NX]
        if moved:  # the observed state was clipped: evaluate the law where the controller would
            eval_consistent(data, lc.theta0, lc.h, x[THETA], r)
            seen = body_error(x, r)
        law(x, r, lc, ext[i], unext[i], data, seen, r2, xm)
        if bad_next < 0 and not _finite_row(unext[i]):
            bad_next = i
    return -1, bad_next


@nb.njit(inline="always")
def law_rows(law, obs, rows, unext, data, prm, ext, r, r2, xm):
    """The law's actions for the observations ``obs[rows]`` into ``unext[rows]``; the first non-finite row, or −1."""
    lc = prm[0]
    bad = -1
    for i in rows:
        x = obs[i, :NX]
        eval_consistent(data, lc.theta0, lc.h, x[THETA], r)
        law(x, r, lc, ext[i], unext[i], data, body_error(x, r), r2, xm)
        if bad < 0 and not _finite_row(unext[i]):
            bad = i
    return bad


@nb.njit(inline="always")
def first_non_finite(x):
    """Index of the first row of ``x`` whose state columns are not all finite, or −1."""
    for i in range(x.shape[0]):
        for k in range(NX):
            if not math.isfinite(x[i, k]):
                return i
    return -1


@nb.njit(inline="always")
def predict_rows(law, x, uext, out, data, prm, r, r2, xm):
    """The law's actions for every observation row of ``x`` (N, ≥15) into ``out`` (N, 7): a compiled ``predict``.

    ``uext`` (N,) is the per-row input. Returns the index of the first row with a
    non-finite state (nothing is computed then), or −1. Per row the operations
    are those of :func:`law_rows`, so ``predict`` and the fused loop agree bit for bit.
    """
    bad = first_non_finite(x)
    if bad >= 0:
        return bad
    c = prm[0]
    for i in range(x.shape[0]):
        xi = x[i]
        eval_consistent(data, c.theta0, c.h, xi[THETA], r)
        law(xi, r, c, uext[i], out[i], data, body_error(xi, r), r2, xm)
    return -1
