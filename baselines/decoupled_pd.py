"""Decoupled position / attitude PD: the paper's "straightforward approach" (Section I).

Position (world frame), with ``e_p = p − p_d(θ)`` and ``e_v = ṗ − θ̇ p_d′``::

    f = m (U_θ p_d′ + θ̇² p_d″ − g − k_pt e_p − k_vt e_v)

(``g`` the plant's gravity, zero by default: with ``m p̈ = f + m g`` the term
``−m g`` is the same feedforward as in the dual-quaternion law's ``−F̂``.)

Attitude, with ``q_e = q ∘ q_d*`` (world), ``λ`` the hemisphere switch,
``e_R = 2 ln(λ q_e)`` (rotation vector), ``X = R(q_e) ω_d`` and
``e_ω = ω_w − θ̇ X``::

    α = U_θ X + θ̇ (ω_w × X) + θ̇² R(q_e) ω_d′ − k_pr e_R − k_vr e_ω
    τ = J Rᵀ α + ω × J ω                                     (body frame)

which gives ``ė_ω = −k_pr e_R − k_vr e_ω`` and ``ë_p = −k_pt e_p − k_vt e_v``:
two independent PD loops with acceleration and gyroscopic feedforward. (The
attitude loop equals the real part of the dual-quaternion law; the position
loop ignores the coupling the dual part carries.) θ is driven by the same laws
as pose-following, or by the env's timing law.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from baselines.base import CompiledController, dual_gain, law_params
from baselines.pose_following import write_action
from baselines.profiles import theta_law
from pf_gym._validate import boolean
from pf_gym.algebra.compiled import NJIT, NJIT_NORC, matvec, qconj, qmul, qrot, qrot_inv, vadd, vcross, vscale, vsub
from pf_gym.envs import plant_of
from pf_gym.envs.loop import predict_rows
from pf_gym.model.dynamics import NX, state_parts
from pf_gym.model.errors import lambda_log, ref_parts
from pf_gym.model.references.table import NCH


@nb.njit(**NJIT_NORC)
def pd_law_row(x, r, c, uext, out, data, seen, r2, xm):
    """The decoupled law (module docstring) for one state row ``x`` and the table evaluation ``r`` at its θ.

    The row law of :mod:`pf_gym.envs.loop` (``data``, ``seen``, ``r2``, ``xm`` unused).
    """
    kp = c.kp
    kv = c.kv
    J = c.J
    p, v, q, wb, _, thd = state_parts(x)
    pd, dpd, ddpd, qd, wd, dwd = ref_parts(r)
    u_th = theta_law(x, r, c.law, c.k_theta, uext)
    ep = vsub(p, pd)
    ev = vsub(v, vscale(thd, dpd))
    acc = vsub(vadd(vscale(u_th, dpd), vscale(thd * thd, ddpd)), (c.gravity[0], c.gravity[1], c.gravity[2]))
    f = (
        c.mass * (acc[0] - kp[5] * ep[0] - kv[5] * ev[0]),
        c.mass * (acc[1] - kp[6] * ep[1] - kv[6] * ev[1]),
        c.mass * (acc[2] - kp[7] * ep[2] - kv[7] * ev[2]),
    )
    qe = qmul(q, qconj(qd))
    _, lr = lambda_log(qe, c.lambda_switch)
    eR = vscale(2.0, lr)
    X = qrot(qe, wd)
    ww = qrot(q, wb)
    ew = vsub(ww, vscale(thd, X))
    ff = vadd(vadd(vscale(u_th, X), vscale(thd, vcross(ww, X))), vscale(thd * thd, qrot(qe, dwd)))
    alpha = (
        ff[0] - kp[1] * eR[0] - kv[1] * ew[0],
        ff[1] - kp[2] * eR[1] - kv[2] * ew[1],
        ff[2] - kp[3] * eR[2] - kv[3] * ew[2],
    )
    tau = vadd(matvec(J, qrot_inv(q, alpha)), vcross(wb, matvec(J, wb)))
    write_action(out, f, tau, u_th)


@nb.njit(**NJIT)
def pd_law_batch(x, uext, out, data, prm):
    """The decoupled law (module docstring) over the rows of ``x`` (N, ≥15); −1, or the first non-finite row.

    ``prm`` is a :data:`~baselines.base.LAW_PARAMS` record (``Jinv`` and ``lookahead_dt`` unused).
    Gravity feedforward: ``−m g`` with the record's (nominal) mass and gravity.
    """
    return _pd_rows(x, uext, out, data, prm, np.empty(NCH), np.empty(NCH), np.empty(NX))


@nb.njit(**NJIT_NORC)
def _pd_rows(x, uext, out, data, prm, r, r2, xm):
    return predict_rows(pd_law_row, x, uext, out, data, prm, r, r2, xm)


class DecoupledPD(CompiledController):
    """Separate position and attitude PD loops (module docstring).

    Parameters: ``kp``, ``kv`` as for :class:`~baselines.pose_following.PoseFollowing`
    (rotational and translational gains; default 3); ``k_theta``; ``profile`` (default: the task's pace,
    :func:`baselines.profiles.task_pace`) or ``theta_law`` for θ -- ignored when the env has a ``timing_law``, which then
    drives θ; ``lambda_switch``.
    """

    #: the search space of a tuner: the gains
    tunable = {"kp": (0.1, 100.0, "log"), "kv": (0.1, 100.0, "log")}

    def __init__(self, env, kp=3.0, kv=3.0, k_theta: float = 1.0, profile=None, theta_law=None, lambda_switch: bool = True):
        if plant_of(env).timing_law is not None:
            profile, theta_law = None, None
        super().__init__(env, profile=profile, k_theta=k_theta, theta_law=theta_law)
        self.kp = dual_gain(kp, "kp")
        self.kv = dual_gain(kv, "kv")
        self.lambda_switch = boolean(lambda_switch, "lambda_switch")
        self._prm = law_params(
            self.plant, kp=self.kp, kv=self.kv, k_theta=self.k_theta, law=self._law, lambda_switch=self.lambda_switch
        )

    def _kernel_call(self, x, uext, out):
        return self._compiled(pd_law_batch, x, uext, out, self.plant.table.data, self._prm)

    def __repr__(self):
        return f"DecoupledPD(profile={self.profile!r})"
