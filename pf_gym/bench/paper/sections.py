"""The paper's sections of a scenario file: ``kind`` (which of the paper's studies) and ``[claims]``.

Their validators, registered with the harness's schema (:func:`pf_gym.bench.run.scenario.register_section`)
by :mod:`pf_gym.bench.paper` when it is imported; the core keeps the values in
``Scenario.sections`` and never reads them::

    kind = "stability"           # "tracking-vs-following" (study 1) | "stability" (study 2) | "generic"
    [claims]                     # settings of that study's claim checks (pf_gym.bench.paper.claims)
"""

from __future__ import annotations

from pf_gym.bench.run import schema

#: the paper's studies (``generic``: any other scenario)
KINDS = ("generic", "tracking-vs-following", "stability")

#: claim settings accepted per kind (defaults in pf_gym.bench.paper.claims)
CLAIM_KEYS = {
    "generic": (),
    "tracking-vs-following": (
        "tracking",
        "following",
        "clear_margin",
        "visible_error",
        "almost_none_ratio",
        "recovered_tolerance",
        "theta_dot_tolerance",
    ),
    "stability": ("profiles", "ablation", "ablation_reference", "final_tolerance", "theta_dot_tolerance"),
}


def check_kind(value, data, where: str) -> str:
    if value not in KINDS:
        raise ValueError(f"{where.rsplit(' [', 1)[0]}: kind must be one of {list(KINDS)}, got {value!r}")
    return value


def check_claims(value, data, where: str) -> dict:
    claims = dict(schema.table(value, where))
    kind = data.get("kind", "generic")
    schema.unknown(claims, CLAIM_KEYS.get(kind, ()), where)
    return claims


def study_of(scenario) -> str:
    """Which of the paper's studies ``scenario`` is (its ``kind``; ``"generic"`` when it names none)."""
    return scenario.sections.get("kind", "generic")


def claims_of(scenario) -> dict:
    """The scenario's ``[claims]`` settings (``{}`` when it has none)."""
    return scenario.sections.get("claims", {})


#: the metrics tables of the paper's studies: (metric, header, format)
COLUMNS = {
    "tracking-vs-following": (
        ("int_position_error", "∫‖p_e‖dt", "{:.3f}"),
        ("int_attitude_error", "∫d_att dt", "{:.3f}"),
        ("max_position_error_early", "max ‖p_e‖ t<3s", "{:.2g}"),
        ("max_transverse_distance_window", "max d⊥ window", "{:.3f}"),
        ("max_transverse_distance_after", "max d⊥ after", "{:.3f}"),
        ("rms_transverse_distance", "rms d⊥", "{:.3f}"),
        ("theta_dot_min_disturbed", "min θ̇ (dist.)", "{:.4f}"),
        ("completion_time", "t_done [s]", "{:.2f}"),
        ("int_force", "∫‖f‖dt", "{:.2f}"),
        ("int_torque", "∫‖τ‖dt", "{:.3f}"),
        ("score", "score", "{:.2f}"),
    ),
    "stability": (
        ("int_position_error", "∫‖p_e‖dt", "{:.3f}"),
        ("int_attitude_error", "∫d_att dt", "{:.3f}"),
        ("theta_converged", "θ conv.", "{:.3f}"),
        ("final_position_error", "‖p_e‖ end", "{:.1e}"),
        ("final_attitude_error", "φ_e end", "{:.1e}"),
        ("final_qe_scalar", "q_e,w end", "{:+.3f}"),
        ("theta_dot_error_final", "|θ̇−θ_vd| end", "{:.1e}"),
        ("path_length", "path [m]", "{:.2f}"),
        ("total_rotation", "∫‖ω‖dt", "{:.2f}"),
        ("completion_time", "t_done [s]", "{:.2f}"),
        ("score", "score", "{:.2f}"),
    ),
}


def columns_of(scenario):
    """The metrics-table columns of ``scenario``'s study (the harness's ``\"generic\"`` set for any other)."""
    return COLUMNS.get(study_of(scenario), "generic")
