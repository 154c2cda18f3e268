"""The compiled step of the pose-following task, for one body or a batch.

One call advances ``N`` bodies by one control period: take the wrench chosen
``action_delay`` periods earlier (a ring buffer per body), clip it to the box
and the norm limits, add gravity ``m g`` and the disturbance wrench, integrate
(:func:`pf_gym.model.dynamics.rk4_body`), detect divergence, leaving the tube
and finishing off the path, then compute the observation, the ``info``
scalars and the reward. The layouts (``OBS_*``, ``A_*``, ``FAIL_*``,
:data:`STEP_CONFIG`, :class:`Bodies`) live in :mod:`pf_gym.envs.layout` and
are re-exported here.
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
and the random wind (rows of ``wind``, layout ``WIND_*`` of
:mod:`pf_gym.model.random_specs`) are evaluated at the start of each control
period from the state and clock then, and held over the period like the
action; "path" is the reference's frame ``(e1, e2, e3)`` at the current θ.

Contour error (with a tube or an arrival radius): the distance from ``p`` to the table's path,
:func:`pf_gym.model.references.closest.closest_point_wrapped` searched within
``θ* ± tube_half_window`` of the previous closest parameter ``θ*`` (at reset:
within :data:`TUBE_RESET_WINDOW` of the domain around θ), so the closest point
is followed continuously along the path and a far part of a self-approaching
path is never mistaken for the near one. On a closed path the window crosses
the seam ``θf ≡ θ0`` and ``θ*`` is unwrapped (it counts laps; a body just
behind the start has ``θ* < θ0``), so the distance is the true one there too.
With an ``arrival_radius`` ``r``, ``θ*`` is followed only from the period the
body first comes within ``r`` of the path near its own θ (a window of
:data:`TUBE_RESET_WINDOW` around θ), taken on the lap of the start θ; before
that (a start far off the path, whose closest point is ambiguous on a path
that approaches itself) ``θ*`` is undefined (NaN) and the contour error is the
distance to the whole path (:data:`TUBE_GLOBAL_COARSE` samples, then Newton).
With an arrival radius and no tube, nothing needs that distance: the body comes on
the path when ``‖p − p_d(θ)‖ ≤ r`` (no search before it; contour error and ``θ*``
NaN until then), so the default ``arrival_radius`` costs a racing or far-off body nothing.
Without an arrival radius, ``θ*`` is followed from reset.

Arrival (with ``arrival_radius = r``): reaching ``θ ≥ θf − theta_tolerance`` is a
failure ("finished off the path") when ``‖p − p_d(θ)‖ > r``, or when the body's
own closest point has not come to the end: ``s(θ) − s(θ*) > 2 r`` in arc
length (``s`` of the unwrapped θ* counts the laps). The second condition matters on a closed path, where ``p_d(θf) =
p_d(θ0)``: a body that stayed at its start while θ raced to θf would otherwise
be within ``r`` of ``p_d(θf)``. On a closed path θ*'s lap is re-taken from θ
whenever the body is within ``r`` of ``p_d(θ)`` with θ in the middle half of the
domain and θ* equal to θ up to whole laps (:func:`_same_lap`): a start far off
the path, whose closest point first swings backwards across the seam, is not
counted a lap behind, while a body parked at its start never meets that condition. A body that arrives honestly has ``θ*`` near
the end: its closest point lies within ``2 r`` of ``p_d(θf)`` (it is within
``r`` of it, so the path is too), which on a smooth path is ``2 r`` of arc
length up to the arc/chord ratio.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT, NJIT_NORC, qmul, qrot, qrot_inv, vadd, vnorm, vsub
from pf_gym.envs.layout import (  # noqa: F401 - re-exported: the layouts of the step
    A_AD,
    A_AE,
    A_CLIP,
    A_CONTOUR,
    A_DIST,
    A_DPERP,
    A_FAIL,
    A_IAE,
    A_IPE,
    A_PE,
    A_T,
    A_TERM,
    A_THETA,
    A_THETA_DOT,
    A_THETA_STAR,
    A_U,
    AUX_DIST,
    AUX_FIELDS,
    AUX_U,
    BODY_FIELDS,
    FAIL_ANGULAR_SPEED,
    FAIL_NONE,
    FAIL_NONFINITE,
    FAIL_OFF_PATH,
    FAIL_POSITION,
    FAIL_SPEED,
    FAIL_TUBE,
    FAILURES,
    NAUX,
    NDELAY,
    OBS_DIM,
    OBS_QE,
    OBS_QE_D,
    OBS_QE_SLICE,
    OBS_STATE,
    OBS_WE,
    OBS_WE_A,
    OBS_WE_B,
    OBS_WE_SLICE,
    STEP_CONFIG,
    TIMING_T,
    TIMING_THETA_START,
    Bodies,
    BodyArrays,
    step_config,
)
from pf_gym.model import disturbances as D
from pf_gym.model.dynamics import NU, NX, THETA, THETA_DOT, X_P, X_Q, X_V, X_W, rk4_body
from pf_gym.model.errors import body_error, error_scalars, transverse_sq
from pf_gym.model.random_specs import wind_force
from pf_gym.model.references import table as T
from pf_gym.model.references.closest import closest_point, closest_point_wrapped
from pf_gym.model.references.table import NCH, eval_channel, eval_into

#: the closest-point search at reset: half window as a fraction of the domain, and its coarse samples
TUBE_RESET_WINDOW, TUBE_RESET_COARSE = 0.25, 256
#: coarse samples of the search over the whole path (the distance of a body not yet on the path)
TUBE_GLOBAL_COARSE = 1024
#: the warm-started search of each step: half window as a fraction of the domain, and its coarse samples
TUBE_STEP_WINDOW, TUBE_STEP_COARSE = 0.02, 8


# --- compiled ------------------------------------------------------------------------------------
@nb.njit(inline="always")
def body_arrays(b):
    """The arrays of a :class:`Bodies` as a :data:`BodyArrays` named tuple (no copies)."""
    return BodyArrays(
        b.x,
        b.t,
        b.mass,
        b.J,
        b.Jinv,
        b.timing,
        b.pulses,
        b.wind,
        b.noise,
        b.obs_noise,
        b.delay,
        b.delay_head,
        b.obs,
        b.aux,
        b.reward,
        b.terminated,
        b.truncated,
    )


@nb.njit(**NJIT_NORC)
def observe_row(x, t, r, obs, aux, obs_noise):
    """Fill one observation row and the error columns of ``aux`` from state ``x``; return the observed error.

    ``obs_noise`` (12,) perturbs the *observed* state (p, ṗ, attitude as a small
    rotation vector applied on the left, ω); the true state is untouched. The
    return value is :func:`pf_gym.model.errors.body_error` of the observed state
    (before :func:`clip_obs`), which a fused controller reuses
    (:mod:`pf_gym.envs.loop`). ``r`` needs only the channels ``P, DP, Q, W``.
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
    a = 0.5 * math.sqrt(obs_noise[na] ** 2 + obs_noise[na + 1] ** 2 + obs_noise[na + 2] ** 2) if noisy else 0.0
    if a > 0.0:
        s = math.sin(a) / (2.0 * a)
        dq = (math.cos(a), s * obs_noise[na], s * obs_noise[na + 1], s * obs_noise[na + 2])
        qn = qmul(dq, (xo[X_Q], xo[X_Q + 1], xo[X_Q + 2], xo[X_Q + 3]))
        for k in range(4):
            xo[X_Q + k] = qn[k]
    seen = body_error(xo, r)
    er, ed, wea, web, _, _ = seen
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
    return seen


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
        clip_obs(b.obs[i], c)
        if c.follow_closest:
            xi = b.x[i]
            p = (xi[X_P], xi[X_P + 1], xi[X_P + 2])
            cart = vnorm(vsub(p, (r[T.P], r[T.P + 1], r[T.P + 2])))
            ts, d = _closest(data, c, p, xi[THETA], np.nan, b.timing[i, TIMING_THETA_START], cart)
            b.aux[i, A_THETA_STAR] = ts
            b.aux[i, A_CONTOUR] = d


