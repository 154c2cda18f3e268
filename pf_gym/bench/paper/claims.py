"""The six claims of the paper (sections IV-A and IV-B), checked on a run's own numbers.

Claims 1–4 are checked on a ``stability`` run (study 2), claims 5–6 on a
``tracking-vs-following`` run (study 1). Each check returns the claim, what it
tests (``tests``: the *controller* -- the wrench law --, the *θ-law* -- the
pose-parameter law θ̈ = U_θ --, or the *env* -- e.g. the clock that drives θ for
pose-tracking), a one-line ``summary``, the numbers it rests on (``evidence``)
and whether they bear it out (``passed``: ``True``, ``False``, or ``None`` when
a metric it needs is not available). The thresholds are settings of the
scenario's ``[claims]`` table (defaults below); they are bounds on physical
quantities, not fitted to a run.

Claim 5 is split by what its parts test: 5a (the error comparison, judged on a
frame-invariant metric, with the paper's origin-dependent ``∫‖p_e‖dt`` beside
it), 5b (the slow-down and recovery of the following variants), 5c (tracking
keeps θ̇ = 1/T: the env's clock). The design checks that can catch a wrong
controller are in :mod:`pf_gym.bench.paper.checks`.
"""

from __future__ import annotations

import copy
import math

from pf_gym.bench.paper.sections import claims_of, study_of
from pf_gym.bench.run.results import markdown_table

CONTROLLER, THETA_LAW, ENV = "controller", "θ-law", "env"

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
        "clear_margin": 1.2,  # the paper's "clearly larger": at least 20 % above every following variant (reported)
        "judged_metric": "int_cartesian_error",  # claim 5a is judged on this frame-invariant metric ...
        "invariant_margin": 1.0,  # ... as "larger": tracking / worst following variant above this
        "visible_error": 1e-2,  # m: a "visible" start-up pose error
        "almost_none_ratio": 0.1,  # following's start-up error at most this fraction of tracking's
        "recovered_tolerance": 1e-2,  # m: final ‖p_e‖ of a variant that "converged back"
        "theta_dot_tolerance": 1e-3,
    },
}

#: claim 5a's error metrics: (label, whole-episode key, from-the-disturbance-on key, frame-invariant)
ERROR_METRICS = (
    ("paper's ∫‖p_e‖dt", "int_position_error", "int_position_error_disturbed", False),
    ("Cartesian ∫‖p − p_d(θ)‖dt", "int_cartesian_error", "int_cartesian_error_disturbed", True),
    ("contour ∫(distance to the path)dt", "int_contour_error", "int_contour_error_disturbed", True),
)


def settings(kind: str, claims: dict) -> dict:
    s = dict(DEFAULTS.get(kind, {}))
    s.update(claims or {})
    return s


def merged_settings(defaults: dict, name: str, over: dict | None) -> dict:
    """``defaults[name]`` updated by ``over``; an unknown key is a ``ValueError`` naming it and the valid ones."""
    s = copy.deepcopy(defaults[name])
    over = dict(over or {})
    bad = sorted(set(over) - set(s))
    if bad:
        raise ValueError(f"settings of {name!r}: unknown key(s) {bad}; expected some of {sorted(s)}")
    s.update(over)
    return s


def claim_row(cid, title, text, evidence, passed, tests, summary) -> dict:
    """One row of the claims table (also the design checks'): see the module docstring for the keys."""
    return {
        "id": str(cid),
        "title": title,
        "claim": text,
        "tests": tests,
        "summary": summary,
        "evidence": evidence,
        "passed": None if passed is None else bool(passed),
    }


def _rows(rows, variant):
    return [r for r in rows if r["variant"] == variant]


