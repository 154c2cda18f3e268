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

from .._numba import NJIT
from ..envs.kernel import A_AD, A_AE, A_DT, A_PE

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

# columns of the accumulator state S (n, NS)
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
C = {k: i for i, k in enumerate(_S)}
NS = len(_S)
# θ_vd source: 0..1 = the law row of a built-in profile (mode 0 θ, 1 δ), -1 = given array, -2 = none
VD_GIVEN, VD_NONE = -1, -2


@nb.njit(inline="always")
def _vd(law, mode, vd_given, th, dp):
    if mode == VD_GIVEN:
        return vd_given
    if mode == 0:
        if int(law[1]) == 0:
            return law[2]
        return law[2] + law[3] * math.sin(law[4] * th + law[5])
    s = (dp * dp - law[2]) / (law[4] - law[2])
    s = min(1.0, max(0.0, s))
    return law[3] + s * (law[5] - law[3])


@nb.njit(inline="always")
def _set_now(s, x, a, qe0, law, mode, vd_given):
    s[1] = x[13]
    s[2] = x[14]
    s[3] = a[A_PE]
    s[4] = a[A_AE]
    s[5] = a[A_AD]
    s[6] = a[A_DT]
    s[7] = math.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2)
    s[8] = math.sqrt(x[10] ** 2 + x[11] ** 2 + x[12] ** 2)
    s[9] = 0.0 if mode == VD_NONE else x[14] - _vd(law, mode, vd_given, x[13], a[A_DT])
    s[35] = qe0


@nb.njit(**NJIT)
def acc_begin(S, t, X, AUX, QE0, law, mode, vd_given, thr):
    """Initial values (at reset) of every row."""
    for i in range(S.shape[0]):
        s = S[i]
        for k in range(s.shape[0]):
            s[k] = 0.0
        s[0] = t[i]
        _set_now(s, X[i], AUX[i], QE0[i], law, mode, vd_given[i])
        s[36] = s[1]
        s[14] = s[6]
        s[16] = -np.inf
        s[19] = -np.inf
        s[24] = np.inf
        s[25] = -np.inf
        s[26] = np.inf
        s[27] = s[3]
        s[28] = s[3]
        s[30] = s[1] if (s[3] < thr and s[4] < thr) else np.nan
        s[31] = s[0] if (s[3] < thr and s[4] < thr) else np.nan
        s[37] = np.nan


@nb.njit(**NJIT)
def acc_update(S, dt, X, AUX, QE0, U, ulo, uhi, pulses, law, mode, vd_given, early_time, thr, theta_goal):
    """One control period of length ``dt`` ended for every row (see the module docstring)."""
    h = 0.5 * dt
    for i in range(S.shape[0]):
        s = S[i]
        # window at the start of the period, from the stored (pre-period) θ and t
        win = False
        for k in range(pulses.shape[1]):
            p = pulses[i, k]
            if p[11] != 0.0:
                kind = int(p[0])
                if (kind == 1 and p[1] < s[1] < p[2]) or (kind == 2 and p[1] <= s[0] < p[2]):
                    win = True
        fn = 0.0
        tn = 0.0
        for k in range(3):
            f = min(max(U[i, k], ulo[k]), uhi[k])
            tq = min(max(U[i, 3 + k], ulo[3 + k]), uhi[3 + k])
            fn += f * f
            tn += tq * tq
        s[22] += dt * math.sqrt(fn)
        s[23] += dt * math.sqrt(tn)
        pe0, ad0, d0, sp0, om0, tde0 = s[3], s[5], s[6], s[7], s[8], s[9]
        _set_now(s, X[i], AUX[i], QE0[i], law, mode, vd_given[i])
        s[0] += dt
        d = s[6]
        seg_d2 = h * (d0 * d0 + d * d)
        seg_max = max(d0, d)
        s[10] += h * (pe0 + s[3])
        s[11] += h * (ad0 + s[5])
        s[12] += h * (d0 + d)
        s[13] += seg_d2
        s[14] = max(s[14], d)
        if win:
            s[21] = 1.0
            s[15] += seg_d2
            s[16] = max(s[16], seg_max)
            s[17] += dt
        elif s[21] != 0.0:
            s[21] = 2.0
            s[18] += seg_d2
            s[19] = max(s[19], seg_max)
            s[20] += dt
        s[32] += h * (sp0 + s[7])
        s[33] += h * (om0 + s[8])
        s[34] += h * (tde0 * tde0 + s[9] * s[9])
        if s[0] <= early_time + 1e-12:
            s[29] += h * (pe0 + s[3])
            s[28] = max(s[28], s[3])
        s[27] = max(s[27], s[3])
        s[24] = min(s[24], s[2])
        s[25] = max(s[25], s[2])
        if s[21] != 0.0:
            s[26] = min(s[26], s[2])
        if s[3] < thr and s[4] < thr:
            if math.isnan(s[30]):
                s[30] = s[1]
                s[31] = s[0]
        else:
            s[30] = np.nan
            s[31] = np.nan
        if math.isnan(s[37]) and s[1] >= theta_goal:
            s[37] = s[0]


