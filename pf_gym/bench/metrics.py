"""Per-episode metrics, accumulated at the full control rate for a batch of bodies.

:class:`Accumulator` is updated once per control period from the batch's
arrays *after* the period (state ``x``, kernel ``aux`` columns, the scalar part
of q̂_e) and the action held during it; one compiled call updates all rows.
Integrals of sampled values use the trapezoid rule; integrals of the action
are exact for the zero-order hold (the action is constant over the period).
The disturbance window is open during a period when a θ- or time-windowed
pulse is on at its start (the kernel's rule, :mod:`pf_gym.envs.kernel`).

Metrics (one dict per episode; :data:`METRICS` lists the keys):

* ``int_position_error`` ∫‖p_e‖dt and ``int_attitude_error``
  ∫min(‖r_e−1‖, ‖r_e+1‖)dt -- the metrics the paper's authors printed;
* ``int_transverse_distance`` ∫d⊥dt (the composite score's deviation term),
  ``max_transverse_distance``, ``rms_transverse_distance`` = (∫d⊥²dt / t)^½,
  and the same restricted to the disturbance window (``*_window``) and to
  after it (``*_after``: from the window's first closing to the end);
* ``completion_time`` (t at which θ reached θf − tol; ``None`` if it did not),
  ``progress`` = (θ_end − θ_start)/(θf − θ_start) (at most 1), ``theta_end``;
* ``int_force`` ∫‖f‖dt, ``int_torque`` ∫‖τ‖dt (applied, i.e. after clipping);
* ``theta_dot_error_rms`` / ``theta_dot_error_final``: θ̇ against the
  controller's profile θ_vd -- θ_vd(θ) for θ-profiles (Theorem 2), θ_vd(d⊥²)
  for δ-profiles (eq. 11); ``None`` without a profile (pose-tracking);
* ``theta_dot_min`` / ``theta_dot_max`` after t = 0 and
  ``theta_dot_min_disturbed`` from the window's opening to the end;
* ``max_position_error_early`` / ``int_position_error_early`` over the first
  ``early_time`` seconds (start-up behaviour, claim 6);
* ``theta_converged`` / ``time_converged``: θ and t at which ‖p_e‖ and the
  attitude angle both last dropped below ``convergence_threshold`` (``None``
  if the episode ends outside);
* ``path_length`` ∫‖ṗ‖dt and ``total_rotation`` ∫‖ω‖dt (size of the motion, claim 4);
* final values ``final_position_error``, ``final_attitude_error`` (rad),
  ``final_qe_scalar`` (scalar part of the rotation of q̂_e, → ±1),
  ``final_theta_dot``, and ``duration``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from baselines.profiles import vd_of_row
from pf_gym.algebra.compiled import NJIT
from pf_gym.envs.kernel import A_AD, A_AE, A_DPERP, A_PE
from pf_gym.model.disturbances import PULSE_KIND, WINDOW_ALWAYS, pulse_on
from pf_gym.model.dynamics import THETA, THETA_DOT, U_F, U_TAU, X_V, X_W

METRICS = (
    "int_position_error",
    "int_attitude_error",
    "int_transverse_distance",
    "max_transverse_distance",
    "rms_transverse_distance",
    "max_transverse_distance_window",
    "rms_transverse_distance_window",
    "max_transverse_distance_after",
    "rms_transverse_distance_after",
    "window_duration",
    "completion_time",
    "progress",
    "theta_end",
    "int_force",
    "int_torque",
    "theta_dot_error_rms",
    "theta_dot_error_final",
    "theta_dot_min",
    "theta_dot_max",
    "theta_dot_min_disturbed",
    "max_position_error",
    "max_position_error_early",
    "int_position_error_early",
    "theta_converged",
    "time_converged",
    "path_length",
    "total_rotation",
    "final_position_error",
    "final_attitude_error",
    "final_qe_scalar",
    "final_theta_dot",
    "duration",
)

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
)
(
    S_T,
    S_THETA,
    S_THETA_DOT,
    S_PE,
    S_AE,
    S_AD,
    S_DPERP,
    S_SPEED,
    S_OMEGA,
    S_TDE,
    S_IPE,
    S_IAE,
    S_IDP,
    S_IDP2,
    S_MAXDP,
    S_IDP2_W,
    S_MAXDP_W,
    S_DUR_W,
    S_IDP2_A,
    S_MAXDP_A,
    S_DUR_A,
    S_PHASE,
    S_IFRC,
    S_ITRQ,
    S_THD_MIN,
    S_THD_MAX,
    S_THD_MIN_D,
    S_MAXPE,
    S_MAXPE_E,
    S_IPE_E,
    S_CONV_TH,
    S_CONV_T,
    S_PLEN,
    S_ROT,
    S_ITDE2,
    S_QE0,
    S_THETA_START,
    S_T_DONE,
) = range(len(_S))
C = {k: i for i, k in enumerate(_S)}
NS = len(_S)
#: ``S_PHASE``: 0 before the disturbance window first opens, 1 while it is open, 2 after it first closed
PHASE_BEFORE, PHASE_WINDOW, PHASE_AFTER = 0.0, 1.0, 2.0
# θ_vd source: 0..1 = the law row of a built-in profile (mode 0 θ, 1 δ), -1 = given array, -2 = none
VD_GIVEN, VD_NONE = -1, -2


@nb.njit(inline="always")
def _vd(law, mode, vd_given, th, dp):
    if mode == VD_GIVEN:
        return vd_given
    return vd_of_row(law, th, dp * dp)


@nb.njit(inline="always")
def _set_now(s, x, a, qe0, law, mode, vd_given):
    s[S_THETA] = x[THETA]
    s[S_THETA_DOT] = x[THETA_DOT]
    s[S_PE] = a[A_PE]
    s[S_AE] = a[A_AE]
    s[S_AD] = a[A_AD]
    s[S_DPERP] = a[A_DPERP]
    s[S_SPEED] = math.sqrt(x[X_V] ** 2 + x[X_V + 1] ** 2 + x[X_V + 2] ** 2)
    s[S_OMEGA] = math.sqrt(x[X_W] ** 2 + x[X_W + 1] ** 2 + x[X_W + 2] ** 2)
    s[S_TDE] = 0.0 if mode == VD_NONE else x[THETA_DOT] - _vd(law, mode, vd_given, x[THETA], a[A_DPERP])
    s[S_QE0] = qe0


@nb.njit(**NJIT)
def acc_begin(S, t, X, AUX, QE0, law, mode, vd_given, thr):
    """Initial values (at reset) of every row."""
    for i in range(S.shape[0]):
        s = S[i]
        for k in range(s.shape[0]):
            s[k] = 0.0
        s[S_T] = t[i]
        _set_now(s, X[i], AUX[i], QE0[i], law, mode, vd_given[i])
        s[S_THETA_START] = s[S_THETA]
        s[S_MAXDP] = s[S_DPERP]
        s[S_MAXDP_W] = -np.inf
        s[S_MAXDP_A] = -np.inf
        s[S_THD_MIN] = np.inf
        s[S_THD_MAX] = -np.inf
        s[S_THD_MIN_D] = np.inf
        s[S_MAXPE] = s[S_PE]
        s[S_MAXPE_E] = s[S_PE]
        on = s[S_PE] < thr and s[S_AE] < thr
        s[S_CONV_TH] = s[S_THETA] if on else np.nan
        s[S_CONV_T] = s[S_T] if on else np.nan
        s[S_T_DONE] = np.nan


@nb.njit(**NJIT)
def acc_update(S, dt, X, AUX, QE0, U, ulo, uhi, pulses, law, mode, vd_given, early_time, thr, theta_goal):
    """One control period of length ``dt`` ended for every row (see the module docstring)."""
    h = 0.5 * dt
    for i in range(S.shape[0]):
        s = S[i]
        # window at the start of the period, from the stored (pre-period) θ and t: the kernel's rule
        win = False
        for k in range(pulses.shape[1]):
            p = pulses[i, k]
            if int(p[PULSE_KIND]) != WINDOW_ALWAYS and pulse_on(p, s[S_THETA], s[S_T]):
                win = True
        fn = 0.0
        tn = 0.0
        for k in range(3):
            f = min(max(U[i, U_F + k], ulo[U_F + k]), uhi[U_F + k])
            tq = min(max(U[i, U_TAU + k], ulo[U_TAU + k]), uhi[U_TAU + k])
            fn += f * f
            tn += tq * tq
        s[S_IFRC] += dt * math.sqrt(fn)
        s[S_ITRQ] += dt * math.sqrt(tn)
        pe0, ad0, d0, sp0, om0, tde0 = s[S_PE], s[S_AD], s[S_DPERP], s[S_SPEED], s[S_OMEGA], s[S_TDE]
        _set_now(s, X[i], AUX[i], QE0[i], law, mode, vd_given[i])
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
        s[S_PLEN] += h * (sp0 + s[S_SPEED])
        s[S_ROT] += h * (om0 + s[S_OMEGA])
        s[S_ITDE2] += h * (tde0 * tde0 + s[S_TDE] * s[S_TDE])
        if s[S_T] <= early_time + 1e-12:
            s[S_IPE_E] += h * (pe0 + s[S_PE])
            s[S_MAXPE_E] = max(s[S_MAXPE_E], s[S_PE])
        s[S_MAXPE] = max(s[S_MAXPE], s[S_PE])
        s[S_THD_MIN] = min(s[S_THD_MIN], s[S_THETA_DOT])
        s[S_THD_MAX] = max(s[S_THD_MAX], s[S_THETA_DOT])
        if s[S_PHASE] != PHASE_BEFORE:
            s[S_THD_MIN_D] = min(s[S_THD_MIN_D], s[S_THETA_DOT])
        if s[S_PE] < thr and s[S_AE] < thr:
            if math.isnan(s[S_CONV_TH]):
                s[S_CONV_TH] = s[S_THETA]
                s[S_CONV_T] = s[S_T]
        else:
            s[S_CONV_TH] = np.nan
            s[S_CONV_T] = np.nan
        if math.isnan(s[S_T_DONE]) and s[S_THETA] >= theta_goal:
            s[S_T_DONE] = s[S_T]
