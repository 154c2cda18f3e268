"""Pose-following on the error in the reference frame, ``q̂_l = q̂_d* ∘ q̂``: a frame-invariant variant of eqs. 6–10.

Why a variant
-------------
The paper's error ``q̂_e = q̂ ∘ q̂_d*`` (eq. 6) has the translation
``p_e = p − R_e p_d`` (``R_e = R(q_e)``). Under a change of world frame
``G = (R_g, t)`` (``p ↦ R_g p + t``, ``q ↦ g ∘ q``) it becomes
``q̂_e ↦ Ĝ ∘ q̂_e ∘ Ĝ*``, whose translation is ``R_g p_e + (I − R_g R_e R_gᵀ) t``,
not ``R_g p_e``. Mapped back to the original frame (``Ad_{Ĝ*}``, which adds
``−t × φ n`` to the translational part), the feedback (10) with Wang & Yu's
log ``ln q̂_e = ½(φ n + ε p_e)`` differs by ``½((I − R_e) t − t × φ n)``, which is
``O(φ² |t|)``: second order in the attitude error, scaled by the distance to
the world origin. So the closed loop the paper's law designs depends on where
the origin is (``pf_gym.bench.paper.checks`` measures it). The error of the body
seen from the reference frame,

    q̂_l = q̂_d*(θ) ∘ q̂  ↦  q̂_d* ∘ Ĝ* ∘ Ĝ ∘ q̂ = q̂_l,

is the same for every world frame: rotation ``q_l = q_d* ∘ q``, translation
``p_l = R_dᵀ(p − p_d)`` (the body's position in path coordinates ``e1, e2, e3``).

Conventions
-----------
* ``ω̂ = [0, ω_w] + ε[0, ṗ + p × ω_w]`` is the inertial twist of eq. (12b)
  (``ω_w = R ω``, ``ω`` the body-frame state), ``q̂̇ = ½ ω̂ ∘ q̂`` (12a);
  ``ω̂_d`` (13b) is per unit θ, ``q̂_d′ = ½ ω̂_d ∘ q̂_d`` (14a).
* A superscript ``r`` marks a dual vector expressed in the **reference frame**
  (axes ``e1, e2, e3``, origin ``p_d(θ)``): ``V^r = Ad_{q̂_d*} V``. For a dual
  vector ``[0, a | 0, b]``, ``Ad_{q̂_d*} = [R_dᵀ a | R_dᵀ(b − p_d × a)]``:
  ``ω̂^r = [R_dᵀω_w | R_dᵀṗ + p_l × R_dᵀω_w]``, ``ω̂_d^r = [R_dᵀω_d | R_dᵀp_d′]``
  (the reference's own twist) and, with eq. (14b),
  ``ω̂_d^r′ = Ad_{q̂_d*} ω̂_d′ = [R_dᵀω_d′ | R_dᵀ(p_d″ + p_d′ × ω_d)]``
  (``d/dθ Ad_{q̂_d*} = −ω̂_d^r ×`` cancels on ``ω̂_d`` itself).
* Everything the law computes lives in the reference frame; the wrench it
  returns is the env's: ``f`` world, ``τ`` body.
* Body twists: ``q̂̇ = ½ q̂ ∘ ω̂^b`` with ``ω̂^b = Ad_{q̂*} ω̂ = [ω | Rᵀṗ]``. The
  error also obeys ``q̂̇_l = ½ q̂_l ∘ ω̂_l^b`` with the body-frame twist error
  ``ω̂_l^b = Ad_{q̂_l*} ω̂_l`` (the form of Wang & Yu's tracking [22]); that form
  pairs with the *body-frame* translation ``Rᵀ(p − p_d)``. This law uses the
  reference-frame form below, which pairs with the translation ``p_l`` of
  Wang & Yu's log exactly as eqs. (7a), (16) do for ``q̂_e``.

Kinematics (cf. eqs. 7a–b, 15–16)
---------------------------------
With ``q̂_d*′ = −½ q̂_d* ∘ ω̂_d`` and ``q̂_d* ∘ V ∘ q̂ = V^r ∘ q̂_l``::

    q̂̇_l = ½ (q̂_d* ∘ ω̂ ∘ q̂ − θ̇ q̂_d* ∘ ω̂_d ∘ q̂) = ½ ω̂_l ∘ q̂_l,
    ω̂_l = ω̂^r − θ̇ ω̂_d^r = [ω_l | ṗ_l + p_l × ω_l],   ω_l = R_dᵀ(ω_w − θ̇ ω_d)

the same form as (7a), (16), so ``ln q̂_l = ½(φ_l n_l + ε p_l)`` pairs with
``ω̂_l`` exactly as ``ln q̂_e`` pairs with ``ω̂_e`` in the stability analysis of
[22] that Theorems 1–2 invoke. ``λ`` (eq. 10) is the sign of the scalar part of
``q_l``, which equals that of ``q_e`` (``q_l = q_d* ∘ q_e ∘ q_d``).

Twist-error dynamics (cf. eqs. 7c–d)
------------------------------------
``d/dt (Ad_{q̂_d*} ω̂) = Ad_{q̂_d*} ω̂̇ − θ̇ ω̂_d^r × ω̂^r`` and
``d/dt (θ̇ ω̂_d^r) = θ̈ ω̂_d^r + θ̇² ω̂_d^r′``; since ``ω̂_d^r × ω̂^r = ω̂_d^r × ω̂_l``,

    ω̂̇_l = Ad_{q̂_d*}(F̂ + Û) − θ̈ ω̂_d^r − θ̇ ω̂_d^r × ω̂_l − θ̇² ω̂_d^r′

with ``F̂ + Û = ω̂̇`` of eq. (12c–d).

Feedforward and feedback (cf. eqs. 8–10)
----------------------------------------
Choosing

    Ẑ = Ad_{q̂_d*}(F̂ + Û) = U_θ ω̂_d^r + θ̇ ω̂_d^r × ω̂_l + θ̇² ω̂_d^r′ − 2 k̂p ⊙ ln(λ q̂_l) − k̂v ⊙ ω̂_l

and ``θ̈ = U_θ`` gives the designed closed loop

    ω̂̇_l = −2 k̂p ⊙ ln(λ q̂_l) − k̂v ⊙ ω̂_l

(Theorem 1 with ``q̂_l, ω̂_l`` for ``q̂_e, ω̂_e``; the gains act along the path
axes). To realise ``Ẑ = [z_r | z_d]``: from (12c),
``Ad_{q̂_d*} ω̂̇ = [R_dᵀ ω̇_w | R_dᵀ(v̇ + ṗ × ω_w + (p − p_d) × ω̇_w)]``, so

    ω̇_w = R_d z_r,   v̇ = R_d z_d − ṗ × ω_w − (p − p_d) × ω̇_w,
    τ = J Rᵀ ω̇_w + ω × J ω   (body; ω̇_w = R ω̇ because ω_w × ω_w = 0, and (1b) has −ω × Jω),
    f = m (v̇ − g)            (world; p̈ = f/m + g with the plant's known gravity g, as in eq. 12d).

Every term is a free vector or a difference of positions: nothing is
multiplied by the distance to the world origin. The θ law ``U_θ`` is the
paper's (Theorem 2 / eq. 11; ``d⊥`` is frame-invariant). Reference rates
(``eval_consistent``) and the optional lookahead are those of
:mod:`baselines.pose_following`, whose kernels pieces this module reuses.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from baselines.pose_following import PoseFollowing, predict_half_step, write_action
from baselines.profiles import LAW_MODE, MODE_CLOCK, theta_law
from pf_gym.algebra.compiled import NJIT, NJIT_NORC, dv_cross, matvec, qconj, qmul, qrot, qrot_inv, vadd, vcross, vscale, vsub
from pf_gym.envs.loop import predict_rows
from pf_gym.model.dynamics import NX, THETA, THETA_DOT, state_parts
from pf_gym.model.errors import lambda_log, ref_parts
from pf_gym.model.references.table import NCH, eval_consistent


@nb.njit(**NJIT_NORC)
def local_law_body(x, r, c, uext, out):
    """The reference-frame law (module docstring) for one state row; writes ``[f, τ, θ̈]`` to ``out``.

    ``r`` is the knot-consistent table evaluation at the row's θ, ``c`` a
    :data:`~baselines.base.LAW_PARAMS` record.
    """
    p, v, q, wb, _, thd = state_parts(x)
    pd, dpd, ddpd, qd, wd, dwd = ref_parts(r)
    u_th = theta_law(x, r, c.law, c.k_theta, uext)
    kp = c.kp
    kv = c.kv
    ww = qrot(q, wb)
    rel = vsub(p, pd)
    pl = qrot_inv(qd, rel)  # translation of q̂_l
    _, lr = lambda_log(qmul(qconj(qd), q), c.lambda_switch)  # ½ φ_l n_l of λ q_l
    wr = qrot_inv(qd, ww)
    tda, tdb = qrot_inv(qd, wd), qrot_inv(qd, dpd)  # ω̂_d^r
    dta, dtb = qrot_inv(qd, dwd), qrot_inv(qd, vadd(ddpd, vcross(dpd, wd)))  # ω̂_d^r′
    wla = vsub(wr, vscale(thd, tda))  # ω̂_l
    wlb = vsub(vadd(qrot_inv(qd, v), vcross(pl, wr)), vscale(thd, tdb))
    ca, cb = dv_cross(tda, tdb, wla, wlb)
    th2 = thd * thd

    def za(k):
        return u_th * tda[k] + thd * ca[k] + th2 * dta[k] - 2.0 * kp[1 + k] * lr[k] - kv[1 + k] * wla[k]

    def zb(k):
        return u_th * tdb[k] + thd * cb[k] + th2 * dtb[k] - 2.0 * kp[5 + k] * 0.5 * pl[k] - kv[5 + k] * wlb[k]

    alpha = qrot(qd, (za(0), za(1), za(2)))  # ω̇_w
    acc = vsub(vsub(qrot(qd, (zb(0), zb(1), zb(2))), vcross(v, ww)), vcross(rel, alpha))
    tau = vadd(matvec(c.J, qrot_inv(q, alpha)), vcross(wb, matvec(c.J, wb)))
    g = (c.gravity[0], c.gravity[1], c.gravity[2])
    write_action(out, vscale(c.mass, vsub(acc, g)), tau, u_th)  # p̈ = f/m + g: cancel the known gravity


@nb.njit(**NJIT_NORC)
def local_law_row(x, r, c, uext, out, data, seen, r2, xm):
    """The row law (:mod:`pf_gym.envs.loop`) of this controller: the law, then the optional lookahead (``seen`` unused)."""
    local_law_body(x, r, c, uext, out)
    if c.lookahead_dt > 0.0:
        predict_half_step(x, out, c, c.lookahead_dt, xm)
        if c.law[LAW_MODE] == MODE_CLOCK:
            xm[THETA_DOT] = x[THETA_DOT]
        eval_consistent(data, c.theta0, c.h, xm[THETA], r2)
        local_law_body(xm, r2, c, uext, out)


@nb.njit(**NJIT)
def local_law_batch(x, uext, out, data, prm):
    """:func:`local_law_body` over the rows of ``x`` (N, ≥15), optionally with the lookahead.

    The same loop as :func:`baselines.pose_following.dq_law_batch`; returns the
    index of the first row with a non-finite state (nothing computed), or −1.
    """
    return _local_rows(x, uext, out, data, prm, np.empty(NCH), np.empty(NCH), np.empty(NX))


@nb.njit(**NJIT_NORC)
def _local_rows(x, uext, out, data, prm, r, r2, xm):
    return predict_rows(local_law_row, x, uext, out, data, prm, r, r2, xm)


class PoseFollowingLocal(PoseFollowing):
    """Pose-following on the reference-frame error ``q̂_d* ∘ q̂`` (module docstring): frame-invariant.

    Parameters are those of :class:`~baselines.pose_following.PoseFollowing`
    (``kp``, ``kv``, ``k_theta``, ``profile``, ``theta_law``, ``lambda_switch``,
    ``lookahead``); the gains act along the path axes ``e1, e2, e3``.
    """

    def _kernel_call(self, x, uext, out):
        return self._compiled(local_law_batch, x, uext, out, self.plant.table.data, self._prm)

    def __repr__(self):
        return f"PoseFollowingLocal(profile={self.profile!r}, lambda_switch={self.lambda_switch}, lookahead={self.lookahead})"
