"""The metrics table (terminal and Markdown) of a run."""

from __future__ import annotations

from pf_gym.stats import aggregate

#: columns of the aggregate table per scenario kind: (metric, header, format)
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
#: frame-invariant comparison columns (pf-gym bench ranks on these; pf_gym.bench.metric_info)
COLUMNS["compare"] = (
    ("int_cartesian_error", "∫‖p−p_d‖dt", "{:.3f}"),
    ("int_attitude_angle", "∫∠(q,q_d)dt", "{:.3f}"),
    ("max_contour_error", "max contour", "{:.3f}"),
    ("rms_lag_error", "rms lag", "{:.3f}"),
    ("int_transverse_distance", "∫d⊥dt", "{:.3f}"),
    ("completion_time", "t_done [s]", "{:.2f}"),
    ("int_force", "∫‖f‖dt", "{:.2f}"),
    ("int_torque", "∫‖τ‖dt", "{:.3f}"),
    ("clip_fraction", "clipped", "{:.3f}"),
    ("score", "score", "{:.2f}"),
)
COLUMNS["generic"] = (
    ("int_position_error", "∫‖p_e‖dt", "{:.3f}"),
    ("int_attitude_error", "∫d_att dt", "{:.3f}"),
    ("max_transverse_distance", "max d⊥", "{:.3f}"),
    ("rms_transverse_distance", "rms d⊥", "{:.3f}"),
    ("theta_dot_error_rms", "rms θ̇−θ_vd", "{:.2g}"),
    ("progress", "progress", "{:.3f}"),
    ("completion_time", "t_done [s]", "{:.2f}"),
    ("int_force", "∫‖f‖dt", "{:.2f}"),
    ("int_torque", "∫‖τ‖dt", "{:.3f}"),
    ("score", "score", "{:.2f}"),
)


def _cell(s: dict, fmt: str) -> str:
    if s["mean"] is None:
        return "—"
    if s["n"] < 2:
        return fmt.format(s["mean"])
    return f"{fmt.format(s['mean'])} ± {fmt.format(s['ci95_high'] - s['mean'])}"


def markdown_table(headers, rows) -> str:
    widths = [max([len(str(h))] + [len(str(r[i])) for r in rows]) for i, h in enumerate(headers)]
    line = lambda cells: "| " + " | ".join(str(c).ljust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    return "\n".join([line(headers), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in rows])


#: per-episode only: a mean of values near ±1 says nothing (the episodes table shows them)
NOT_AGGREGATED = ("final_qe_scalar",)


def metrics_table(rows: list, kind: str, labels: dict | None = None) -> str:
    """Aggregate table, one line per variant: value (one episode) or mean ± 95 % CI half-width."""
    cols = [c for c in COLUMNS.get(kind, COLUMNS["generic"]) if c[0] not in NOT_AGGREGATED]
    agg = aggregate(rows, [k for k, _, _ in cols])
    labels = labels or {}
    body = []
    for a in agg:
        body.append([labels.get(a["variant"], a["variant"]), a["episodes"], a["failed"]] + [_cell(a[k], f) for k, _, f in cols])
    return markdown_table(["variant", "n", "failed"] + [h for _, h, _ in cols], body)


def episodes_table(rows: list, kind: str) -> str:
    """One line per episode (variant, start, seed, status and the kind's columns)."""
    cols = COLUMNS.get(kind, COLUMNS["generic"])
    body = []
    for r in rows:
        cells = [
            r["variant"],
            r.get("start", ""),
            r.get("seed", ""),
            r["status"] + (f" ({r['failure']})" if r.get("failure") else ""),
        ]
        for k, _, f in cols:
            v = r.get(k)
            cells.append("—" if v is None else f.format(v))
        body.append(cells)
    return markdown_table(["variant", "start", "seed", "status"] + [h for _, h, _ in cols], body)


def metrics_markdown(result, title: str | None = None) -> str:
    sc = result.scenario
    labels = {v.name: v.display for v in sc.variants}
    parts = [
        f"# {title or sc.name}",
        "",
        sc.description,
        "",
        "Values: one episode, or mean ± half-width of the 95 % confidence interval (Student t) over episodes.",
        "",
        metrics_table(result.rows, sc.kind, labels),
        "",
        "## Frame-invariant metrics",
        "",
        "The paper's ∫‖p_e‖dt above uses the translation of q̂_e, which depends on where the world origin is; "
        "these do not (pf_gym.bench.metric_info).",
        "",
        metrics_table(result.rows, "compare", labels),
        "",
        "## Episodes",
        "",
        episodes_table(result.rows, sc.kind),
        "",
    ]
    return "\n".join(parts)
