"""The running metrics of a batch of episodes: :class:`Accumulator` over the compiled updates of :mod:`pf_gym.bench.metrics`."""

from __future__ import annotations

import math

import numpy as np

from pf_gym.bench import contour
from pf_gym.bench.metrics import (
    E_INT,
    E_INT2,
    E_INTD,
    E_MAX,
    E_NOW,
    ERRORS,
    NS,
    S_ACTIVE,
    S_CONV,
    S_DONE,
    S_VD_GIVEN,
    VD_GIVEN,
    VD_NONE,
    C,
    acc_begin,
    acc_config,
    acc_update,
)
from pf_gym.envs import kernel as K
from pf_gym.model.disturbances import PULSE_WIDTH
from pf_gym.model.dynamics import THETA
from pf_gym.model.references.table import S

#: metric keys of :meth:`Accumulator.result` (the per-episode metrics of a run)
METRICS = (
    "int_position_error",
    "int_position_error_disturbed",
    "int_attitude_error",
    "int_transverse_distance",
    "max_transverse_distance",
    "rms_transverse_distance",
    "max_transverse_distance_window",
    "rms_transverse_distance_window",
    "max_transverse_distance_after",
    "rms_transverse_distance_after",
    "window_duration",
    *(f"{s}_{e}" for e in ERRORS for s in ("int", "rms", "max", "final")),
    *(f"int_{e}_disturbed" for e in ERRORS),
    "completion_time",
    "progress",
    "theta_end",
    "int_force",
    "int_torque",
    "clip_fraction",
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
_BASE = {e: C[f"{k}_now"] for e, k in zip(ERRORS, ("ce", "aa", "co", "lag"))}


class Accumulator:
    """Running metrics of ``n`` episodes on the reference table ``table`` (see :mod:`pf_gym.bench.metrics`).

    ``pulses`` (n, K, 12) are the batch's pulse rows (for the disturbance
    window), ``profile`` the controller's velocity profile (or ``None``), ``success = (position_tol, attitude_tol,
    theta_dot_tol)`` the convergence criterion that ends an episode (or
    ``None``). ``contour_check_every`` is the period of the full closest-point
    search (:mod:`pf_gym.bench.contour`; 1: every period; default ``contour.CHECK_EVERY``). :meth:`begin` at
    reset, :meth:`update` after every control period, :meth:`keep` to drop
    finished rows and :meth:`result` for one row's metrics.
    """

    def __init__(
        self,
        n: int,
        table,
        *,
        dt: float,
        closed: bool = False,
        theta_goal: float | None = None,
        early_time: float = 3.0,
        convergence_threshold: float = 1e-2,
        profile=None,
        pulses=None,
        success=None,
        contour_check_every: int | None = None,
    ):
        self.n = n
        self.table = table
        self.data = table.data
        self.theta_end = float(table.thetaf)
        self.S = np.zeros((n, NS))
        self.pulses = np.zeros((n, 0, PULSE_WIDTH)) if pulses is None else np.ascontiguousarray(pulses)
        self.profile = profile
        row = None if profile is None else profile.kernel_row()
        if profile is None:
            mode, law = VD_NONE, np.zeros(6)
        elif row is not None:
            mode, law = int(row[0]), np.asarray(row, dtype=float)
        else:
            mode, law = VD_GIVEN, np.zeros(6)
        self.mode = mode
        span = table.thetaf - table.theta0
        self.cfg = acc_config(
            dt=float(dt),
            law=law,
            mode=mode,
            early_time=float(early_time),
            thr=float(convergence_threshold),
            theta_goal=float(self.theta_end if theta_goal is None else theta_goal),
            theta0=table.theta0,
            h=table.h,
            thetaf=table.thetaf,
            closed=bool(closed),
            length=float(table.data[-1, S]),
            window=contour.WINDOW * span,
            local=contour.LOCAL * table.h,
            check_every=int(contour.CHECK_EVERY if contour_check_every is None else contour_check_every),
            success=success is not None,
            success_tol=(0.0, 0.0, 0.0) if success is None else tuple(float(v) for v in success),
        )

    def _vd(self, x, aux) -> None:
        """θ_vd of a profile evaluated in Python, into the rows' ``S_VD_GIVEN`` slot."""
        if self.mode == VD_GIVEN:
            arg = aux[:, K.A_DPERP] ** 2 if getattr(self.profile, "depends_on", "theta") == "distance" else x[:, THETA]
            self.S[:, S_VD_GIVEN] = np.asarray(self.profile.value(arg), dtype=float).reshape(x.shape[0])

    def begin(self, t, x, aux, obs) -> None:
        """Values at reset: times ``t`` (n,), states ``x`` (n, 15), kernel ``aux`` (n, NAUX), observations ``obs`` (n, OBS_DIM)."""
        self._vd(x, aux)
        acc_begin(self.S, np.asarray(t, dtype=float), x, aux, obs, self.data, self.cfg)

    def update(self, x, aux, obs, truncated) -> int:
        """A control period ended: post-period ``x``, ``aux``, ``obs``; ``truncated`` the batch's flags.

        The effort integrals read the input the plant applied (``aux[:, AUX_U]``),
        so an action delay and the norm limits count as the plant saw them. Only the rows still running are updated (:meth:`stop` ends a row).
        Returns how many of them are done (terminated, truncated or converged):
        :attr:`done` marks them and :attr:`conv` the converged ones.
        """
        if self.mode == VD_GIVEN:
            self._vd(x, aux)
        return acc_update(self.S, x, aux, obs, self.pulses, self.data, self.cfg, truncated)

    def stop(self, rows) -> None:
        """The episodes of ``rows`` ended: they are no longer updated (their metrics stay those of their last period)."""
        self.S[rows, S_ACTIVE] = 0.0

    @property
    def done(self) -> np.ndarray:
        """Rows done at the last :meth:`update` (bool)."""
        return self.S[:, S_DONE] != 0.0

    @property
    def conv(self) -> np.ndarray:
        """Rows that converged (success criterion) at the last :meth:`update` (bool)."""
        return self.S[:, S_CONV] != 0.0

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
        """The metrics dict of row ``i`` (keys :data:`METRICS`)."""
        s = {k: float(self.S[i, j]) for k, j in C.items()}
        row = self.S[i]
        dur = s["t"]
        span = self.theta_end - s["theta_start"]
        progress = 1.0 if span <= 0 else min(1.0, (s["theta"] - s["theta_start"]) / span)
        has = self.mode != VD_NONE
        disturbed = s["phase"] != 0.0

        def opt(v):
            return v if math.isfinite(v) else None

        def rms(integral, duration):
            return math.sqrt(max(integral, 0.0) / duration) if duration > 0 else None

        errors = {}
        for e, b in _BASE.items():
            errors[f"int_{e}"] = float(row[b + E_INT])
            errors[f"rms_{e}"] = rms(float(row[b + E_INT2]), dur)
            errors[f"max_{e}"] = float(row[b + E_MAX])
            errors[f"final_{e}"] = float(row[b + E_NOW])
        for e, b in _BASE.items():
            errors[f"int_{e}_disturbed"] = float(row[b + E_INTD]) if disturbed else None
        out = {
            "int_position_error": s["ipe"],
            "int_position_error_disturbed": s["ipe_d"] if disturbed else None,
            "int_attitude_error": s["iae"],
            "int_transverse_distance": s["idp"],
            "max_transverse_distance": s["maxdp"],
            "rms_transverse_distance": rms(s["idp2"], dur),
            "max_transverse_distance_window": opt(s["maxdp_w"]),
            "rms_transverse_distance_window": rms(s["idp2_w"], s["dur_w"]),
            "max_transverse_distance_after": opt(s["maxdp_a"]),
            "rms_transverse_distance_after": rms(s["idp2_a"], s["dur_a"]),
            "window_duration": s["dur_w"],
            **errors,
            "completion_time": opt(s["t_done"]),
            "progress": progress,
            "theta_end": s["theta"],
            "int_force": s["ifrc"],
            "int_torque": s["itrq"],
            "clip_fraction": s["clipped"] / s["steps"] if s["steps"] > 0 else None,
            "theta_dot_error_rms": rms(s["itde2"], dur) if has else None,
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
        return {k: out[k] for k in METRICS}
