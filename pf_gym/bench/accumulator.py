"""The running metrics of a batch of episodes: :class:`Accumulator` over the compiled updates of :mod:`pf_gym.bench.metrics`."""

from __future__ import annotations

import math

import numpy as np

from pf_gym.bench.metrics import NS, VD_GIVEN, VD_NONE, C, acc_begin, acc_update
from pf_gym.envs.kernel import A_DPERP
from pf_gym.model.disturbances import PULSE_WIDTH
from pf_gym.model.dynamics import THETA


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
        self.pulses = np.zeros((n, 0, PULSE_WIDTH)) if pulses is None else np.ascontiguousarray(pulses)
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
        arg = aux[:, A_DPERP] ** 2 if getattr(self.profile, "depends_on", "theta") == "distance" else x[:, THETA]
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
