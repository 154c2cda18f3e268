"""The six claims of the paper (sections IV-A and IV-B), checked on a run's own numbers.

Claims 1–4 are checked on a ``stability`` run (study 2), claims 5–6 on a
``tracking-vs-following`` run (study 1). Each check returns the claim, the
numbers it rests on and whether they bear it out. The thresholds are settings
of the scenario's ``[claims]`` table (defaults below); they are bounds on
physical quantities, not fitted to a run.
"""

from __future__ import annotations

import math

DEFAULTS = {
    "stability": {
        "profiles": ["slow", "sinusoidal", "fast"],
        "ablation": "no-lambda-switch",
        "ablation_reference": "fast",
        "final_tolerance": 1e-3,  # final ‖p_e‖ (m) and attitude angle (rad); the sampled-control residual is ~1e-4
        "theta_dot_tolerance": 1e-3,  # final |θ̇ − θ_vd| (1/s); the profiles are 0.019–0.075
    },
    "tracking-vs-following": {
        "tracking": "tracking",
        "following": ["progressive", "medium", "conservative"],
        "clear_margin": 1.2,  # "clearly larger": at least 20 % above every following variant
        "visible_error": 1e-2,  # m: a "visible" start-up pose error
        "almost_none_ratio": 0.1,  # following's start-up error at most this fraction of tracking's
        "recovered_tolerance": 1e-2,  # m: final ‖p_e‖ of a variant that "converged back"
        "theta_dot_tolerance": 1e-3,
    },
}


def settings(kind: str, claims: dict) -> dict:
    s = dict(DEFAULTS.get(kind, {}))
    s.update(claims or {})
    return s


def _claim(cid, text, evidence, passed):
    return {"id": cid, "claim": text, "evidence": evidence, "passed": bool(passed)}


def _rows(rows, variant):
    return [r for r in rows if r["variant"] == variant]


