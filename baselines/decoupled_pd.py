"""Decoupled position / attitude PD: the paper's "straightforward approach" (Section I).

Position (world frame), with ``e_p = p − p_d(θ)`` and ``e_v = ṗ − θ̇ p_d′``::

    f = m (U_θ p_d′ + θ̇² p_d″ − k_pt e_p − k_vt e_v)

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

from pf_gym._numba import NJIT, matvec, qconj, qlog, qmul, qrot, qrot_inv, vadd, vcross, vscale, vsub
from pf_gym.dynamics import state_parts
from pf_gym.errors import ref_parts
from pf_gym.references.table import NCH, eval_consistent

from .base import Controller, dual_gain
from .pose_following import first_non_finite, theta_law


@nb.njit(**NJIT)
def pd_law_batch(x, tab, th0, h, mass, J, kp, kv, ktheta, law, lam_switch, uext, out):
    """The decoupled law (module docstring) over the rows of ``x`` (N, ≥15); −1, or the first non-finite row."""
    bad = first_non_finite(x)
    if bad >= 0:
        return bad
    r = np.empty(NCH)
    for i in range(x.shape[0]):
        xi = x[i]
        eval_consistent(tab, th0, h, xi[13], r)
        p, v, q, wb, _, thd = state_parts(xi)
        pd, dpd, ddpd, qd, wd, dwd = ref_parts(r)
        u_th = theta_law(xi, r, law, ktheta, uext[i])
        ep = vsub(p, pd)
        ev = vsub(v, vscale(thd, dpd))
        acc = vadd(vscale(u_th, dpd), vscale(thd * thd, ddpd))
        for k in range(3):
            out[i, k] = mass * (acc[k] - kp[5 + k] * ep[k] - kv[5 + k] * ev[k])
        qe = qmul(q, qconj(qd))
        if lam_switch and qe[0] < 0.0:
            qe = (-qe[0], -qe[1], -qe[2], -qe[3])
        eR = vscale(2.0, qlog(qe))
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
        out[i, 3], out[i, 4], out[i, 5] = tau
        out[i, 6] = u_th
    return -1


class DecoupledPD(Controller):
    """Separate position and attitude PD loops (module docstring).

    Parameters: ``kp``, ``kv`` as for :class:`~baselines.pose_following.PoseFollowing`
    (rotational and translational gains; default 3); ``k_theta``; ``profile`` or
    ``theta_law`` for θ -- ignored when the env has a ``timing_law``, which then
    drives θ; ``lambda_switch``.
    """

    def __init__(self, env, kp=3.0, kv=3.0, k_theta: float = 1.0, profile="fast", theta_law=None, lambda_switch: bool = True):
        from .base import env_model

        if env_model(env)["timing_law"] is not None:
            profile, theta_law = None, None
        super().__init__(env, profile=profile, k_theta=k_theta, theta_law=theta_law)
        self.kp = dual_gain(kp, "kp")
        self.kv = dual_gain(kv, "kv")
        if not isinstance(lambda_switch, (bool, np.bool_)):
            raise ValueError(f"lambda_switch must be True or False, got {lambda_switch!r}")
        self.lambda_switch = bool(lambda_switch)

    def _kernel_call(self, x, law, uext, out):
        data, th0, h = self._tab
        return pd_law_batch(
            x, data, th0, h, self.model["mass"], self._J, self.kp, self.kv, self.k_theta, law, self.lambda_switch, uext, out
        )

    def __repr__(self):
        return f"DecoupledPD(profile={self.profile!r})"