@nb.njit(**NJIT_NORC)
def _closest(data, c, p, theta, theta_star, theta_start, cart):
    """``(θ*, contour error)`` of a body (module docstring, "Contour error"); ``theta_star`` NaN: not yet on the path.

    ``cart`` is ``‖p − p_d(θ)‖``. Without a tube nothing needs the distance of a body not yet on the
    path: it comes on it when ``cart ≤ r`` (no search before that) and the result is then ``(NaN, NaN)``.
    """
    if theta_star == theta_star:  # on the path: follow θ* from the last period
        return closest_point_wrapped(data, c.theta0, c.h, c.thetaf, p, theta_star, c.tube_half_window, c.tube_coarse, c.closed)
    no_tube = c.tube_radius == math.inf
    if no_tube and not cart <= c.contact_radius:
        return np.nan, np.nan
    span = c.thetaf - c.theta0
    th = min(max(theta, c.theta0), c.thetaf)
    tw, dw = closest_point_wrapped(data, c.theta0, c.h, c.thetaf, p, th, TUBE_RESET_WINDOW * span, TUBE_RESET_COARSE, c.closed)
    if dw <= c.contact_radius or no_tube:  # on the path near θ: θ* from here on, on the lap of the start
        if c.closed:
            tw -= span * math.floor((tw - theta_start) / span + 0.5)
        return tw, dw
    _, dg = closest_point(data, c.theta0, c.h, c.thetaf, p, 0.5 * (c.theta0 + c.thetaf), 0.5 * span, TUBE_GLOBAL_COARSE)
    return np.nan, min(dw, dg)


