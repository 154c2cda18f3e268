"""The catalogue of a run's columns: each number's unit, whether it is frame-invariant, what it is.

:data:`INFO` is the one owner of that catalogue: the episodes table's schema
(:mod:`pf_gym.bench.run.table`), the metrics lists and tables of
:mod:`pf_gym.bench.run.results`, the rankings (:data:`INVARIANT`) and the
storage benchmark read it. :data:`ROW_FIELDS` are the fields every recorded
row needs to be re-run and compared (checked when a results file or a journal
is read back); :data:`TIMING_COLUMNS` the wall-clock columns a rerun reports
but never compares.
"""

from __future__ import annotations

from pf_gym.bench.run.metrics import ERRORS

# What every per-episode number of a run means: unit, frame invariance, description.
#
# ``results.json`` lists these for every numeric column of its rows (the
# top-level ``"metrics"``). *Frame-invariant* means: unchanged when the whole
# problem -- reference, starts, disturbances and the plant's world-frame
# features -- is expressed in another world frame (a rigid motion ``p ↦ R0 p +
# t0``, ``q ↦ q0 ∘ q``) and driven by a controller that is itself invariant.
#
# Derivation. The body and the reference move together: ``p_d ↦ R0 p_d + t0``,
# ``q_d ↦ q0 ∘ q_d``. Then ``p − p_d(θ) ↦ R0 (p − p_d)`` (norm kept), arc lengths
# and distances to the path are kept, and the rotation of q̂_e (eq. 6)
# ``q_e = q ∘ q_d* ↦ q0 q_e q0*``: conjugation by a unit quaternion is an isometry
# of the quaternions that fixes ±1, so the rotation angle of ``q_e``, its scalar
# part and the paper's attitude metric ``min‖r_e ∓ 1‖`` are all kept. The
# paper's translation error ``p_e = p − R(q_e) p_d`` becomes
# ``R0 p_e + (I − R(q0 q_e q0*)) t0``: the attitude error acts through the lever
# arm to the world origin, so ``‖p_e‖`` and every metric built on it is **not**
# frame-invariant (``tests/bench/test_metrics.py`` shows both).

_PAPER = "the paper's metric (translation of q̂_e = q̂ ∘ q̂_d*, eq. 6: p_e = p − R(q_e) p_d); depends on the world origin"

#: name -> (unit, invariant, description)
INFO = {
    "index": ("", True, "row index in the run"),
    "seed": ("", True, "seed of the episode's generator (the same for every variant: common random numbers)"),
    "start_theta": ("", True, "θ at reset"),
    "start_position_error": ("m", False, f"‖p_e‖ at reset; {_PAPER}"),
    "start_attitude_error": ("rad", True, "rotation angle of q ∘ q_d*(θ) at reset"),
    "start_qe_scalar": ("", True, "scalar part of the rotation of q̂_e at reset (its sign decides λ, eq. 10)"),
    "start_distance": ("m", True, "‖p(0) − p_d(θ(0))‖ at reset: the start's distance to the reference point of its θ"),
    "failed": (
        "",
        True,
        "1 when the episode failed the task (left the tube, finished off the path), timed out, diverged, raised or was interrupted",
    ),
    "arrived": ("", True, "1 when θ reached θf with the body within the task's arrival radius (status completed)"),
    "int_position_error": ("m·s", False, f"∫‖p_e‖dt over the episode; {_PAPER}"),
    "int_position_error_disturbed": ("m·s", False, f"∫‖p_e‖dt from the first opening of a disturbance window; {_PAPER}"),
    "int_attitude_error": ("s", True, "∫min(‖r_e − 1‖, ‖r_e + 1‖)dt, r_e the rotation of q̂_e: the paper's attitude metric"),
    "int_transverse_distance": ("m·s", True, "∫d⊥dt, d⊥ the distance to the tangent line at p_d(θ) (eq. 11); the score's term"),
    "max_transverse_distance": ("m", True, "largest d⊥"),
    "rms_transverse_distance": ("m", True, "(∫d⊥²dt / duration)^½"),
    "max_transverse_distance_window": ("m", True, "largest d⊥ while a disturbance window is open"),
    "rms_transverse_distance_window": ("m", True, "rms d⊥ while a disturbance window is open"),
    "max_transverse_distance_after": ("m", True, "largest d⊥ after the window first closed"),
    "rms_transverse_distance_after": ("m", True, "rms d⊥ after the window first closed"),
    "window_duration": ("s", True, "time a disturbance window was open"),
    "completion_time": (
        "s",
        True,
        "t at which θ reached θf − theta_tolerance; null unless the episode arrived (not off the path, not failed)",
    ),
    "progress": ("", True, "(θ_end − θ_start)/(θf − θ_start), at most 1"),
    "theta_end": ("", True, "θ at the end"),
    "int_force": ("N·s", True, "∫‖f‖dt of the force the plant applied (after the action delay, the box and the norm limit)"),
    "int_torque": ("N·m·s", True, "∫‖τ‖dt of the torque the plant applied (after the action delay, the box and the norm limit)"),
    "clip_fraction": (
        "",
        True,
        "fraction of control periods whose applied action was clipped (box or norm limits): the saturation fraction",
    ),
    "theta_dot_error_rms": ("1/s", True, "rms of θ̇ − θ_vd (the controller's profile; null without one)"),
    "theta_dot_error_final": ("1/s", True, "|θ̇ − θ_vd| at the end (null without a profile)"),
    "theta_dot_min": ("1/s", True, "smallest θ̇ after t = 0"),
    "theta_dot_max": ("1/s", True, "largest θ̇ after t = 0"),
    "theta_dot_min_disturbed": ("1/s", True, "smallest θ̇ from the first opening of a disturbance window"),
    "max_position_error": ("m", False, f"largest ‖p_e‖; {_PAPER}"),
    "max_position_error_early": ("m", False, f"largest ‖p_e‖ in the first early_time seconds; {_PAPER}"),
    "int_position_error_early": ("m·s", False, f"∫‖p_e‖dt over the first early_time seconds; {_PAPER}"),
    "theta_converged": ("", False, "θ at which ‖p_e‖ and the attitude angle last dropped below the threshold (uses ‖p_e‖)"),
    "time_converged": ("s", False, "t at which ‖p_e‖ and the attitude angle last dropped below the threshold (uses ‖p_e‖)"),
    "path_length": ("m", True, "∫‖ṗ‖dt"),
    "total_rotation": ("rad", True, "∫‖ω‖dt"),
    "final_position_error": ("m", False, f"‖p_e‖ at the end; {_PAPER}"),
    "final_attitude_error": ("rad", True, "rotation angle of q ∘ q_d*(θ) at the end"),
    "final_qe_scalar": ("", True, "scalar part of the rotation of q̂_e at the end (→ ±1)"),
    "final_theta_dot": ("1/s", True, "θ̇ at the end"),
    "duration": ("s", True, "simulated time of the episode"),
    "score": (
        "",
        True,
        "composite score completion_time + 10·∫d⊥dt + 100·failed (pf_gym.model.score; lower is better); d⊥ does not "
        "charge an offset along the path (a body left behind by its θ pays nothing for it): read lag_error beside it",
    ),
}

