"""Per-episode metrics, accumulated at the full control rate for a batch of bodies (compiled).

:func:`acc_update` runs once per control period over all rows, from the
batch's arrays *after* the period (state ``x``, kernel ``aux`` columns, the
observation) and the action held during it. Integrals of sampled values use
the trapezoid rule; integrals of the action are exact for the zero-order hold
(the action is constant over the period). The disturbance window is open during
a period when a θ- or time-windowed pulse is on at its start (the kernel's
rule, :func:`pf_gym.model.disturbances.pulse_on`); "disturbed" integrals run
from its first opening to the end.

Errors (every period; the names, units and frame invariance of all metrics are
in :mod:`pf_gym.bench.metric_info`):

* ``cartesian_error`` ‖p − p_d(θ)‖ (table position at θ, clamped to the domain);
* ``attitude_angle`` the rotation angle of q ∘ q_d*(θ) in [0, π] (the kernel's ``A_AE``);
* ``contour_error`` / ``lag_error``: the closest path point near θ
  (:mod:`pf_gym.bench.contour`), ``|s(θ) − s(θ*)|`` for the metrics;
* the paper's ``‖p_e‖`` (translation of q̂_e, eq. 6) and min‖r_e ∓ 1‖ (kernel's ``A_PE``, ``A_AD``);
* ``d⊥``, the transverse distance of eq. (11) (kernel's ``A_DPERP``).

The same call also decides which rows are done this period (terminated,
truncated, or converged under the success criterion), so that the harness
loop makes no other per-period array operation.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from baselines.profiles import vd_of_row
from pf_gym.algebra.compiled import NJIT
from pf_gym.bench.contour import contour_lag
from pf_gym.envs.kernel import A_AD, A_AE, A_CLIP, A_DPERP, A_PE, A_TERM, A_U, OBS_QE, OBS_WE
from pf_gym.model.disturbances import PULSE_KIND, WINDOW_ALWAYS, pulse_on
from pf_gym.model.dynamics import THETA, THETA_DOT, U_F, U_TAU, X_P, X_V, X_W
from pf_gym.model.references.table import NCH, P

#: the four frame-invariant errors, each with the statistics of :data:`E_STATS` (slots ``S_<ERR> + E_*``)
ERRORS = ("cartesian_error", "attitude_angle", "contour_error", "lag_error")
E_NOW, E_INT, E_INT2, E_MAX, E_INTD = range(5)
E_STATS = 5

# --- the accumulator state S (n, NS): one row per episode, one named slot per running quantity ---------
_S = (
    "t",
    "theta",
    "theta_dot",
    "pe",
    "ae",
    "ad",
    "dperp",
    "speed",
    "omega",
    "tde",
    "ipe",
    "iae",
    "idp",
    "idp2",
    "maxdp",
    "idp2_w",
    "maxdp_w",
    "dur_w",
    "idp2_a",
    "maxdp_a",
    "dur_a",
    "phase",
    "ifrc",
    "itrq",
    "thd_min",
    "thd_max",
    "thd_min_d",
    "maxpe",
    "maxpe_e",
    "ipe_e",
    "conv_th",
    "conv_t",
    "plen",
    "rot",
    "itde2",
    "qe0",
    "theta_start",
    "t_done",
    "ipe_d",
    "steps",
    "clipped",
    "theta_star",
    "vd_given",
    "done",
    "conv",
    "active",
) + tuple(f"{e}_{k}" for e in ("ce", "aa", "co", "lag") for k in ("now", "int", "int2", "max", "intd"))
C = {k: i for i, k in enumerate(_S)}
NS = len(_S)
S_T, S_THETA, S_THETA_DOT, S_PE, S_AE, S_AD, S_DPERP, S_SPEED, S_OMEGA, S_TDE = range(10)
S_IPE, S_IAE, S_IDP, S_IDP2, S_MAXDP = C["ipe"], C["iae"], C["idp"], C["idp2"], C["maxdp"]
S_IDP2_W, S_MAXDP_W, S_DUR_W, S_IDP2_A, S_MAXDP_A, S_DUR_A = (
    C[k] for k in ("idp2_w", "maxdp_w", "dur_w", "idp2_a", "maxdp_a", "dur_a")
)
S_PHASE, S_IFRC, S_ITRQ, S_THD_MIN, S_THD_MAX, S_THD_MIN_D = (
    C[k] for k in ("phase", "ifrc", "itrq", "thd_min", "thd_max", "thd_min_d")
)
S_MAXPE, S_MAXPE_E, S_IPE_E, S_CONV_TH, S_CONV_T = (C[k] for k in ("maxpe", "maxpe_e", "ipe_e", "conv_th", "conv_t"))
S_PLEN, S_ROT, S_ITDE2, S_QE0, S_THETA_START, S_T_DONE = (C[k] for k in ("plen", "rot", "itde2", "qe0", "theta_start", "t_done"))
S_IPE_D, S_STEPS, S_CLIPPED, S_THETA_STAR = C["ipe_d"], C["steps"], C["clipped"], C["theta_star"]
#: θ_vd of a profile evaluated in Python (set before each update), and the per-period flags "done" / "converged"
S_VD_GIVEN, S_DONE, S_CONV = C["vd_given"], C["done"], C["conv"]
#: 1 while the episode runs (the harness clears it when the episode ends; finished rows are not updated)
S_ACTIVE = C["active"]
S_CE, S_AA, S_CO, S_LAG = C["ce_now"], C["aa_now"], C["co_now"], C["lag_now"]
assert [S_CE, S_AA, S_CO, S_LAG] == [C["ce_now"] + k * E_STATS for k in range(4)] and S_CE + E_INTD == C["ce_intd"]
#: ``S_PHASE``: 0 before the disturbance window first opens, 1 while it is open, 2 after it first closed
PHASE_BEFORE, PHASE_WINDOW, PHASE_AFTER = 0.0, 1.0, 2.0
# θ_vd source: 0..1 = the law row of a built-in profile (mode 0 θ, 1 δ), -1 = given array, -2 = none
VD_GIVEN, VD_NONE = -1, -2

#: the accumulator's configuration record (:func:`acc_config`)
ACC_CONFIG = np.dtype(
    [
        ("dt", "f8"),
        ("law", "f8", (6,)),
        ("mode", "i8"),
        ("early_time", "f8"),
        ("thr", "f8"),
        ("theta_goal", "f8"),
        ("theta0", "f8"),
        ("h", "f8"),
        ("thetaf", "f8"),
        ("closed", "b1"),
        ("length", "f8"),
        ("window", "f8"),
        ("local", "f8"),
        ("check_every", "i8"),
        ("success", "b1"),
        ("success_tol", "f8", (3,)),
    ]
)


def acc_config(**values) -> np.ndarray:
    """A one-element record of :data:`ACC_CONFIG`; every field must be given."""
    missing = sorted(set(ACC_CONFIG.names) - set(values))
    unknown = sorted(set(values) - set(ACC_CONFIG.names))
    if missing or unknown:
        raise ValueError(f"acc_config: missing fields {missing}, unknown fields {unknown}")
    cfg = np.zeros(1, dtype=ACC_CONFIG)
    for k, v in values.items():
        cfg[0][k] = v
    return cfg


@nb.njit(inline="always")
def _vd(law, mode, vd_given, th, dp):
    if mode == VD_GIVEN:
        return vd_given
    return vd_of_row(law, th, dp * dp)


@nb.njit(inline="always")
def _set_now(s, x, a, obs, c, data, full):
    s[S_THETA] = x[THETA]
    s[S_THETA_DOT] = x[THETA_DOT]
    s[S_PE] = a[A_PE]
    s[S_AE] = a[A_AE]
    s[S_AD] = a[A_AD]
    s[S_DPERP] = a[A_DPERP]
    s[S_SPEED] = math.sqrt(x[X_V] ** 2 + x[X_V + 1] ** 2 + x[X_V + 2] ** 2)
    s[S_OMEGA] = math.sqrt(x[X_W] ** 2 + x[X_W + 1] ** 2 + x[X_W + 2] ** 2)
    s[S_TDE] = 0.0 if c.mode == VD_NONE else x[THETA_DOT] - _vd(c.law, c.mode, s[S_VD_GIVEN], x[THETA], a[A_DPERP])
    s[S_QE0] = obs[OBS_QE]
    p = (x[X_P], x[X_P + 1], x[X_P + 2])
    th = min(max(x[THETA], c.theta0), c.thetaf)
    # p_d(θ): the position channels of the table (cubic Hermite), as the kernel evaluates them
    m = data.shape[0]
    u = min(max((th - c.theta0) / c.h, 0.0), m - 1.0)
    i = min(int(u), m - 2)
    t = u - i
    t2 = t * t
    t3 = t2 * t
    h00, h10, h01, h11 = 2.0 * t3 - 3.0 * t2 + 1.0, (t3 - 2.0 * t2 + t) * c.h, -2.0 * t3 + 3.0 * t2, (t3 - t2) * c.h
    e2 = 0.0
    for k in range(3):
        ch = P + k
        pd = h00 * data[i, ch] + h10 * data[i, NCH + ch] + h01 * data[i + 1, ch] + h11 * data[i + 1, NCH + ch]
        e2 += (p[k] - pd) ** 2
    s[S_CE + E_NOW] = math.sqrt(e2)
    s[S_AA + E_NOW] = a[A_AE]
    ts, d, lag = contour_lag(
        data, c.theta0, c.h, c.thetaf, c.closed, c.length, p, x[THETA], s[S_THETA_STAR], c.window, c.local, full
    )
    s[S_THETA_STAR] = ts
    s[S_CO + E_NOW] = d
    s[S_LAG + E_NOW] = abs(lag)


@nb.njit(**NJIT)
def acc_begin(S, t, X, AUX, OBS, data, cfg):
    """Initial values (at reset) of every row (``S[:, S_VD_GIVEN]`` set by the caller)."""
    c = cfg[0]
    for i in range(S.shape[0]):
        s = S[i]
        vd = s[S_VD_GIVEN]
        for k in range(s.shape[0]):
            s[k] = 0.0
        s[S_VD_GIVEN] = vd
        s[S_ACTIVE] = 1.0
        s[S_T] = t[i]
        s[S_THETA_STAR] = np.nan
        _set_now(s, X[i], AUX[i], OBS[i], c, data, True)
        s[S_THETA_START] = s[S_THETA]
        s[S_MAXDP] = s[S_DPERP]
        s[S_MAXDP_W] = -np.inf
        s[S_MAXDP_A] = -np.inf
        s[S_THD_MIN] = np.inf
        s[S_THD_MAX] = -np.inf
        s[S_THD_MIN_D] = np.inf
        s[S_MAXPE] = s[S_PE]
        s[S_MAXPE_E] = s[S_PE]
        for e in (S_CE, S_AA, S_CO, S_LAG):
            s[e + E_MAX] = s[e + E_NOW]
        on = s[S_PE] < c.thr and s[S_AE] < c.thr
        s[S_CONV_TH] = s[S_THETA] if on else np.nan
        s[S_CONV_T] = s[S_T] if on else np.nan
        s[S_T_DONE] = np.nan


@nb.njit(**NJIT)
def acc_update(S, X, AUX, OBS, pulses, data, cfg, trunc):
    """One control period ended for the active rows (slot ``S_ACTIVE``; module docstring); returns how many are done.

    Slot ``S_DONE`` is set to 1 for the active rows that terminated (the
    kernel's ``A_TERM``), were truncated (``trunc``, the batch's flags) or (with
    the success criterion on) converged, ``S_CONV`` for the
    converged ones (0 otherwise); ``S_VD_GIVEN`` is read as θ_vd when the
    profile is evaluated in Python.
    """
    c = cfg[0]
    dt = c.dt
    h = 0.5 * dt
    thr = c.thr
    n_done = 0
    for i in range(S.shape[0]):
        s = S[i]
        s[S_DONE] = 0.0
        s[S_CONV] = 0.0
        if s[S_ACTIVE] == 0.0:
            continue
        # window at the start of the period, from the stored (pre-period) θ and t: the kernel's rule
        win = False
        for k in range(pulses.shape[1]):
            p = pulses[i, k]
            if int(p[PULSE_KIND]) != WINDOW_ALWAYS and pulse_on(p, s[S_THETA], s[S_T]):
                win = True
        fn = 0.0
        tn = 0.0
        for k in range(3):  # the applied input (after delay and clipping), held over the period
            f = AUX[i, A_U + U_F + k]
            tq = AUX[i, A_U + U_TAU + k]
            fn += f * f
            tn += tq * tq
        s[S_IFRC] += dt * math.sqrt(fn)
        s[S_ITRQ] += dt * math.sqrt(tn)
        s[S_STEPS] += 1.0
        s[S_CLIPPED] += AUX[i, A_CLIP]
        pe0, ad0, d0, sp0, om0, tde0 = s[S_PE], s[S_AD], s[S_DPERP], s[S_SPEED], s[S_OMEGA], s[S_TDE]
        e0 = (s[S_CE], s[S_AA], s[S_CO], s[S_LAG])
        full = c.check_every <= 1 or int(s[S_STEPS]) % c.check_every == 0
        _set_now(s, X[i], AUX[i], OBS[i], c, data, full)
        s[S_T] += dt
        d = s[S_DPERP]
        seg_d2 = h * (d0 * d0 + d * d)
        seg_max = max(d0, d)
        s[S_IPE] += h * (pe0 + s[S_PE])
        s[S_IAE] += h * (ad0 + s[S_AD])
        s[S_IDP] += h * (d0 + d)
        s[S_IDP2] += seg_d2
        s[S_MAXDP] = max(s[S_MAXDP], d)
        if win:
            s[S_PHASE] = PHASE_WINDOW
            s[S_IDP2_W] += seg_d2
            s[S_MAXDP_W] = max(s[S_MAXDP_W], seg_max)
            s[S_DUR_W] += dt
        elif s[S_PHASE] != PHASE_BEFORE:
            s[S_PHASE] = PHASE_AFTER
            s[S_IDP2_A] += seg_d2
            s[S_MAXDP_A] = max(s[S_MAXDP_A], seg_max)
            s[S_DUR_A] += dt
        disturbed = s[S_PHASE] != PHASE_BEFORE
        if disturbed:
            s[S_IPE_D] += h * (pe0 + s[S_PE])
        for k in range(4):
            b = S_CE + k * E_STATS
            e = s[b + E_NOW]
            s[b + E_INT] += h * (e0[k] + e)
            s[b + E_INT2] += h * (e0[k] * e0[k] + e * e)
            s[b + E_MAX] = max(s[b + E_MAX], e)
            if disturbed:
                s[b + E_INTD] += h * (e0[k] + e)
        s[S_PLEN] += h * (sp0 + s[S_SPEED])
        s[S_ROT] += h * (om0 + s[S_OMEGA])
        s[S_ITDE2] += h * (tde0 * tde0 + s[S_TDE] * s[S_TDE])
        if s[S_T] <= c.early_time + 1e-12:
            s[S_IPE_E] += h * (pe0 + s[S_PE])
            s[S_MAXPE_E] = max(s[S_MAXPE_E], s[S_PE])
        s[S_MAXPE] = max(s[S_MAXPE], s[S_PE])
        s[S_THD_MIN] = min(s[S_THD_MIN], s[S_THETA_DOT])
        s[S_THD_MAX] = max(s[S_THD_MAX], s[S_THETA_DOT])
        if disturbed:
            s[S_THD_MIN_D] = min(s[S_THD_MIN_D], s[S_THETA_DOT])
        if s[S_PE] < thr and s[S_AE] < thr:
            if math.isnan(s[S_CONV_TH]):
                s[S_CONV_TH] = s[S_THETA]
                s[S_CONV_T] = s[S_T]
        else:
            s[S_CONV_TH] = np.nan
            s[S_CONV_T] = np.nan
        if math.isnan(s[S_T_DONE]) and s[S_THETA] >= c.theta_goal:
            s[S_T_DONE] = s[S_T]
        # --- done this period: terminated, truncated, or converged (success criterion)
        cv = False
        term = AUX[i, A_TERM] != 0.0
        if c.success and not term:
            tol = c.success_tol
            we = 0.0
            for k in range(8):
                we += OBS[i, OBS_WE + k] ** 2
            cv = s[S_PE] < tol[0] and s[S_AE] < tol[1] and math.sqrt(we) < tol[0]
            if c.mode != VD_NONE:
                cv = cv and abs(s[S_TDE]) < tol[2]
        if cv:
            s[S_CONV] = 1.0
        if term or trunc[i] or cv:
            s[S_DONE] = 1.0
            n_done += 1
    return n_done
