"""Design checks on the world frame: the origin sensitivity of the paper's law, the invariance of the local law.

* **origin sensitivity** (:func:`check_origin_sensitivity`, D4): the same problem
  -- a helix, the path-frame force pulse of study 1 and a torque pulse --
  placed at the world origin and moved by ``t``; ``∫d⊥dt`` of each controller in
  both placements. A law whose closed loop is frame-invariant gives the same
  number to round-off (``decoupled-pd``, ``pose-following-local``); the paper's
  law does not, because its error ``q̂ ∘ q̂_d*`` carries the lever arm from the
  origin (:mod:`baselines.pose_following_local`, "Why a variant"). The check
  reports that sensitivity and fails if it leaves the documented band, so it
  cannot grow (or vanish) silently.
* **frame invariance** (:func:`check_frame_invariance`, D5): ``pose-following-local``
  from study 2's four starts (both signs of ``q_e,w``), and the same with the whole
  problem turned and shifted (:mod:`pf_gym.bench.moved`): every frame-invariant
  metric equal to round-off, and every run converged (to ``+Î`` or ``−Î`` as its
  start's sign says).
* **claim 5 at a moved origin** (:func:`check_claim5_moved`, D6): study 1 with the
  whole problem moved by ``t``; claim 5a judged again (:func:`pf_gym.bench.claims.judge_claim5a`).
  The judged metric is frame-invariant, but the two laws compared are not, so the
  ratio moves with the origin; a claim that holds should hold here too. On the
  paper's ``∫‖p_e‖dt`` the comparison flips.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from pf_gym.algebra import quat
from pf_gym.bench import claims as C
from pf_gym.bench.claims import CONTROLLER, claim_row, merged_settings
from pf_gym.bench.episodes import run_batch
from pf_gym.bench.moved import moved_options, moved_reference
from pf_gym.bench.scenarios import cached_reference, load_scenario
from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.model.references import make_reference

#: metrics that do not depend on the world frame (those built on the paper's ``‖p_e‖`` do, ``p_e = p − R_e p_d``:
#: ``int_position_error``, ``final_position_error``, ``theta_converged``); the harness's frame-invariant metrics
#: are added when the rows have them
INVARIANT_METRICS = (
    "int_transverse_distance",
    "max_transverse_distance",
    "int_attitude_error",
    "final_attitude_error",
    "final_qe_scalar",
    "path_length",
    "total_rotation",
    "int_force",
    "int_torque",
    "completion_time",
    "final_theta_dot",
)
OPTIONAL_INVARIANT_METRICS = ("int_cartesian_error", "int_contour_error", "final_cartesian_error", "final_contour_error")

DEFAULTS = {
    "origin_sensitivity": {
        "helix": {"radius": 1.0, "pitch": 0.5, "turns": 2.0},
        "translation": [10.0, -7.0, 3.0],
        "dt": 3e-3,
        "max_time": 40.0,
        "profile": "fast",
        # study 1's path-frame force pulse and a 0.01 N·m torque pulse about the tangent e1
        "disturbance": {
            "type": "pulse",
            "force": [2.8284271247461903, 2.8284271247461903, 0.0],
            "force_frame": "path",
            "torque": [0.01, 0.0, 0.0],
            "torque_frame": "path",
            "theta_window": [0.38, 0.43],
        },
        "metric": "int_transverse_distance",
        "invariant_tolerance": 1e-9,  # relative; measured 2.5e-14 (decoupled-pd), 1e-13 (pose-following-local)
        "paper_band": [0.03, 0.15],  # relative change of the paper's law; measured +9.3 %
    },
    "frame_invariance": {
        "scenario": "stability",  # its plant and starts (variant "fast"), with the params below
        "variant": "fast",
        "params": {"profile": "fast", "lookahead": 0.5},  # the lookahead leaves an O(Δt²) sampled-control floor
        "rotation_axis": [1.0, 2.0, 3.0],
        "rotation_deg": 40.0,
        "translation": [10.0, -7.0, 3.0],
        "tolerance": 1e-9,  # difference of every invariant metric, relative (absolute below 1e-3); measured 2e-12
        "final_tolerance": 1e-3,  # final pose error (m, rad), as claim 1
    },
    "claim5_moved": {
        "scenario": "tracking-vs-following",
        "translation": [10.0, 10.0, 0.0],
    },
}

_HELIX_CACHE: dict = {}


def _settings(name, over):
    return merged_settings(DEFAULTS, name, over)


def _helix(center, kw):
    key = (tuple(center), tuple(sorted(kw.items())))
    if key not in _HELIX_CACHE:
        _HELIX_CACHE[key] = make_reference("helix", center=tuple(center), **kw)
    return _HELIX_CACHE[key]


def _rel(a, b, floor=1e-3):
    """``|a − b| / max(|a|, |b|, floor)``: relative, and absolute (on the scale ``floor``) for values near 0."""
    if a is None or b is None:
        return 0.0 if a is None and b is None else math.inf
    return abs(a - b) / max(abs(a), abs(b), floor)


def _name(factory):
    return getattr(factory, "__name__", type(factory).__name__)


def check_origin_sensitivity(factories: dict, settings=None, cid="D4") -> dict:
    """D4 (module docstring). ``factories`` maps ``pose-following``, ``decoupled-pd``, ``pose-following-local`` to factories."""
    s = _settings("origin_sensitivity", settings)
    metric = s["metric"]
    values, status = {}, {}
    for name, make in factories.items():
        for where, center in (("origin", (0.0, 0.0, 0.0)), ("moved", tuple(s["translation"]))):
            env = PoseFollowingEnv(
                reference=_helix(center, s["helix"]), dt=s["dt"], max_time=s["max_time"], disturbances=[s["disturbance"]]
            )
            r = run_batch(env, make(env, profile=s["profile"]), [{"theta": 0.0}], [0], record_every=0)[0]
            values[name, where] = r.get(metric)
            status[name, where] = r["status"]
    failed = {k: v for k, v in status.items() if v != "completed"}
    change = {n: _rel(values[n, "origin"], values[n, "moved"]) for n in factories}
    signed = {
        n: (values[n, "moved"] - values[n, "origin"]) / values[n, "origin"] if n not in {k[0] for k in failed} else math.nan
        for n in factories
    }
    lo, hi = s["paper_band"]
    tol = s["invariant_tolerance"]
    parts = {
        "pose-following in the documented band": lo <= change.get("pose-following", math.nan) <= hi,
        "decoupled-pd invariant": change.get("decoupled-pd", math.inf) <= tol,
        "pose-following-local invariant": change.get("pose-following-local", math.inf) <= tol,
    }
    bad = [k for k, v in parts.items() if not v]
    evidence = (
        f"helix {s['helix']} about world z, at the origin and moved by {s['translation']} m "
        f"(make_reference('helix', center=...)); from rest at θ0, profile {s['profile']!r}, Δt = {s['dt']:g} s; pulse "
        f"{s['disturbance']['force']} N ({s['disturbance']['force_frame']} frame) + {s['disturbance']['torque']} N·m "
        f"({s['disturbance']['torque_frame']} frame) while θ ∈ {tuple(s['disturbance']['theta_window'])}. {metric}: "
        + "; ".join(
            f"{n} {values[n, 'origin']:.6g} at the origin vs {values[n, 'moved']:.6g} moved ({signed[n]:+.2e})" for n in factories
        )
        + f". Required: the paper's law within [{lo:g}, {hi:g}] (it depends on the origin, documented), the others ≤ {tol:g}"
        + (f"; runs not completed: {failed}" if failed else "")
        + (f" — failed: {bad}" if bad else "")
    )
    pf = signed.get("pose-following", math.nan)
    others = max((abs(v) for k, v in signed.items() if k != "pose-following"), default=math.nan)
    summary = f"∫d⊥dt moved vs origin: paper's law {pf:+.1%}, invariant laws ≤ {others:.0e}"
    return claim_row(
        cid,
        "origin sensitivity (reported)",
        "The paper's law depends on where the world origin is (reported, within its documented band); "
        "decoupled-pd and pose-following-local do not.",
        evidence,
        not bad and not failed,
        CONTROLLER,
        summary,
    )


def check_frame_invariance(factory, settings=None, cid="D5") -> dict:
    """D5 (module docstring): ``factory`` (the ``pose-following-local`` role) on study 2, in place and moved."""
    s = _settings("frame_invariance", settings)
    sc = load_scenario(s["scenario"])
    v = sc.variant(s["variant"])
    g = quat.from_axis_angle(np.asarray(s["rotation_axis"], dtype=float), math.radians(s["rotation_deg"]))
    t = s["translation"]
    ref0 = cached_reference(sc.env_kwargs(v).get("reference", "spatial"))
    names = [n for n, _ in sc.episodes(v)]
    opts0 = [sc.start(n).options(ref0) for n in names]
    rows = {}
    for where, ref, opts in (
        ("in place", ref0, opts0),
        ("moved", moved_reference(ref0, g, t), [moved_options(o, g, t) for o in opts0]),
    ):
        kw = sc.env_kwargs(v)
        kw["reference"] = ref
        env = PoseFollowingEnv(**kw)
        rows[where] = run_batch(env, factory(env, **copy.deepcopy(s["params"])), opts, [sc.run.seed] * len(opts), record_every=0)
    a, b = rows["in place"], rows["moved"]
    keys = list(INVARIANT_METRICS) + [k for k in OPTIONAL_INVARIANT_METRICS if k in a[0]]
    diff = max((_rel(x.get(k), y.get(k)) for x, y in zip(a, b) for k in keys), default=0.0)
    ftol = s["final_tolerance"]
    conv = []
    for n, r in zip(names, a):
        ok = (
            not r["failed"]
            and r["final_position_error"] < ftol
            and r["final_attitude_error"] < ftol
            and abs(abs(r["final_qe_scalar"]) - 1.0) < ftol
            and math.copysign(1.0, r["final_qe_scalar"]) == math.copysign(1.0, r["start_qe_scalar"])
        )
        conv.append((n, ok, r))
    failed = [r["failure"] for r in a + b if r["failed"]]
    passed = diff <= s["tolerance"] and all(ok for _, ok, _ in conv) and not failed
    evidence = (
        f"{_name(factory)} with params {s['params']} on the plant of scenario {sc.name!r} (variant {v.name!r}), starts {names}; the whole problem "
        f"turned by {s['rotation_deg']:g}° about {s['rotation_axis']} and shifted by {t} m (reference, starts; body-frame ω, θ, θ̇ "
        f"unchanged). Largest relative difference over {len(keys)} frame-invariant metrics ({', '.join(keys)}): {diff:.1e} "
        f"(≤ {s['tolerance']:g}). In place: "
        + "; ".join(
            f"{n} q_e,w(0) {r['start_qe_scalar']:+.3f} → {r['final_qe_scalar']:+.4f}, final ‖p_e‖ {r['final_position_error']:.1e} m, "
            f"φ_e {r['final_attitude_error']:.1e} rad" + ("" if ok else " ✗")
            for n, ok, r in conv
        )
        + f" (converged: < {ftol:g} and to the equilibrium of the start's sign)"
        + (f"; failed runs: {failed}" if failed else "")
    )
    summary = f"moved − in place: ≤ {diff:.0e} relative; {sum(ok for _, ok, _ in conv)}/{len(conv)} starts converge (±Î)"
    return claim_row(
        cid,
        "local law: frame-invariant, converges",
        "pose-following-local gives the same results when the whole problem is turned and moved, and converges from "
        "study 2's starts (both signs of q_e,w).",
        evidence,
        passed,
        CONTROLLER,
        summary,
    )


def check_claim5_moved(factories: dict, settings=None, cid="D6") -> dict:
    """D6 (module docstring). ``factories`` maps the study's controller specs (roles) to factories."""
    s = _settings("claim5_moved", settings)
    sc = load_scenario(s["scenario"])
    cs = C.settings(sc.kind, sc.claims)
    t = s["translation"]
    ref0 = cached_reference(sc.env["reference"])
    ref = moved_reference(ref0, None, t)
    rows = {}
    for v in sc.variants:
        kw = sc.env_kwargs(v)
        kw["reference"] = ref
        env = PoseFollowingEnv(**kw)
        eps = sc.episodes(v)
        opts = [moved_options(sc.start(n).options(ref0), None, t) for n, _ in eps]
        rows[v.name] = run_batch(
            env,
            factories[v.controller](env, **copy.deepcopy(v.params)),
            opts,
            [seed for _, seed in eps],
            record_every=0,
            early_time=sc.run.early_time,
            convergence_threshold=sc.run.convergence_threshold,
        )[0]
    failed = [f"{k}: {r['failure']}" for k, r in rows.items() if r["failed"]]
    passed, summary, ev = C.judge_claim5a(rows[cs["tracking"]], [rows[k] for k in cs["following"]], cs)
    paper = C.claim5_ratios(rows[cs["tracking"]], [rows[k] for k in cs["following"]])[0]["whole"]
    judged = summary.split(";")[0] if passed is not None else "metric not available"
    summary = f"{judged}; ∫‖p_e‖ ratio {paper:.2f} (flips below 1)" if paper < 1 else f"{judged}; ∫‖p_e‖ ratio {paper:.2f}"
    return claim_row(
        cid,
        "claim 5a, world origin moved",
        f"Claim 5a holds with study 1 moved by {t} m (the metric is frame-invariant, the controllers are not).",
        f"scenario {sc.name!r} with the reference and starts moved by {t} m: "
        + ev
        + (f"; failed runs: {failed}" if failed else ""),
        None if passed is None else (passed and not failed),
        CONTROLLER,
        summary,
    )