@nb.njit(**NJIT_NORC)
def _same_lap(theta_star, theta, c):
    """``θ*`` on the lap of ``θ`` when the body is on the path at ``θ`` away from the seam (module docstring, "Arrival").

    Called with the body within the contact radius of ``p_d(θ)``. While ``θ`` is in the middle half of the domain
    and ``θ*`` agrees with it up to whole laps (within :data:`TUBE_RESET_WINDOW` of the domain), ``θ*`` takes
    ``θ``'s lap: a start far off a closed path whose closest point first went backwards across the seam would
    otherwise be counted a lap behind. Near the seam it is left alone, so a body parked at the start while θ
    races to ``θf ≡ θ0`` keeps the lap of its start.
    """
    span = c.thetaf - c.theta0
    u = (theta - c.theta0) / span
    if not 0.25 <= u <= 0.75:
        return theta_star
    k = math.floor((theta_star - theta) / span + 0.5)
    if k != 0 and abs(theta_star - theta - k * span) <= TUBE_RESET_WINDOW * span:
        return theta_star - k * span
    return theta_star


@nb.njit(**NJIT_NORC)
def clip_obs(o, c):
    """Clip ``o`` to ``[obs_low, obs_high]``; ``±inf`` go to the nearer bound and a NaN entry to ``obs_high``.

    (A NaN compares false with both bounds; it arises only from ``inf − inf`` in the
    errors of a diverging state, which saturates, so it saturates too.) Returns
    whether an entry of the state part ``o[:NX]`` was changed.
    """
    lo = c.obs_low
    hi = c.obs_high
    moved = False
    for k in range(OBS_DIM):
        v = o[k]
        if v < lo[k]:
            o[k] = lo[k]
            moved = moved or k < NX
        elif not v <= hi[k]:
            o[k] = hi[k]
            moved = moved or k < NX
    return moved