def _fmt(x, f="{:.3g}"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f.format(x)


def check_stability(rows: list, claims: dict | None = None) -> list[dict]:
    """Claims 1–4 on a study-2 run."""
    s = settings("stability", claims)
    tol, ttol = s["final_tolerance"], s["theta_dot_tolerance"]
    prof = {p: _rows(rows, p) for p in s["profiles"]}
    runs = [r for p in s["profiles"] for r in prof[p]]
    out = []
    # 1 -- convergence from every start
    ok = [
        r
        for r in runs
        if not r["failed"]
        and r["final_position_error"] < tol
        and r["final_attitude_error"] < tol
        and abs(abs(r["final_qe_scalar"]) - 1.0) < tol
    ]
    if runs and all(r.get("final_position_error") is not None for r in runs):
        worst_p = max(r["final_position_error"] for r in runs)
        worst_a = max(r["final_attitude_error"] for r in runs)
        plus = sum(r["final_qe_scalar"] > 0 for r in runs)
        ev = (
            f"{len(ok)}/{len(runs)} runs ({len(s['profiles'])} profiles × starts) end with ‖p_e‖ < {tol:g} m and φ_e < {tol:g} rad; "
            f"worst ‖p_e‖ = {worst_p:.2e} m, worst φ_e = {worst_a:.2e} rad; q̂_e → +Î in {plus}, −Î in {len(runs) - plus}"
        )
    else:
        ev = f"{len(ok)}/{len(runs)} runs converged (some failed: {[r['failure'] for r in runs if r['failed']]})"
    out.append(
        _claim(
            1,
            "From every start, pose-following with velocity assignment converges to the reference pose (q̂_e → ±Î).",
            ev,
            runs and len(ok) == len(runs),
        )
    )
    # 2 -- slower profiles converge at a smaller θ
    starts = sorted({r["start"] for r in runs}, key=str)
    per, good = [], True
    for st in starts:
        th = [next((r["theta_converged"] for r in prof[p] if r["start"] == st), None) for p in s["profiles"]]
        ordered = all(a is not None and b is not None and a < b for a, b in zip(th, th[1:]))
        good &= ordered
        per.append(f"{st}: " + " < ".join(_fmt(t) for t in th) + ("" if ordered else " ✗"))
    out.append(
        _claim(
            2,
            "Slower velocity profiles converge to the path earlier, at a smaller θ, than faster ones.",
            f"θ where the pose error last drops below the convergence threshold ({' < '.join(s['profiles'])}): " + "; ".join(per),
            bool(starts) and good,
        )
    )
    # 3 -- θ̇ converges to the profile
    worst = {
        p: max((r["theta_dot_error_final"] for r in prof[p] if r["theta_dot_error_final"] is not None), default=None)
        for p in s["profiles"]
    }
    good = all(w is not None and w < ttol for w in worst.values()) and all(not r["failed"] for r in runs)
    out.append(
        _claim(
            3,
            "θ̇ converges to the assigned profile, for the slow, fast and sinusoidal profiles alike.",
            "final |θ̇ − θ_vd(θ)|, worst over starts: "
            + ", ".join(f"{p} {_fmt(w, '{:.1e}')}" for p, w in worst.items())
            + f" (bound {ttol:g})",
            good,
        )
    )
    # 4 -- λ-switch ablation
    abl = _rows(rows, s["ablation"])
    ref_runs = {r["start"]: r for r in _rows(rows, s["ablation_reference"])}
    pairs = [(a, ref_runs.get(a["start"])) for a in abl]
    good, ev = bool(pairs), []
    for a, r in pairs:
        if r is None or a["failed"] or r["failed"]:
            good = False
            ev.append(f"start {a['start']}: missing or failed run")
            continue
        neg = r["start_qe_scalar"] < 0
        c = (
            neg
            and a["final_qe_scalar"] > 1 - tol
            and r["final_qe_scalar"] < -(1 - tol)
            and a["final_position_error"] < tol
            and a["path_length"] > r["path_length"]
            and a["total_rotation"] > r["total_rotation"]
        )
        good &= c
        ev.append(
            f"start {a['start']} (q_e,w(0) = {r['start_qe_scalar']:+.3f}): final q_e,w {a['final_qe_scalar']:+.4f} without vs "
            f"{r['final_qe_scalar']:+.4f} with the switch; path {a['path_length']:.2f} vs {r['path_length']:.2f} m; "
            f"∫‖ω‖dt {a['total_rotation']:.2f} vs {r['total_rotation']:.2f} rad"
        )
    out.append(
        _claim(
            4,
            "Without the λ switch the motion converges only to +Î and is longer and larger.",
            "; ".join(ev) or "no ablation run",
            good,
        )
    )
    return out


def check_tracking_vs_following(rows: list, claims: dict | None = None, timing_law: float | None = None) -> list[dict]:
    """Claims 5–6 on a study-1 run (``timing_law``: the tracking variant's T)."""
    s = settings("tracking-vs-following", claims)
    tr = _rows(rows, s["tracking"])
    fol = {f: _rows(rows, f) for f in s["following"]}
    out = []
    if not tr or any(not v for v in fol.values()) or any(r["failed"] for r in tr + [r for v in fol.values() for r in v]):
        failed = [f"{r['variant']}: {r['failure']}" for r in rows if r["failed"]]
        for cid, text in (
            (5, "Under the disturbance, pose-tracking accumulates a larger pose error; following slows down and recovers."),
            (6, "From rest, tracking lags with a visible pose error; following starts with almost none."),
        ):
            out.append(_claim(cid, text, f"missing or failed runs: {failed or 'variants missing'}", False))
        return out
    t, f = tr[0], {k: v[0] for k, v in fol.items()}
    # 5 -- disturbance
    ipe_f = {k: r["int_position_error"] for k, r in f.items()}
    larger = all(t["int_position_error"] > s["clear_margin"] * v for v in ipe_f.values())
    vmin = [f[k]["theta_dot_min_disturbed"] for k in s["following"]]
    slowed = all(v is not None and v < 0.5 * 0.075 for v in vmin)
    deeper = all(a is not None and b is not None and a > b for a, b in zip(vmin, vmin[1:]))
    recovered = all(
        r["final_position_error"] < s["recovered_tolerance"]
        and r["theta_dot_error_final"] is not None
        and r["theta_dot_error_final"] < s["theta_dot_tolerance"]
        for r in f.values()
    )
    T = timing_law
    constant = T is not None and abs(t["theta_dot_min"] - 1 / T) < 1e-9 and abs(t["theta_dot_max"] - 1 / T) < 1e-9
    ev = (
        f"∫‖p_e‖dt: tracking {t['int_position_error']:.3f} vs following "
        + ", ".join(f"{k} {v:.3f}" for k, v in ipe_f.items())
        + f" (required > {s['clear_margin']:g}×); "
        f"min θ̇ during/after the window: "
        + " > ".join(f"{k} {_fmt(v, '{:.4f}')}" for k, v in zip(s["following"], vmin))
        + " (nominal 0.075); after it: final ‖p_e‖ "
        + ", ".join(f"{k} {r['final_position_error']:.1e}" for k, r in f.items())
        + f" m, final |θ̇ − θ_vd| ≤ {max(r['theta_dot_error_final'] for r in f.values()):.1e}; "
        f"tracking θ̇ ∈ [{t['theta_dot_min']:.6f}, {t['theta_dot_max']:.6f}] = 1/T = {_fmt(None if T is None else 1 / T, '{:.6f}')}; "
        "peak d⊥ in/after the window (no ordering required): "
        + ", ".join(
            f"{r['variant']} {_fmt(r['max_transverse_distance_window'])}/{_fmt(r['max_transverse_distance_after'])}"
            for r in [t, *f.values()]
        )
    )
    parts = {
        "tracking ∫‖p_e‖ clearly larger": larger,
        "following slows down": slowed,
        "more conservative → lower min θ̇": deeper,
        "following converges back": recovered,
        "tracking keeps θ̇ = 1/T": constant,
    }
    failed = [k for k, v in parts.items() if not v]
    out.append(
        _claim(
            5,
            "Under the disturbance pose-tracking accumulates a clearly larger ∫‖p_e‖dt than every following variant; "
            "the following variants slow down (deeper for more conservative profiles) and converge back; tracking keeps θ̇ = 1/T.",
            ev + (f" — failed: {failed}" if failed else ""),
            not failed,
        )
    )
    # 6 -- from rest
    early = s.get("early_time_label", "the first seconds")
    te = t["max_position_error_early"]
    fe = {k: r["max_position_error_early"] for k, r in f.items()}
    good = te >= s["visible_error"] and all(v <= s["almost_none_ratio"] * te for v in fe.values())
    out.append(
        _claim(
            6,
            "From rest, tracking lags behind its time reference with a visible pose error in the first seconds; "
            "following starts with almost none.",
            f"max ‖p_e‖ over {early}: tracking {te:.3g} m (visible: ≥ {s['visible_error']:g}), following "
            + ", ".join(f"{k} {v:.2g}" for k, v in fe.items())
            + f" (≤ {s['almost_none_ratio']:g}× tracking's)",
            good,
        )
    )
    return out


def check(result) -> list[dict]:
    """The claims that apply to ``result``'s scenario kind (empty for ``generic``)."""
    sc = result.scenario
    if sc.kind == "stability":
        return check_stability(result.rows, sc.claims)
    if sc.kind == "tracking-vs-following":
        s = settings(sc.kind, sc.claims)
        T = None
        try:
            T = sc.env_kwargs(sc.variant(s["tracking"])).get("timing_law")
        except ValueError:
            pass
        cl = dict(sc.claims)
        cl["early_time_label"] = f"the first {sc.run.early_time:g} s"
        return check_tracking_vs_following(result.rows, cl, T)
    return []


def claims_markdown(claims: list[dict]) -> str:
    from pf_gym.bench.report import markdown_table

    rows = [[c["id"], c["claim"], c["evidence"], "PASS" if c["passed"] else "FAIL"] for c in claims]
    return markdown_table(["#", "claim", "evidence", "result"], rows)
