"""The compiled step of the pose-following task, for one body or a batch, and its layouts.

One call advances ``N`` bodies by one control period: clip the action, add the
disturbance wrench, integrate (:func:`pf_gym.model.dynamics.rk4_body`), detect
divergence, then compute the observation, the ``info`` scalars and the reward.
The single env is a batch of one; the vector env and the harness call the same
routine on the same arrays (:class:`pf_gym.envs.simulator.Batch`).

The kernel takes named structures, not bare positions:

* :class:`Bodies` -- the per-body arrays (state, clock, the episode's mass and
  inertia, timing law, pulse rows, noise draws, and the outputs ``obs``, ``aux``,
  ``reward``), a numba structure whose fields are the arrays themselves;
* the step configuration, a record of :data:`STEP_CONFIG` (control period,
  divergence limits, reward weights, action and observation bounds, the table's
  grid), built by :func:`step_config`;
* the action rows ``u`` ``(N, 7)`` and the reference table's ``data``.

A pulse (rows of ``pulses``, layout ``PULSE_*`` of :mod:`pf_gym.model.disturbances`)
is evaluated at the start of each control period from the state then, and held
over the period like the action; "path" is the reference's frame
``(e1, e2, e3)`` at the current θ.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba.core import types
from numba.experimental import structref

from pf_gym.algebra.compiled import NJIT, qmul, qrot, qrot_inv, vadd, vnorm, vsub
from pf_gym.model import disturbances as D
from pf_gym.model.dynamics import NU, NX, THETA, THETA_DOT, X_P, X_Q, X_V, X_W, rk4_body
from pf_gym.model.errors import body_error, error_scalars, transverse_sq
from pf_gym.model.references import table as T
from pf_gym.model.references.table import NCH, eval_into

# --- observation layout ---------------------------------------------------------------------
OBS_QE = NX  #: q̂_e = q̂ ∘ q̂_d*(θ) (eq. 6): rotation part (4) then dual part (4)
OBS_QE_D = OBS_QE + 4  #: its dual part
OBS_WE = NX + 8  #: ω̂_e (eq. 15b) as a dual vector [0, a | 0, b]: entries OBS_WE and OBS_WE + 4 are 0
OBS_WE_A = OBS_WE + 1  #: first entry of its angular part a (world frame)
OBS_WE_B = OBS_WE + 5  #: first entry of its linear part b
OBS_DIM = NX + 16
OBS_STATE = slice(0, NX)  #: the (observed) state, layout of :mod:`pf_gym.model.dynamics`
OBS_QE_SLICE = slice(OBS_QE, OBS_QE + 8)
OBS_WE_SLICE = slice(OBS_WE, OBS_WE + 8)

# --- aux layout: the numeric part of ``info``, one row per body --------------------------------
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
A_T, A_THETA, A_THETA_DOT, A_PE, A_AE, A_AD, A_DPERP, A_IPE, A_IAE = range(9)
A_DIST = 9  #: applied disturbance wrench [f_world(3), τ_body(3)], 6 entries
A_CLIP, A_FAIL, A_TERM = 15, 16, 17
NAUX = len(AUX_FIELDS)
AUX_DIST = slice(A_DIST, A_DIST + 6)
assert AUX_FIELDS[A_DPERP] == "transverse_distance" and AUX_FIELDS[A_CLIP] == "action_clipped" and NAUX == A_TERM + 1

#: ``aux[A_FAIL]`` codes and their names (``info["failure"]``)
FAIL_NONE, FAIL_NONFINITE, FAIL_POSITION, FAIL_SPEED, FAIL_ANGULAR_SPEED = range(5)
FAILURES = ("", "non-finite state", "position error bound exceeded", "speed bound exceeded", "angular speed bound exceeded")

#: ``timing`` columns: ``T > 0`` selects the clock-driven timing law ``θ = θ_start + t/T``
TIMING_T, TIMING_THETA_START = 0, 1

# --- step configuration ------------------------------------------------------------------------
STEP_CONFIG = np.dtype(
    [
        ("dt", "f8"),
        ("substeps", "i8"),
        ("theta_tolerance", "f8"),
        ("max_position_error", "f8"),
        ("max_speed", "f8"),
        ("max_angular_speed", "f8"),
        ("w_progress", "f8"),
        ("w_position", "f8"),
        ("w_attitude", "f8"),
        ("w_effort", "f8"),
        ("progress_scale", "f8"),
        ("position_scale", "f8"),
        ("effort_scale", "f8"),
        ("action_low", "f8", (NU,)),
        ("action_high", "f8", (NU,)),
        ("obs_low", "f8", (OBS_DIM,)),
        ("obs_high", "f8", (OBS_DIM,)),
        ("theta0", "f8"),
        ("h", "f8"),
        ("thetaf", "f8"),
        ("t_truncate", "f8"),
    ]
)


def step_config(**values) -> np.ndarray:
    """A one-element record array of :data:`STEP_CONFIG`; every field must be given."""
    missing = sorted(set(STEP_CONFIG.names) - set(values))
    unknown = sorted(set(values) - set(STEP_CONFIG.names))
    if missing or unknown:
        raise ValueError(f"step_config: missing fields {missing}, unknown fields {unknown}")
    cfg = np.zeros(1, dtype=STEP_CONFIG)
    for k, v in values.items():
        cfg[0][k] = v
    return cfg


# --- per-body arrays as one named structure ----------------------------------------------------
BODY_FIELDS = (
    "x",
    "t",
    "mass",
    "J",
    "Jinv",
    "timing",
    "pulses",
    "noise",
    "obs_noise",
    "obs",
    "aux",
    "reward",
    "terminated",
    "truncated",
)


@structref.register
class _BodiesType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Bodies(structref.StructRefProxy):
    """The per-body arrays the kernel reads and writes (one row per body; see :data:`BODY_FIELDS`).

    ``x`` (N, 15) state, ``t`` (N,) clock, ``mass`` (N,), ``J`` and ``Jinv``
    (N, 3, 3) of the episode, ``timing`` (N, 2), ``pulses`` (N, K, PULSE_WIDTH),
    ``noise`` (N, 6) and ``obs_noise`` (N, 12) draws of this period, outputs
    ``obs`` (N, OBS_DIM), ``aux`` (N, NAUX), ``reward`` (N,), ``terminated`` and
    ``truncated`` (N,) bool. Fields are the arrays themselves (no copies):
    writing through the kernel writes the caller's arrays.
    """

    def __new__(cls, *arrays):
        if len(arrays) != len(BODY_FIELDS):
            raise TypeError(f"Bodies takes the arrays {BODY_FIELDS}, got {len(arrays)}")
        return structref.StructRefProxy.__new__(cls, *arrays)


structref.define_proxy(Bodies, _BodiesType, list(BODY_FIELDS))


# --- compiled ------------------------------------------------------------------------------------
@nb.njit(inline="always")
def _to_world(frame, vec, q, qd):
    if frame == D.FRAME_BODY:
        return qrot(q, vec)
    if frame == D.FRAME_PATH:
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
        xo[X_P + k] += obs_noise[D.OBS_NOISE_P + k]
        xo[X_V + k] += obs_noise[D.OBS_NOISE_V + k]
        xo[X_W + k] += obs_noise[D.OBS_NOISE_W + k]
    noisy = False
    for k in range(D.OBS_NOISE_WIDTH):
        noisy = noisy or obs_noise[k] != 0.0
    na = D.OBS_NOISE_ATT
    a = 0.5 * math.sqrt(obs_noise[na] ** 2 + obs_noise[na + 1] ** 2 + obs_noise[na + 2] ** 2)
    if a > 0.0:
        s = math.sin(a) / (2.0 * a)
        dq = (math.cos(a), s * obs_noise[na], s * obs_noise[na + 1], s * obs_noise[na + 2])
        qn = qmul(dq, (xo[X_Q], xo[X_Q + 1], xo[X_Q + 2], xo[X_Q + 3]))
        for k in range(4):
            xo[X_Q + k] = qn[k]
    er, ed, wea, web, _, _ = body_error(xo, r)
    for k in range(4):
        obs[OBS_QE + k] = er[k]
        obs[OBS_QE_D + k] = ed[k]
    obs[OBS_WE] = 0.0
    obs[OBS_WE + 4] = 0.0
    for k in range(3):
        obs[OBS_WE_A + k] = wea[k]
        obs[OBS_WE_B + k] = web[k]
    # errors of the TRUE state for info / metrics (the observed ones when there is no noise)
    if noisy:
        er, ed, _, _, _, _ = body_error(x, r)
    pe, ang, adist = error_scalars(er, ed)
    aux[A_T] = t
    aux[A_THETA] = x[THETA]
    aux[A_THETA_DOT] = x[THETA_DOT]
    aux[A_PE] = pe
    aux[A_AE] = ang
    aux[A_AD] = adist
    aux[A_DPERP] = math.sqrt(transverse_sq((x[X_P], x[X_P + 1], x[X_P + 2]), r))


@nb.njit(**NJIT)
def reset_batch(b, rows, data, cfg):
    """Observation and ``info`` columns of the bodies ``rows`` of ``b`` at reset; zeroes their running integrals."""
    c = cfg[0]
    r = np.empty(NCH)
    for i in rows:
        eval_into(data, c.theta0, c.h, b.x[i, THETA], r)
        for k in range(NAUX):
            b.aux[i, k] = 0.0
        observe_row(b.x[i], b.t[i], r, b.obs[i], b.aux[i], b.obs_noise[i])
        _clip_obs(b.obs[i], c)


@nb.njit(inline="always")
def _clip_obs(o, c):
    lo = c.obs_low
    hi = c.obs_high
    for k in range(OBS_DIM):
        if o[k] < lo[k]:
            o[k] = lo[k]
        elif o[k] > hi[k]:
            o[k] = hi[k]


@nb.njit(**NJIT)
def step_batch(b, u, data, cfg):
    """Advance every body of ``b`` (:class:`Bodies`) by one control period (see the module docstring).

    ``u`` (N, 7) are the actions, ``data`` the reference table, ``cfg`` a
    :data:`STEP_CONFIG` record. ``terminated`` is θ ≥ θf − theta_tolerance or a
    divergence; ``truncated`` is ``t ≥ t_truncate``. Returns the index of the
    first body whose action is not finite (nothing is stepped then), or −1.
    """
    c = cfg[0]
    n = b.x.shape[0]
    dt = c.dt
    substeps = c.substeps
    ulo = c.action_low
    uhi = c.action_high
    th0 = c.theta0
    h = c.h
    r = np.empty(NCH)
    xold = np.empty(NX)
    ua = np.empty(NU)
    for i in range(n):
        for k in range(NU):
            if not math.isfinite(u[i, k]):
                return i
    npulse = b.pulses.shape[1]
    for i in range(n):
        xi = b.x[i]
        ai = b.aux[i]
        ti = b.t[i]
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
        q = (xi[X_Q], xi[X_Q + 1], xi[X_Q + 2], xi[X_Q + 3])
        qd = q
        if npulse > 0:  # q_d(θ) is needed only for path-frame pulses
            eval_into(data, th0, h, xi[THETA], r)
            qd = (r[T.Q], r[T.Q + 1], r[T.Q + 2], r[T.Q + 3])
        ni = b.noise[i]
        fw = (ni[0], ni[1], ni[2])
        tb = (ni[3], ni[4], ni[5])
        for k in range(npulse):
            pk = b.pulses[i, k]
            if D.pulse_on(pk, xi[THETA], ti):
                fp = D.PULSE_FORCE
                tp = D.PULSE_TORQUE
                fw = vadd(fw, _to_world(int(pk[D.PULSE_FORCE_FRAME]), (pk[fp], pk[fp + 1], pk[fp + 2]), q, qd))
                tw = _to_world(int(pk[D.PULSE_TORQUE_FRAME]), (pk[tp], pk[tp + 1], pk[tp + 2]), q, qd)
                tb = vadd(tb, qrot_inv(q, tw))
        for k in range(3):
            ai[A_DIST + k] = fw[k]
            ai[A_DIST + 3 + k] = tb[k]
        f = (ua[0] + fw[0], ua[1] + fw[1], ua[2] + fw[2])
        tau = (ua[3] + tb[0], ua[4] + tb[1], ua[5] + tb[2])
        T_law = b.timing[i, TIMING_T]
        thdd = 0.0 if T_law > 0.0 else ua[6]
        for k in range(NX):
            xold[k] = xi[k]
        rk4_body(xi, f, tau, thdd, b.mass[i], b.J[i], b.Jinv[i], dt, substeps)
        b.t[i] += dt
        if T_law > 0.0:
            xi[THETA] = b.timing[i, TIMING_THETA_START] + b.t[i] / T_law
            xi[THETA_DOT] = 1.0 / T_law
        # --- divergence checks (state restored if it is not finite)
        fail = FAIL_NONE
        for k in range(NX):
            if not math.isfinite(xi[k]):
                fail = FAIL_NONFINITE
        if fail == FAIL_NONFINITE:
            for k in range(NX):
                xi[k] = xold[k]
        eval_into(data, th0, h, xi[THETA], r)
        if fail == FAIL_NONE:
            if vnorm(vsub((xi[X_P], xi[X_P + 1], xi[X_P + 2]), (r[T.P], r[T.P + 1], r[T.P + 2]))) > c.max_position_error:
                fail = FAIL_POSITION
            elif vnorm((xi[X_V], xi[X_V + 1], xi[X_V + 2])) > c.max_speed:
                fail = FAIL_SPEED
            elif vnorm((xi[X_W], xi[X_W + 1], xi[X_W + 2])) > c.max_angular_speed:
                fail = FAIL_ANGULAR_SPEED
        pe_old = ai[A_PE]
        ad_old = ai[A_AD]
        observe_row(xi, b.t[i], r, b.obs[i], ai, b.obs_noise[i])
        _clip_obs(b.obs[i], c)
        ai[A_IPE] += 0.5 * dt * (pe_old + ai[A_PE])
        ai[A_IAE] += 0.5 * dt * (ad_old + ai[A_AD])
        ai[A_CLIP] = clipped
        ai[A_FAIL] = fail
        term = fail > 0 or xi[THETA] >= c.thetaf - c.theta_tolerance
        ai[A_TERM] = 1.0 if term else 0.0
        b.terminated[i] = term
        b.truncated[i] = b.t[i] >= c.t_truncate
        # --- reward: bounded terms (see the env docstring)
        prog = (xi[THETA] - xold[THETA]) / (c.progress_scale * dt)
        prog = min(1.0, max(-1.0, prog))
        pos = min(1.0, ai[A_PE] / c.position_scale)
        att = ai[A_AE] / math.pi
        eff2 = (ua[0] ** 2 + ua[1] ** 2 + ua[2] ** 2 + ua[3] ** 2 + ua[4] ** 2 + ua[5] ** 2) / (c.effort_scale * c.effort_scale)
        eff = min(1.0, eff2)
        b.reward[i] = c.w_progress * prog - c.w_position * pos - c.w_attitude * att - c.w_effort * eff
    return -1