@nb.njit(**NJIT_NORC)
def step_row(b, i, u, data, c, r, xold, ua):
    """Advance body ``i`` of ``b`` by one control period under the action row ``u[i]`` (see :func:`step_batch`).

    ``r`` (NCH,), ``xold`` (NX,), ``ua`` (NU,) are scratch arrays. The reference
    is evaluated once after the period, into ``r``
    (:func:`~pf_gym.model.references.table.eval_into`; a controller that runs in
    the same loop completes it with
    :func:`~pf_gym.model.references.table.consistent_rates`). A compiled
    function of its own, not inlined, so that the env's step and every fused
    controller's step share one compiled copy. Returns
    ``(moved, error)``: whether clipping changed the observed state and the
    observed error (:func:`observe_row`).
    """
    th0 = c.theta0
    h = c.h
    x = b.x
    aux = b.aux
    xi = x[i]
    ai = aux[i]
    ti = b.t[i]
    clipped = applied_wrench(
        b.delay, b.delay_head, i, u, ua, c.action_low, c.action_high, c.force_norm_limit, c.torque_norm_limit
    )
    # --- disturbance at the start of the period
    q = (xi[X_Q], xi[X_Q + 1], xi[X_Q + 2], xi[X_Q + 3])
    qd = q
    pulses = b.pulses
    npulse = pulses.shape[1]
    if npulse > 0:  # q_d(θ) is needed only for path-frame pulses
        eval_into(data, th0, h, xi[THETA], r)
        qd = (r[T.Q], r[T.Q + 1], r[T.Q + 2], r[T.Q + 3])
    noise = b.noise
    fw = (noise[i, 0], noise[i, 1], noise[i, 2])
    tb = (noise[i, 3], noise[i, 4], noise[i, 5])
    for k in range(npulse):
        pk = pulses[i, k]
        if D.pulse_on(pk, xi[THETA], ti):
            fp = D.PULSE_FORCE
            tp = D.PULSE_TORQUE
            fw = vadd(fw, to_world(int(pk[D.PULSE_FORCE_FRAME]), (pk[fp], pk[fp + 1], pk[fp + 2]), q, qd))
            tw = to_world(int(pk[D.PULSE_TORQUE_FRAME]), (pk[tp], pk[tp + 1], pk[tp + 2]), q, qd)
            tb = vadd(tb, qrot_inv(q, tw))
    if b.wind.shape[1] > 0:
        fw = vadd(fw, wind_force(b.wind[i], ti))
    for k in range(3):
        ai[A_DIST + k] = fw[k]
        ai[A_DIST + 3 + k] = tb[k]
    f = (ua[0] + fw[0], ua[1] + fw[1], ua[2] + fw[2])
    mi = b.mass[i]
    if c.has_gravity:  # m p̈ = f + m g + f_dist, with the episode's (true) mass
        g = c.gravity
        f = (f[0] + mi * g[0], f[1] + mi * g[1], f[2] + mi * g[2])
    tau = (ua[3] + tb[0], ua[4] + tb[1], ua[5] + tb[2])
    T_law = b.timing[i, TIMING_T]
    thdd = 0.0 if T_law > 0.0 else ua[6]
    for k in range(NX):
        xold[k] = xi[k]
    dt = c.dt
    rk4_body(xi, f, tau, thdd, mi, b.J[i], b.Jinv[i], dt, c.substeps)
    t_new = ti + dt
    b.t[i] = t_new
    if T_law > 0.0:
        xi[THETA] = b.timing[i, TIMING_THETA_START] + t_new / T_law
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
    pw = (xi[X_P], xi[X_P + 1], xi[X_P + 2])
    cart = vnorm(vsub(pw, (r[T.P], r[T.P + 1], r[T.P + 2])))
    if fail == FAIL_NONE:
        if cart > c.max_position_error:
            fail = FAIL_POSITION
        elif vnorm((xi[X_V], xi[X_V + 1], xi[X_V + 2])) > c.max_speed:
            fail = FAIL_SPEED
        elif vnorm((xi[X_W], xi[X_W + 1], xi[X_W + 2])) > c.max_angular_speed:
            fail = FAIL_ANGULAR_SPEED
    if c.follow_closest:
        ts, dcont = _closest(data, c, pw, xi[THETA], ai[A_THETA_STAR], b.timing[i, TIMING_THETA_START], cart)
        if c.closed and ts == ts and cart <= c.contact_radius:
            ts = _same_lap(ts, xi[THETA], c)
        ai[A_THETA_STAR] = ts
        ai[A_CONTOUR] = dcont
        if fail == FAIL_NONE and dcont > c.tube_radius:
            fail = FAIL_TUBE
    at_end = xi[THETA] >= c.thetaf - c.theta_tolerance
    arrival = c.arrival_radius
    if at_end and fail == FAIL_NONE and arrival < math.inf:
        if cart > arrival:
            fail = FAIL_OFF_PATH
        else:  # the body's own closest point must have come to the end (module docstring)
            ts = ai[A_THETA_STAR]
            if ts != ts:  # never on the path (cannot be: within r of p_d(θ) is on it)
                fail = FAIL_OFF_PATH
            else:
                span = c.thetaf - th0
                laps = math.floor((ts - th0) / span) if c.closed else 0.0
                s_star = eval_channel(data, th0, h, ts - laps * span, T.S) + laps * data[data.shape[0] - 1, T.S]
                if r[T.S] - s_star > 2.0 * arrival:
                    fail = FAIL_OFF_PATH
    pe_old = ai[A_PE]
    ad_old = ai[A_AD]
    oi = b.obs[i]
    seen = observe_row(xi, t_new, r, oi, ai, b.obs_noise[i])
    moved = clip_obs(oi, c)
    ai[A_IPE] += 0.5 * dt * (pe_old + ai[A_PE])
    ai[A_IAE] += 0.5 * dt * (ad_old + ai[A_AD])
    ai[A_CLIP] = clipped
    ai[A_FAIL] = fail
    for k in range(NU):
        ai[A_U + k] = ua[k]
    if T_law > 0.0:
        ai[A_U + 6] = 0.0
    term = fail > 0 or at_end
    ai[A_TERM] = 1.0 if term else 0.0
    b.terminated[i] = term
    b.truncated[i] = t_new >= c.t_truncate
    # --- reward: bounded terms (see the env docstring)
    prog = (xi[THETA] - xold[THETA]) / (c.progress_scale * dt)
    prog = min(1.0, max(-1.0, prog))
    pos = min(1.0, ai[A_PE] / c.position_scale)
    att = ai[A_AE] / math.pi
    eff2 = (ua[0] ** 2 + ua[1] ** 2 + ua[2] ** 2 + ua[3] ** 2 + ua[4] ** 2 + ua[5] ** 2) / (c.effort_scale * c.effort_scale)
    eff = min(1.0, eff2)
    b.reward[i] = c.w_progress * prog - c.w_position * pos - c.w_attitude * att - c.w_effort * eff
    return moved, seen