class Accumulator:
    """Running metrics of ``n`` episodes (see the module docstring).

    ``pulses`` (n, K, 12) are the batch's pulse rows (for the disturbance
    window), ``ulo``/``uhi`` the action bounds, ``profile`` the controller's
    velocity profile (or ``None``). :meth:`begin` at reset, :meth:`update`
    after every control period, :meth:`keep` to drop finished rows and
    :meth:`result` for one row's metrics.
    """

    def __init__(
        self,
        n: int,
        *,
        theta_end: float,
        theta_goal: float | None = None,
        early_time: float = 3.0,
        convergence_threshold: float = 1e-2,
        profile=None,
        pulses=None,
        ulo=None,
        uhi=None,
    ):
        self.n = n
        self.theta_end = float(theta_end)
        self.theta_goal = float(theta_end if theta_goal is None else theta_goal)
        self.early_time = float(early_time)
        self.thr = float(convergence_threshold)
        self.S = np.zeros((n, NS))
        self.pulses = np.zeros((n, 0, 12)) if pulses is None else np.ascontiguousarray(pulses)
        self.ulo = np.full(7, -np.inf) if ulo is None else np.asarray(ulo, dtype=float)
        self.uhi = np.full(7, np.inf) if uhi is None else np.asarray(uhi, dtype=float)
        self.profile = profile
        row = None if profile is None else profile.kernel_row()
        if profile is None:
            self.mode, self.law = VD_NONE, np.zeros(6)
        elif row is not None:
            self.mode, self.law = int(row[0]), np.asarray(row, dtype=float)
        else:
            self.mode, self.law = VD_GIVEN, np.zeros(6)

    def _vd(self, x, aux):
        if self.mode != VD_GIVEN:
            return np.zeros(x.shape[0])
        arg = aux[:, A_DT] ** 2 if getattr(self.profile, "depends_on", "theta") == "distance" else x[:, 13]
        return np.ascontiguousarray(np.asarray(self.profile.value(arg), dtype=float).reshape(x.shape[0]))

    def begin(self, t, x, aux, qe_scalar) -> None:
        """Values at reset: times ``t`` (n,), states ``x`` (n, 15), kernel ``aux`` (n, NAUX), scalar part of q̂_e (n,)."""
        acc_begin(
            self.S,
            np.asarray(t, dtype=float),
            x,
            aux,
            np.ascontiguousarray(qe_scalar),
            self.law,
            self.mode,
            self._vd(x, aux),
            self.thr,
        )

    def update(self, dt: float, x, aux, qe_scalar, u) -> None:
        """A control period of ``dt`` ended: post-period ``x``, ``aux``, ``qe_scalar``; ``u`` (n, 7) the action held."""
        acc_update(
            self.S,
            float(dt),
            x,
            aux,
            np.ascontiguousarray(qe_scalar),
            np.ascontiguousarray(u, dtype=float),
            self.ulo,
            self.uhi,
            self.pulses,
            self.law,
            self.mode,
            self._vd(x, aux),
            self.early_time,
            self.thr,
            self.theta_goal,
        )

    def theta_dot_error(self) -> np.ndarray | None:
        """Current θ̇ − θ_vd of every row (``None`` without a profile)."""
        return None if self.mode == VD_NONE else self.S[:, C["tde"]]

    def keep(self, mask) -> None:
        """Keep only the rows where ``mask`` is true (the batch was compacted the same way)."""
        mask = np.asarray(mask, dtype=bool)
        self.S = np.ascontiguousarray(self.S[mask])
        self.pulses = np.ascontiguousarray(self.pulses[mask])
        self.n = int(mask.sum())

    def result(self, i: int) -> dict:
        """The metrics dict of row ``i`` (see the module docstring)."""
        s = {k: float(self.S[i, j]) for k, j in C.items()}
        t = s["t"] - 0.0
        dur = s["t"]
        span = self.theta_end - s["theta_start"]
        progress = 1.0 if span <= 0 else min(1.0, (s["theta"] - s["theta_start"]) / span)
        has = self.mode != VD_NONE

        def opt(v):
            return v if math.isfinite(v) else None

        def rms(integral, duration):
            return math.sqrt(max(integral, 0.0) / duration) if duration > 0 else None

        return {
            "int_position_error": s["ipe"],
            "int_attitude_error": s["iae"],
            "int_transverse_distance": s["idp"],
            "max_transverse_distance": s["maxdp"],
            "rms_transverse_distance": rms(s["idp2"], t),
            "max_transverse_distance_window": opt(s["maxdp_w"]),
            "rms_transverse_distance_window": rms(s["idp2_w"], s["dur_w"]),
            "max_transverse_distance_after": opt(s["maxdp_a"]),
            "rms_transverse_distance_after": rms(s["idp2_a"], s["dur_a"]),
            "window_duration": s["dur_w"],
            "completion_time": opt(s["t_done"]),
            "progress": progress,
            "theta_end": s["theta"],
            "int_force": s["ifrc"],
            "int_torque": s["itrq"],
            "theta_dot_error_rms": rms(s["itde2"], t) if has else None,
            "theta_dot_error_final": abs(s["tde"]) if has else None,
            "theta_dot_min": opt(s["thd_min"]),
            "theta_dot_max": opt(s["thd_max"]),
            "theta_dot_min_disturbed": opt(s["thd_min_d"]),
            "max_position_error": s["maxpe"],
            "max_position_error_early": s["maxpe_e"],
            "int_position_error_early": s["ipe_e"],
            "theta_converged": opt(s["conv_th"]),
            "time_converged": opt(s["conv_t"]),
            "path_length": s["plen"],
            "total_rotation": s["rot"],
            "final_position_error": s["pe"],
            "final_attitude_error": s["ae"],
            "final_qe_scalar": s["qe0"],
            "final_theta_dot": s["theta_dot"],
            "duration": dur,
        }
