"""The compiled step of the pose-following task, for one body or a batch.

One call advances ``N`` bodies by one control period: clip the action, add the
disturbance wrench, integrate (:func:`pf_gym.dynamics.rk4_body`), detect
divergence, then compute the observation, the ``info`` scalars and the reward.
The single env is a batch of one; the vector env calls the same routine.

Pulse layout (rows of ``pulses``, shape ``(N, K, PULSE_WIDTH)``)::

    0  window kind: 0 always on, 1 θ window lo < θ < hi, 2 time window lo ≤ t < hi
    1  lo     2  hi
    3:6  force vector     6  force frame  (0 world, 1 body, 2 path)
    7:10 torque vector   10  torque frame (0 world, 1 body, 2 path)
    11 enabled (0 = padding row)

A pulse is evaluated at the start of each control period from the state then,
and held over the period like the action. "path" is the reference's frame
``(e1, e2, e3)`` at the current θ.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._numba import NJIT, qmul, qrot, qrot_inv, vadd, vnorm, vsub
from ..dynamics import NU, NX, rk4_body
from ..errors import body_error, error_scalars
from ..references.table import NCH, eval_into

PULSE_WIDTH = 12
OBS_DIM = NX + 16
#: aux columns (the numeric part of ``info``)
AUX_FIELDS = (
    "t",
    "theta",
    "theta_dot",
    "position_error",
    "attitude_error",
    "attitude_distance",
    "transverse_distance",
    "int_position_error",
    "int_attitude_error",
    "dist_fx",
    "dist_fy",
    "dist_fz",
    "dist_tx",
    "dist_ty",
    "dist_tz",
    "action_clipped",
    "failure",
    "terminated",
)
A_T, A_TH, A_THD, A_PE, A_AE, A_AD, A_DT, A_IPE, A_IAE, A_DIST, A_CLIP, A_FAIL, A_TERM = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 15, 16, 17
NAUX = len(AUX_FIELDS)
#: configuration vector ``cfg`` layout
CFG_FIELDS = (
    "dt",
    "substeps",
    "theta_tolerance",
    "max_position_error",
    "max_speed",
    "max_angular_speed",
    "w_progress",
    "w_position",
    "w_attitude",
    "w_effort",
    "progress_scale",
    "position_scale",
    "effort_scale",
)
NCFG = len(CFG_FIELDS)
#: optional tail of ``cfg``: observation bounds ``low`` (OBS_DIM) then ``high`` (OBS_DIM);
#: when present, every observation row is clipped to them
CFG_OBS_LO = NCFG
CFG_OBS_HI = NCFG + OBS_DIM
FAILURES = ("", "non-finite state", "position error bound exceeded", "speed bound exceeded", "angular speed bound exceeded")


@nb.njit(inline="always")
def _to_world(frame, vec, q, qd):
    if frame == 1:
        return qrot(q, vec)
    if frame == 2:
        return qrot(qd, vec)
    return vec


@nb.njit(**NJIT)
def observe_row(x, t, r, obs, aux, obs_noise):
    """Fill one observation row and the error columns of ``aux`` from state ``x``.

    ``obs_noise`` (12,) perturbs the *observed* state (p, ṗ, attitude as a small
    rotation vector applied on the left, ω); the true state is untouched.
    """
    xo = obs[:NX]
    for k in range(NX):
        xo[k] = x[k]
    for k in range(3):
        xo[k] += obs_noise[k]
        xo[3 + k] += obs_noise[3 + k]
        xo[10 + k] += obs_noise[9 + k]
    noisy = False
    for k in range(12):
        noisy = noisy or obs_noise[k] != 0.0
    a = 0.5 * math.sqrt(obs_noise[6] ** 2 + obs_noise[7] ** 2 + obs_noise[8] ** 2)
    if a > 0.0:
        s = math.sin(a) / (2.0 * a)
        dq = (math.cos(a), s * obs_noise[6], s * obs_noise[7], s * obs_noise[8])
        qn = qmul(dq, (xo[6], xo[7], xo[8], xo[9]))
        for k in range(4):
            xo[6 + k] = qn[k]
    er, ed, wea, web, _, _ = body_error(xo, r)
    for k in range(4):
        obs[NX + k] = er[k]
        obs[NX + 4 + k] = ed[k]
    obs[NX + 8] = 0.0
    obs[NX + 12] = 0.0
    for k in range(3):
        obs[NX + 9 + k] = wea[k]
        obs[NX + 13 + k] = web[k]
    # errors of the TRUE state for info / metrics (the observed ones when there is no noise)
    if noisy:
        er, ed, _, _, _, _ = body_error(x, r)
    pe, ang, adist = error_scalars(er, ed)
    aux[A_T] = t
    aux[A_TH] = x[13]
    aux[A_THD] = x[14]
    aux[A_PE] = pe
    aux[A_AE] = ang
    aux[A_AD] = adist
    # transverse distance: components of p − p_d(θ) along e2, e3 (⊥ to the tangent)
    d0 = x[0] - r[0]
    d1 = x[1] - r[1]
    d2 = x[2] - r[2]
    sp = math.sqrt(r[3] ** 2 + r[4] ** 2 + r[5] ** 2)
    along = (d0 * r[3] + d1 * r[4] + d2 * r[5]) / sp
    perp2 = d0 * d0 + d1 * d1 + d2 * d2 - along * along
    aux[A_DT] = math.sqrt(perp2) if perp2 > 0.0 else 0.0


@nb.njit(**NJIT)
def reset_batch(x, t, tab, th0, h, obs, aux, obs_noise):
    """Observation and ``info`` columns at reset; zeroes the running integrals."""
    r = np.empty(NCH)
    for i in range(x.shape[0]):
        eval_into(tab, th0, h, x[i, 13], r)
        for k in range(NAUX):
            aux[i, k] = 0.0
        observe_row(x[i], t[i], r, obs[i], aux[i], obs_noise[i])


@nb.njit(**NJIT)
def step_batch(x, t, u, ulo, uhi, mass, J, Jinv, timing, pulses, noise, obs_noise, tab, th0, h, thetaf, cfg, obs, aux, reward):
    """Advance every body by one control period (see the module docstring).

    In/out: ``x`` (N,15), ``t`` (N,), ``aux`` (N, NAUX) (running integrals are
    read from it). Out: ``obs`` (N, OBS_DIM), ``reward`` (N,). ``timing`` (N, 2)
    holds ``[T, θ_start]``; ``T > 0`` selects the clock-driven timing law
    ``θ = θ_start + t/T``. If ``cfg`` carries the observation bounds (see
    ``CFG_OBS_LO``), the observation is clipped to them. Returns the index of the first body whose action is
    not finite, or −1.
    """
    n = x.shape[0]
    dt = cfg[0]
    substeps = int(cfg[1])
    clip_obs = cfg.shape[0] >= NCFG + 2 * OBS_DIM
    r = np.empty(NCH)
    xold = np.empty(NX)
    ua = np.empty(NU)
    for i in range(n):
        for k in range(NU):
            if not math.isfinite(u[i, k]):
                return i
    for i in range(n):
        xi = x[i]
        ai = aux[i]
        clipped = 0.0
        for k in range(NU):
            v = u[i, k]
            if v < ulo[k]:
                v = ulo[k]
                clipped = 1.0
            elif v > uhi[k]:
                v = uhi[k]
                clipped = 1.0
            ua[k] = v
        # --- disturbance at the start of the period
        q = (xi[6], xi[7], xi[8], xi[9])
        qd = q
        if pulses.shape[1] > 0:  # q_d(θ) is needed only for path-frame pulses
            eval_into(tab, th0, h, xi[13], r)
            qd = (r[9], r[10], r[11], r[12])
        fw = (noise[i, 0], noise[i, 1], noise[i, 2])
        tb = (noise[i, 3], noise[i, 4], noise[i, 5])
        for k in range(pulses.shape[1]):
            pk = pulses[i, k]
            if pk[11] == 0.0:
                continue
            kind = int(pk[0])
            on = kind == 0
            if kind == 1:
                on = pk[1] < xi[13] < pk[2]
            elif kind == 2:
                on = pk[1] <= t[i] < pk[2]
            if on:
                fw = vadd(fw, _to_world(int(pk[6]), (pk[3], pk[4], pk[5]), q, qd))
                tb = vadd(tb, qrot_inv(q, _to_world(int(pk[10]), (pk[7], pk[8], pk[9]), q, qd)))
        for k in range(3):
            ai[9 + k] = fw[k]
            ai[12 + k] = tb[k]
        f = (ua[0] + fw[0], ua[1] + fw[1], ua[2] + fw[2])
        tau = (ua[3] + tb[0], ua[4] + tb[1], ua[5] + tb[2])
        T = timing[i, 0]
        thdd = 0.0 if T > 0.0 else ua[6]
        for k in range(NX):
            xold[k] = xi[k]
        rk4_body(xi, f, tau, thdd, mass[i], J[i], Jinv[i], dt, substeps)
        t[i] += dt
        if T > 0.0:
            xi[13] = timing[i, 1] + t[i] / T
            xi[14] = 1.0 / T
        # --- divergence checks (state restored if it is not finite)
        fail = 0
        for k in range(NX):
            if not math.isfinite(xi[k]):
                fail = 1
        if fail == 1:
            for k in range(NX):
                xi[k] = xold[k]
        eval_into(tab, th0, h, xi[13], r)
        if fail == 0:
            if vnorm(vsub((xi[0], xi[1], xi[2]), (r[0], r[1], r[2]))) > cfg[3]:
                fail = 2
            elif vnorm((xi[3], xi[4], xi[5])) > cfg[4]:
                fail = 3
            elif vnorm((xi[10], xi[11], xi[12])) > cfg[5]:
                fail = 4
        pe_old = ai[A_PE]
        ad_old = ai[A_AD]
        observe_row(xi, t[i], r, obs[i], ai, obs_noise[i])
        if clip_obs:
            oi = obs[i]
            for k in range(OBS_DIM):
                lo = cfg[CFG_OBS_LO + k]
                hi = cfg[CFG_OBS_HI + k]
                if oi[k] < lo:
                    oi[k] = lo
                elif oi[k] > hi:
                    oi[k] = hi
        ai[A_IPE] += 0.5 * dt * (pe_old + ai[A_PE])
        ai[A_IAE] += 0.5 * dt * (ad_old + ai[A_AD])
        ai[A_CLIP] = clipped
        ai[A_FAIL] = fail
        ai[A_TERM] = 1.0 if (fail > 0 or xi[13] >= thetaf - cfg[2]) else 0.0
        # --- reward: bounded terms (see the env docstring)
        prog = (xi[13] - xold[13]) / (cfg[10] * dt)
        prog = min(1.0, max(-1.0, prog))
        pos = min(1.0, ai[A_PE] / cfg[11])
        att = ai[A_AE] / math.pi
        eff2 = (ua[0] ** 2 + ua[1] ** 2 + ua[2] ** 2 + ua[3] ** 2 + ua[4] ** 2 + ua[5] ** 2) / (cfg[12] * cfg[12])
        eff = min(1.0, eff2)
        reward[i] = cfg[6] * prog - cfg[7] * pos - cfg[8] * att - cfg[9] * eff
    return -1