@nb.njit(inline="always")
def first_non_finite_action(u, active):
    """The first row of ``u`` (N, 7) with a non-finite entry (among ``active`` rows, if given), or −1."""
    for i in range(u.shape[0]):
        if active is None or active[i]:
            for k in range(NU):
                if not math.isfinite(u[i, k]):
                    return i
    return -1


@nb.njit(**NJIT)
def step_batch(b, u, data, cfg):
    """Advance every body of ``b`` (:class:`Bodies`) by one control period (see the module docstring).

    ``u`` (N, 7) are the actions, ``data`` the reference table, ``cfg`` a
    :data:`STEP_CONFIG` record. ``terminated`` is θ ≥ θf − theta_tolerance or a
    failure (divergence, leaving the tube, or reaching θf farther than
    ``arrival_radius`` from p_d(θ)); ``truncated`` is ``t ≥ t_truncate``.
    Returns the index of the first body whose action is not finite (nothing is
    stepped then), or −1. One body's period is :func:`step_row`.
    """
    return _step_rows(body_arrays(b), u, data, cfg, np.empty(NCH), np.empty(NX), np.empty(NU))


@nb.njit(**NJIT_NORC)
def _step_rows(b, u, data, cfg, r, xold, ua):
    c = cfg[0]
    bad = first_non_finite_action(u, None)
    if bad >= 0:
        return bad
    for i in range(b.x.shape[0]):
        step_row(b, i, u, data, c, r, xold, ua)
    return -1


# ----------------------------------------------------------------------------------------------------
# The inputs the plant applies in a period: the delayed, clipped wrench and the frames of disturbance vectors.
#
# Compiled helpers of :func:`pf_gym.envs.kernel.step_row` (``to_world`` is compiled once and called, the others are inlined into it).


@nb.njit(**NJIT_NORC)
def to_world(frame, vec, q, qd):
    """``vec`` given in ``frame`` (``FRAME_*`` of :mod:`pf_gym.model.disturbances`) in the world frame.

    ``q`` is the body's attitude, ``qd`` the path frame's (both body/path → world).
    """
    if frame == D.FRAME_BODY:
        return qrot(q, vec)
    if frame == D.FRAME_PATH:
        return qrot(qd, vec)
    return vec


@nb.njit(inline="always")
def scale_to_norm(ua, j, lim):
    """Scale ``ua[j:j+3]`` down to norm ``lim`` if it is longer; whether it was."""
    nrm = math.sqrt(ua[j] ** 2 + ua[j + 1] ** 2 + ua[j + 2] ** 2)
    if nrm <= lim:
        return False
    s = lim / nrm
    for k in range(3):
        ua[j + k] *= s
    return True


@nb.njit(inline="always")
def applied_wrench(delay, head, i, u, ua, lo, hi, flim, tlim):
    """Write the wrench the plant applies this period to ``ua[:6]`` (delayed, then clipped); return the clip flag.

    With ``action_delay = k > 0`` the body's ring buffer ``b.delay[i]`` holds the
    last ``k`` chosen wrenches, ``b.delay_head[i]`` the oldest: it is applied and
    replaced by the new one. Then the box ``|u_j| ≤ high_j`` and the norm limits
    ``‖f‖ ≤ F``, ``‖τ‖ ≤ T`` (scaling the vector, so its direction is kept and the
    box still holds).
    """
    kd = delay.shape[1]
    if kd > 0:
        hd = head[i]
        for k in range(NDELAY):
            ua[k] = delay[i, hd, k]
            delay[i, hd, k] = u[i, k]
        head[i] = hd + 1 if hd + 1 < kd else 0
    else:
        for k in range(NDELAY):
            ua[k] = u[i, k]
    ua[NDELAY] = u[i, NDELAY]
    clipped = 0.0
    for k in range(NU):
        v = ua[k]
        if v < lo[k]:
            ua[k] = lo[k]
            clipped = 1.0
        elif v > hi[k]:
            ua[k] = hi[k]
            clipped = 1.0
    if flim < math.inf and scale_to_norm(ua, 0, flim):
        clipped = 1.0
    if tlim < math.inf and scale_to_norm(ua, 3, tlim):
        clipped = 1.0
    return clipped