def _fmt(x, f="{:.3g}"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f.format(x)


#: claims of study 2: id -> (title, claim, what it tests)
STUDY2 = {
    "1": (
        "convergence from every start",
        "From every start, pose-following with velocity assignment converges to the reference pose (q̂_e → ±Î).",
        CONTROLLER,
    ),
    "2": (
        "slower profiles converge earlier",
        "Slower velocity profiles converge to the path earlier, at a smaller θ, than faster ones.",
        f"{CONTROLLER}, {THETA_LAW}",
    ),
    "3": (
        "θ̇ converges to the profile",
        "θ̇ converges to the assigned profile, for the slow, fast and sinusoidal profiles alike "
        "(θ̈ = U_θ makes this hold whatever the wrench does).",
        THETA_LAW,
    ),
    "4": ("λ-switch ablation", "Without the λ switch the motion converges only to +Î and is longer and larger.", CONTROLLER),
}


def _adder(out, table):
    def add(cid, evidence, passed, summary):
        title, text, tests = table[cid]
        out.append(claim_row(cid, title, text, evidence, passed, tests, summary))

    return add


def check_stability(rows: list, claims: dict | None = None) -> list[dict]:
    """Claims 1–4 on a study-2 run."""
    s = settings("stability", claims)
    tol, ttol = s["final_tolerance"], s["theta_dot_tolerance"]
    prof = {p: _rows(rows, p) for p in s["profiles"]}
    runs = [r for p in s["profiles"] for r in prof[p]]
    out = []
    add = _adder(out, STUDY2)
    # 1 -- convergence from every start
    ok = [
        r
        for r in runs
        if not r["failed"]
        and r["final_position_error"] < tol
        and r["final_attitude_error"] < tol
        and abs(abs(r["final_qe_scalar"]) - 1.0) < tol
    ]
    summary = f"{len(ok)}/{len(runs)} runs converge"
    if runs and all(r.get("final_position_error") is not None for r in runs):
        worst_p = max(r["final_position_error"] for r in runs)
        worst_a = max(r["final_attitude_error"] for r in runs)
        plus = sum(r["final_qe_scalar"] > 0 for r in runs)
        ev = (
            f"{len(ok)}/{len(runs)} runs ({len(s['profiles'])} profiles × starts) end with ‖p_e‖ < {tol:g} m and φ_e < {tol:g} rad; "
            f"worst ‖p_e‖ = {worst_p:.2e} m, worst φ_e = {worst_a:.2e} rad; q̂_e → +Î in {plus}, −Î in {len(runs) - plus}"
        )
        summary += f" (worst ‖p_e‖ {worst_p:.1e} m, φ_e {worst_a:.1e} rad)"
    else:
        ev = f"{len(ok)}/{len(runs)} runs converged (some failed: {[r['failure'] for r in runs if r['failed']]})"
    add("1", ev, runs and len(ok) == len(runs), summary)
    # 2 -- slower profiles converge at a smaller θ
    starts = sorted({r["start"] for r in runs}, key=str)
    per, good = [], True
    for st in starts:
        th = [next((r["theta_converged"] for r in prof[p] if r["start"] == st), None) for p in s["profiles"]]
        ordered = all(a is not None and b is not None and a < b for a, b in zip(th, th[1:]))
        good &= ordered
        per.append(f"{st}: " + " < ".join(_fmt(t) for t in th) + ("" if ordered else " ✗"))
    n_ok = sum("✗" not in p for p in per)
    ev = f"θ where the pose error last drops below the convergence threshold ({' < '.join(s['profiles'])}): " + "; ".join(per)
    add("2", ev, bool(starts) and good, f"ordered at {n_ok}/{len(starts)} starts")
    # 3 -- θ̇ converges to the profile
    worst = {
        p: max((r["theta_dot_error_final"] for r in prof[p] if r["theta_dot_error_final"] is not None), default=None)
        for p in s["profiles"]
    }
    good = all(w is not None and w < ttol for w in worst.values()) and all(not r["failed"] for r in runs)
    top = max((w for w in worst.values() if w is not None), default=None)
    ev = "final |θ̇ − θ_vd(θ)|, worst over starts: " + ", ".join(f"{p} {_fmt(w, '{:.1e}')}" for p, w in worst.items())
    add("3", ev + f" (bound {ttol:g})", good, f"final |θ̇ − θ_vd| ≤ {_fmt(top, '{:.1e}')} (< {ttol:g})")
    # 4 -- λ-switch ablation
    abl = _rows(rows, s["ablation"])
    ref_runs = {r["start"]: r for r in _rows(rows, s["ablation_reference"])}
    pairs = [(a, ref_runs.get(a["start"])) for a in abl]
    good, ev, short = bool(pairs), [], []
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
        short.append(f"→ {a['final_qe_scalar']:+.0f}Î, path {a['path_length']:.1f} vs {r['path_length']:.1f} m")
    add("4", "; ".join(ev) or "no ablation run", good, "; ".join(short) or "no ablation run")
    return out


def _ratio(t, fol, key):
    """``t[key] / max_f f[key]`` (tracking over the worst following variant), ``None`` if a value is missing."""
    vals = [r.get(key) for r in fol]
    if t.get(key) is None or any(v is None for v in vals) or max(vals) <= 0:
        return None
    return t[key] / max(vals)


def _names(labels) -> str:
    return ", ".join(labels)


def claim5_ratios(tracking_row: dict, following_rows: list) -> list[dict]:
    """Claim 5a's table: per error metric, the ratio tracking / worst following variant, whole episode and disturbed."""
    return [
        {
            "metric": label,
            "key": key,
            "invariant": inv,
            "whole": _ratio(tracking_row, following_rows, key),
            "disturbed": _ratio(tracking_row, following_rows, dkey),
        }
        for label, key, dkey, inv in ERROR_METRICS
    ]


def judge_claim5a(tracking_row: dict, following_rows: list, s: dict) -> tuple:
    """``(passed, summary, evidence)`` of claim 5a on one placement of study 1 (also used by the origin check)."""
    table = claim5_ratios(tracking_row, following_rows)
    key, margin, clear = s["judged_metric"], s["invariant_margin"], s["clear_margin"]
    judged = next((m for m in table if m["key"] == key), None)
    label = judged["metric"] if judged else key
    r = judged["whole"] if judged else None
    paper = table[0]["whole"]
    lines = "; ".join(
        f"{m['metric']}{'' if m['invariant'] else ' (origin-dependent)'} {_fmt(m['whole'], '{:.3f}')} | "
        + (_fmt(m["disturbed"], "{:.3f}") if m["whole"] is not None else "metric not available")
        for m in table
    )
    clearly = [m["metric"] for m in table if m["whole"] is not None and m["whole"] > clear]
    not_clearly = [m["metric"] for m in table if m["whole"] is not None and m["whole"] <= clear]
    after = [m["metric"] for m in table if m["disturbed"] is not None and m["disturbed"] <= 1.0]
    missing = [m["key"] for m in table if m["whole"] is None]
    ev = (
        f"judged on {label} ({key}), frame-invariant, over the whole episode: tracking / worst following variant = "
        f"{_fmt(r, '{:.3f}')} (required > {margin:g}, 'larger'). Ratios tracking / worst following, whole episode | from the "
        f"first opening of the disturbance on: {lines}. The paper's wording 'clearly larger' (> {clear:g}×) holds on "
        f"{_names(clearly) or 'no metric'}"
        + (f" and not on {_names(not_clearly)}" if not_clearly else "")
        + (
            f"; from the disturbance on, tracking does not accumulate more than every following variant on {_names(after)}: "
            "its lead over the whole episode comes from its start-up lag (claim 6)"
            if after
            else ""
        )
        + ". ∫‖p_e‖dt depends on where the world origin is (p_e = p − R_e p_d; D4, D6)"
        + (f". Metric not available in these rows: {', '.join(missing)}" if missing else "")
    )
    if r is None:
        return None, f"metric not available: {key} (paper's ∫‖p_e‖ ratio {_fmt(paper, '{:.2f}')})", ev
    summary = f"{key} ratio {r:.2f} (> {margin:g}); paper's > {clear:g}× holds on " + (
        "every metric" if not not_clearly else ("∫‖p_e‖ only" if clearly == [table[0]["metric"]] else f"{len(clearly)} metric(s)")
    )
    if after:
        summary += "; not after the disturbance"
    return r > margin, summary, ev


#: claims of study 1: id -> (title, claim, what it tests)
STUDY1 = {
    "5a": (
        "tracking accumulates a larger error",
        "Under the disturbance pose-tracking accumulates a clearly larger error than every pose-following variant.",
        CONTROLLER,
    ),
    "5b": (
        "following slows down and recovers",
        "The following variants slow down during and after the disturbance (deeper for more conservative profiles) "
        "and converge back to the reference.",
        f"{THETA_LAW}, {CONTROLLER}",
    ),
    "5c": ("tracking keeps θ̇ = 1/T", "Pose-tracking keeps θ̇ = 1/T and has to catch up.", ENV),
    "6": (
        "start-up: tracking lags, following does not",
        "From rest, tracking lags behind its time reference with a visible pose error in the first seconds; "
        "following starts with almost none.",
        f"{CONTROLLER}, {THETA_LAW}, {ENV}",
    ),
}


def check_tracking_vs_following(rows: list, claims: dict | None = None, timing_law: float | None = None) -> list[dict]:
    """Claims 5a, 5b, 5c and 6 on a study-1 run (``timing_law``: the tracking variant's T)."""
    s = settings("tracking-vs-following", claims)
    tr = _rows(rows, s["tracking"])
    fol = {f: _rows(rows, f) for f in s["following"]}
    if not tr or any(not v for v in fol.values()) or any(r["failed"] for r in tr + [r for v in fol.values() for r in v]):
        failed = [f"{r['variant']}: {r['failure']}" for r in rows if r["failed"]]
        ev = f"missing or failed runs: {failed or 'variants missing'}"
        return [claim_row(cid, *STUDY1[cid][:2], ev, False, STUDY1[cid][2], "missing or failed runs") for cid in STUDY1]
    out = []
    add = _adder(out, STUDY1)
    t, f = tr[0], {k: v[0] for k, v in fol.items()}
    # 5a -- the error comparison, on a frame-invariant metric
    passed, summary, ev = judge_claim5a(t, list(f.values()), s)
    add("5a", ev, passed, summary)
    # 5b -- slow-down and recovery
    vmin = [f[k]["theta_dot_min_disturbed"] for k in s["following"]]
    slowed = all(v is not None and v < 0.5 * 0.075 for v in vmin)
    deeper = all(a is not None and b is not None and a > b for a, b in zip(vmin, vmin[1:]))
    recovered = all(
        r["final_position_error"] < s["recovered_tolerance"]
        and r["theta_dot_error_final"] is not None
        and r["theta_dot_error_final"] < s["theta_dot_tolerance"]
        for r in f.values()
    )
    parts = {"slow down": slowed, "more conservative → lower min θ̇": deeper, "converge back": recovered}
    bad = [k for k, v in parts.items() if not v]
    ev = (
        "min θ̇ during/after the window: "
        + " > ".join(f"{k} {_fmt(v, '{:.4f}')}" for k, v in zip(s["following"], vmin))
        + " (nominal 0.075; 'slow down': below half of it); after it: final ‖p_e‖ "
        + ", ".join(f"{k} {r['final_position_error']:.1e}" for k, r in f.items())
        + f" m (< {s['recovered_tolerance']:g}), final |θ̇ − θ_vd| ≤ {max(r['theta_dot_error_final'] for r in f.values()):.1e}; "
        "peak d⊥ in/after the window (no ordering required: the θ window lasts longer for a variant that slows down more): "
        + ", ".join(
            f"{r['variant']} {_fmt(r['max_transverse_distance_window'])}/{_fmt(r['max_transverse_distance_after'])}"
            for r in [t, *f.values()]
        )
        + (f" — failed: {bad}" if bad else "")
    )
    add("5b", ev, not bad, "min θ̇ " + " > ".join(_fmt(v, "{:.4f}") for v in vmin) + ", recovered")
    # 5c -- the clock
    T = timing_law
    constant = T is not None and abs(t["theta_dot_min"] - 1 / T) < 1e-9 and abs(t["theta_dot_max"] - 1 / T) < 1e-9
    ev = (
        f"tracking θ̇ ∈ [{t['theta_dot_min']:.9f}, {t['theta_dot_max']:.9f}], 1/T = {_fmt(None if T is None else 1 / T, '{:.9f}')}: "
        "the env's timing law drives θ, so this holds for any controller"
    )
    add("5c", ev, constant, f"θ̇ = 1/T = {_fmt(None if T is None else 1 / T, '{:.6f}')}")
    # 6 -- from rest
    early = s.get("early_time_label", "the first seconds")
    te = t["max_position_error_early"]
    fe = {k: r["max_position_error_early"] for k, r in f.items()}
    good = te >= s["visible_error"] and all(v <= s["almost_none_ratio"] * te for v in fe.values())
    ev = (
        f"max ‖p_e‖ over {early}: tracking {te:.3g} m (visible: ≥ {s['visible_error']:g}), following "
        + ", ".join(f"{k} {v:.2g}" for k, v in fe.items())
        + f" (≤ {s['almost_none_ratio']:g}× tracking's)"
    )
    add("6", ev, good, f"tracking {te:.2g} m vs following ≤ {max(fe.values()):.2g} m")
    return out


def check(result) -> list[dict]:
    """The claims that apply to ``result``'s scenario kind (empty for ``generic``)."""
    sc = result.scenario
    kind, claims = study_of(sc), claims_of(sc)
    if kind == "stability":
        return check_stability(result.rows, claims)
    if kind == "tracking-vs-following":
        s = settings(kind, claims)
        T = None
        try:
            T = sc.env_kwargs(sc.variant(s["tracking"])).get("timing_law")
        except ValueError:
            pass
        cl = dict(claims)
        cl["early_time_label"] = f"the first {sc.run.early_time:g} s"
        return check_tracking_vs_following(result.rows, cl, T)
    return []


def _order(c):
    cid = str(c["id"])
    design = cid.startswith("D")
    digits = "".join(ch for ch in cid if ch.isdigit())
    return (design, int(digits) if digits else 0, cid)


def ordered(claims: list[dict]) -> list[dict]:
    """Claims 1–6 (5a, 5b, 5c in place of 5), then the design checks D1, D2, …"""
    return sorted(claims, key=_order)


#: the result of a claim whose run was interrupted (or never started because of it): neither PASS nor FAIL
NOT_EVALUATED = "not evaluated (interrupted)"


def not_evaluated(kind: str, ids=()) -> list[dict]:
    """Rows marked ``"interrupted": True`` (``passed`` ``None``) for the claims of a study ``kind``, or design checks ``ids``."""
    table = {"stability": STUDY2, "tracking-vs-following": STUDY1}.get(kind)
    why = "the run was interrupted before these numbers were complete"
    if table is not None:
        rows = [claim_row(cid, t, text, why, None, tests, NOT_EVALUATED) for cid, (t, text, tests) in table.items()]
    else:
        rows = [claim_row(cid, "design check", f"design check {cid}", why, None, CONTROLLER, NOT_EVALUATED) for cid in ids]
    return [{**r, "interrupted": True} for r in rows]


def result_text(c) -> str:
    return NOT_EVALUATED if c.get("interrupted") else {True: "PASS", False: "FAIL", None: "N/A"}[c.get("passed")]


def claims_markdown(claims: list[dict]) -> str:
    """The full table (claims.md): every claim with what it tests, its evidence and its result."""
    rows = [[c["id"], c.get("tests", ""), c["claim"], c["evidence"], result_text(c)] for c in ordered(claims)]
    return markdown_table(["#", "tests", "claim", "evidence", "result"], rows)


def claims_table(claims: list[dict], width: int = 64) -> str:
    """The short terminal table: id, what it tests, result, one-line summary (details in claims.md)."""

    def cut(x):
        return x if len(x) <= width else x[: width - 1] + "…"

    rows = [[c["id"], c.get("title", ""), c.get("tests", ""), result_text(c), cut(c.get("summary", ""))] for c in ordered(claims)]
    return markdown_table(["#", "check", "tests", "result", "summary"], rows)