#: solver statistics of the MPC controllers' episodes (their ``episode_stats()``, :mod:`baselines.mpcc`)
INFO.update(
    {
        "solve_time_ms_p50": ("ms", True, "median solve time of the controller's decisions (wall clock: not reproducible)"),
        "solve_time_ms_p99": ("ms", True, "99th percentile of the solve times (wall clock: not reproducible)"),
        "solve_time_ms_max": ("ms", True, "longest solve (wall clock: not reproducible)"),
        "solver_failures": ("", True, "decisions whose solve failed; each fell back to the previous plan, shifted"),
        "solver_iterations_mean": ("", True, "QP iterations per decision"),
        "decisions": ("", True, "solves in the episode (one per decision period)"),
        "input_projections": ("", True, "actions the final projection onto the actuator limits moved"),
        "tube_slack_max": ("m^2", True, "largest slack of the soft tube constraint in a solution"),
    }
)
#: columns measured on the wall clock: reported, never compared bit for bit by a rerun
TIMING_COLUMNS = ("solve_time_ms_p50", "solve_time_ms_p99", "solve_time_ms_max")

_ERR = {
    "cartesian_error": ("m", "‖p − p_d(θ)‖"),
    "attitude_angle": ("rad", "the rotation angle of q ∘ q_d*(θ), in [0, π]"),
    "contour_error": ("m", "distance from p to the path near θ (closest point θ*, pf_gym.bench.run.metrics)"),
    "lag_error": ("m", "|s(θ) − s(θ*)|, the along-path offset between θ and the closest point"),
}
for _e in ERRORS:
    _u, _what = _ERR[_e]
    INFO[f"int_{_e}"] = (f"{_u}·s", True, f"∫ of {_what} dt (trapezoid)")
    INFO[f"rms_{_e}"] = (_u, True, f"rms of {_what} over the episode")
    INFO[f"max_{_e}"] = (_u, True, f"largest {_what}")
    INFO[f"final_{_e}"] = (_u, True, f"{_what} at the end")
    INFO[f"int_{_e}_disturbed"] = (
        f"{_u}·s",
        True,
        f"∫ of {_what} dt from the first opening of a disturbance window (null without one)",
    )

#: the metrics a ranking may use: every catalogued number that is frame-invariant
INVARIANT = tuple(k for k, (_, inv, _) in INFO.items() if inv)

#: the fields every recorded row needs to be re-run and compared, with their types
ROW_FIELDS = {"index": int, "variant": str, "start": str, "seed": int}


def metric_info(name: str) -> dict:
    """``{"name", "unit", "invariant", "description"}`` of one column (:data:`INFO`; ``invariant: false`` if not in it)."""
    unit, inv, desc = INFO.get(name, (None, False, "not catalogued in pf_gym.bench.run.columns: invariance not established"))
    return {"name": name, "unit": unit, "invariant": inv, "description": desc}
