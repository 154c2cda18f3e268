"""Design checks: properties of the controllers themselves, which the paper's six claims cannot see.

The claims (:mod:`pf_gym.bench.claims`) look at end states and integrals of the
paper's studies, whose plant has ``J = 0.01 I``; a law with the drift's sign
flipped, the printed conjugates of eq. (7d) or a log off by a factor of 2 still
passes them. These checks test what the laws are designed to do:

* **closed-loop error dynamics** (:func:`check_error_dynamics`): along closed-loop
  runs of study 2's starts on an anisotropic plant (scenario
  ``anisotropic-stability``), the finite-difference derivative of the twist error
  must equal the designed feedback::

      (ω̂_e(t_{k+1}) − ω̂_e(t_k)) / Δt  =  ½ (D(t_k) + D(t_{k+1})) + O(Δt²),
      D = −2 k̂p ⊙ ln(λ q̂_e) − k̂v ⊙ ω̂_e                      (Theorems 1–2, eqs. 7–10)

  with the lookahead option (the law is evaluated mid-period, so the held action
  realises the design at the midpoint; without it the residual is ``O(Δt)``). The
  error is the one the law is built on: ``q̂ ∘ q̂_d*`` (eq. 6) for the paper's law,
  ``q̂_d* ∘ q̂`` for ``pose-following-local``; both are computed here from the
  state and the reference table with :mod:`pf_gym.algebra.dq`, not by the
  controller. Periods whose θ range touches the table interval holding a spline
  knot are excluded (there the table's ``ω_d′`` changes within one grid
  interval, :mod:`pf_gym.model.references.table`). The residual is relative:
  the largest ``‖·‖∞`` over the run divided by the largest ``‖D‖∞``.
* **designed convergence of pose-tracking** (:func:`check_tracking_convergence`):
  near the reference, ``ξ = 2 ln q̂_e`` obeys ``ξ̈ = −k_p ξ − k_v ξ̇``, so from a
  perturbed start the error decays with the roots of ``s² + k_v s + k_p``. The
  poles are fitted (Prony: ``ξ_{k+2} = a1 ξ_{k+1} + a2 ξ_k`` by least squares, for
  the rotational and the translational components) to the difference between a
  perturbed and a nominal run, and compared with the designed ones.

The designed gains are the *declared* ones (the variant's ``kp``, ``kv``, default
the paper's 3), never read back from the controller. Every check takes a
controller factory ``factory(env, **params)`` (a class, a function, or a
built-in name), so a user's port of a law can be checked the same way
(:func:`design_checks`). Thresholds are in :data:`DEFAULTS`, with the
measurements they rest on.
"""

from __future__ import annotations

import copy
import time

import numpy as np
from gymnasium.utils import seeding

import baselines
from baselines.base import dual_gain
from pf_gym.algebra import dq, quat
from pf_gym.bench import invariance
from pf_gym.bench.claims import CONTROLLER, claim_row, merged_settings
from pf_gym.bench.predictor import Predictor
from pf_gym.bench.scenarios import load_scenario
from pf_gym.envs import kernel as K
from pf_gym.envs.simulator import Batch
from pf_gym.model.dynamics import THETA, THETA_DOT, P, Q, V, W
from pf_gym.model.references import table as T

#: which error a law is built on: the paper's ``q̂ ∘ q̂_d*`` ("world") or ``q̂_d* ∘ q̂`` ("reference")
ERROR_OF = {"pose-following": "world", "pose-tracking": "world", "pose-following-local": "reference"}

DEFAULTS = {
    "error_dynamics": {
        "scenario": "anisotropic-stability",
        "duration": 2.5,  # s from each start: θ̇ rises to 0.069, the attitude errors are still large
        # measured on this scenario (lookahead 0.5, Δt = 1 ms): 7.7e-6 (pose-following), 8.7e-6 (pose-following-local);
        # O(Δt²): 3.1e-5 / 3.5e-5 at 2 ms, 1.9e-6 / 2.2e-6 at 0.5 ms; without the lookahead O(Δt): 2.5e-3 at 1 ms.
        # The known breaks of the law give 0.24 to 1.2 (tests/test_mutations.py).
        "threshold": 5e-5,
    },
    "tracking_convergence": {
        "scenario": "tracking-convergence",
        "duration": 12.0,  # s (θ reaches 0.83 of 1)
        "window": [1e-7, 1e-2],  # fit where ‖δξ‖ / ‖δξ(0)‖ lies in this range (linear regime, above round-off)
        "sample_every": 0.03,  # s between the samples of the fit
        # measured at Δt = 3 ms: fitted decay rates 1.5045 (rotation) and 1.5040 (translation) vs 1.5 designed
        # (+0.30 %, +0.27 %; poles within 0.26 % of |s|): the sample-and-hold's O(Δt) shift (+0.10 % at 1 ms,
        # +0.01 % with the lookahead at 3 ms). Gains 1 give 0.49 /s; k_p = 4 the same rate with poles 27 % away.
        "tolerance": 0.02,
    },
}


def _settings(name: str, over: dict | None = None) -> dict:
    return merged_settings(DEFAULTS, name, over)


def resolve_factory(factory):
    """A controller factory ``f(env, **params)`` from a built-in name, a class or a callable."""
    if isinstance(factory, str):
        if factory not in baselines.REGISTRY:
            raise ValueError(f"unknown controller {factory!r}; expected one of {sorted(baselines.REGISTRY)} or a factory")
        return baselines.REGISTRY[factory]
    if not callable(factory):
        raise ValueError(f"a controller factory must be callable as factory(env, **params), got {factory!r}")
    return factory


# --------------------------------------------------------------------------- closed-loop runs
def rollout(env, controller, options: list, steps: int, seed: int = 0):
    """States ``X (steps + 1, N, 15)`` of ``N`` closed-loop runs of ``steps`` periods, and failures.

    The env's own compiled step (:class:`~pf_gym.envs.simulator.Batch`), batched
    ``predict``; ``failures`` maps a run's index to the reason it stopped early
    (diverged, non-finite action, controller exception). A stopped run's later
    rows repeat its last state.
    """
    cfg = env.config
    n = len(options)
    b = Batch(cfg, n)
    b.reset_rows(range(n), [seeding.np_random(seed)[0] for _ in range(n)], list(options))
    if hasattr(controller, "reset"):
        controller.reset()
    pred = Predictor(controller, n)
    X = np.empty((steps + 1, n, b.x.shape[1]))
    X[0] = b.x
    active = np.ones(n, dtype=bool)
    failures: dict = {}
    for k in range(steps):
        acts, errors = pred(b.obs, active, np.flatnonzero(active).tolist())
        for i, msg in errors.items():
            failures.setdefault(int(i), msg)
            active[int(i)] = False
        acts[~active] = 0.0
        b.step(acts)
        for i in np.flatnonzero(active & (b.aux[:, K.A_FAIL] > 0)):
            failures[int(i)] = K.FAILURES[int(b.aux[i, K.A_FAIL])]
            active[i] = False
        X[k + 1] = np.where(active[:, None], b.x, X[k])
    return X, failures


def errors(X, table, kind: str):
    """``(q̂, ω̂)`` error pairs of states ``X (..., 15)`` against the reference table: the law's own error.

    ``kind = "world"``: ``q̂_e = q̂ ∘ q̂_d*``, ``ω̂_e = ω̂ − θ̇ Ad_{q̂_e} ω̂_d`` (eqs. 6, 15b);
    ``"reference"``: ``q̂_l = q̂_d* ∘ q̂``, ``ω̂_l = Ad_{q̂_d*}(ω̂ − θ̇ ω̂_d)``
    (:mod:`baselines.pose_following_local`). ``ω̂`` is the inertial twist (eq. 12b).
    """
    r = table.evaluate(X[..., THETA])
    pd, dpd, qd, wd = r[..., T.P : T.P + 3], r[..., T.DP : T.DP + 3], r[..., T.Q : T.Q + 4], r[..., T.W : T.W + 3]
    thd = X[..., THETA_DOT, None]
    qh = dq.from_pose(X[..., P], X[..., Q])
    qdh = dq.from_pose(pd, qd)
    tw = dq.twist(X[..., P], X[..., V], quat.rotate(X[..., Q], X[..., W]))
    twd = dq.twist(pd, dpd, wd)
    if kind == "world":
        qe = dq.mul(qh, dq.conj(qdh))
        return qe, tw - thd * dq.Ad(qe, twd)
    if kind == "reference":
        return dq.mul(dq.conj(qdh), qh), dq.Ad(dq.conj(qdh), tw - thd * twd)
    raise ValueError(f"error kind must be 'world' or 'reference', got {kind!r}")


def designed_feedback(qe, we, kp, kv):
    """``−2 k̂p ⊙ ln(λ q̂_e) − k̂v ⊙ ω̂_e`` with ``λ`` the sign of the scalar part (eq. 10; ``+1`` at 0)."""
    lam = np.where(qe[..., :1] >= 0.0, 1.0, -1.0)
    return -2.0 * dq.gain(kp, dq.log(lam * qe)) - dq.gain(kv, we)


def knot_periods(theta, reference, table):
    """``(K, N)`` mask of the periods whose θ range touches a table interval that holds an interior spline knot."""
    bp = np.asarray(reference.path.breakpoints, dtype=float)
    bp = bp[(bp > table.theta0) & (bp < table.thetaf)]
    lo = np.floor((np.minimum(theta[1:], theta[:-1]) - table.theta0) / table.h)
    hi = np.floor((np.maximum(theta[1:], theta[:-1]) - table.theta0) / table.h)
    mask = np.zeros(lo.shape, dtype=bool)
    for u in (bp - table.theta0) / table.h:
        for idx in {np.floor(u), np.ceil(u) - 1}:  # a knot on a node touches both neighbouring intervals
            mask |= (lo <= idx) & (hi >= idx)
    return mask


def _gains(params):
    return dual_gain(params.get("kp", 3.0), "kp"), dual_gain(params.get("kv", 3.0), "kv")


# --------------------------------------------------------------------------- (a) error dynamics
def check_error_dynamics(factory=None, *, variant: str = "pose-following", error: str | None = None, settings=None, cid="D1"):
    """The closed-loop error-dynamics check (module docstring) of one variant of the ``anisotropic-stability`` scenario.

    ``factory`` replaces the variant's built-in controller (called with the
    variant's params); ``error`` is the error the law is built on (default:
    :data:`ERROR_OF` of the variant's controller).
    """
    s = _settings("error_dynamics", settings)
    sc = load_scenario(s["scenario"])
    v = sc.variant(variant)
    kind = error or ERROR_OF.get(v.controller, "world")
    make = resolve_factory(v.controller if factory is None else factory)
    env = sc.make_env(v)
    cfg = env.config
    ref = cfg.reference
    ctrl = make(env, **copy.deepcopy(v.params))
    opts = [sc.start(n).options(ref) for n, _ in sc.episodes(v)]
    steps = int(round(s["duration"] / cfg.dt))
    X, failures = rollout(env, ctrl, opts, steps, seed=sc.run.seed)
    kp, kv = _gains(v.params)
    qe, we = errors(X, cfg.table, kind)
    D = designed_feedback(qe, we, kp, kv)
    res = np.abs((we[1:] - we[:-1]) / cfg.dt - 0.5 * (D[1:] + D[:-1])).max(axis=-1)
    knots = knot_periods(X[..., THETA], ref, cfg.table)
    res[knots] = 0.0
    rel = res.max(axis=0) / np.abs(D).max(axis=(0, 2))
    names = [n for n, _ in sc.episodes(v)]
    worst = int(np.argmax(rel))
    neg = [n for n, q in zip(names, qe[0, :, 0]) if q < 0]
    thr = s["threshold"]
    passed = not failures and bool(np.all(rel <= thr))
    label = "q̂ ∘ q̂_d*" if kind == "world" else "q̂_d* ∘ q̂"
    j = cfg.inertia
    evidence = (
        f"{v.controller} ({v.label or v.name}; error {label}) on scenario {sc.name!r}: J with off-diagonal terms, "
        f"condition number {np.linalg.cond(j):.2f}; starts {names} (q_e,w(0) < 0: {neg}), {s['duration']:g} s each at "
        f"Δt = {cfg.dt:g} s, params {v.params}. Relative residual max‖Δω̂/Δt − ½(D_k + D_k+1)‖∞ / max‖D‖∞ per start: "
        + ", ".join(f"{n} {r:.1e}" for n, r in zip(names, rel))
        + f" (threshold {thr:g}); {int(knots.sum())} of {knots.size} periods at spline knots excluded"
        + (f"; runs stopped: {failures}" if failures else "")
    )
    summary = f"residual {rel[worst]:.1e} {'≤' if rel[worst] <= thr else '>'} {thr:g} (worst: start {names[worst]})" + (
        " — runs stopped" if failures else ""
    )
    return claim_row(
        cid,
        f"error dynamics: {v.controller}, aniso. J",
        f"{v.controller} realises its designed error dynamics ω̂̇ = −2k̂p⊙ln(λq̂) − k̂v⊙ω̂ (error {label}) on an anisotropic plant",
        evidence,
        passed,
        CONTROLLER,
        summary,
    )


# --------------------------------------------------------------------------- (b) tracking convergence
def fit_poles(xi, dt):
    """Continuous-time poles ``s`` of ``x_{k+2} = a1 x_{k+1} + a2 x_k`` fitted to samples ``xi (K, m)`` with step ``dt``.

    Least squares over all components jointly, each step weighted by ``1/‖x_k‖``
    (the error decays by orders of magnitude over the window).
    """
    w = 1.0 / np.maximum(np.linalg.norm(xi[:-2], axis=1), 1e-300)
    A = np.stack([xi[1:-1], xi[:-2]], axis=-1) * w[:, None, None]
    y = xi[2:] * w[:, None]
    (a1, a2), *_ = np.linalg.lstsq(A.reshape(-1, 2), y.reshape(-1), rcond=None)
    z = np.roots([1.0, -a1, -a2]).astype(complex)
    return np.sort_complex(np.log(z) / dt)


def designed_poles(kp: float, kv: float):
    """Roots of ``s² + k_v s + k_p`` (the linearised designed loop ``ξ̈ = −k_p ξ − k_v ξ̇``)."""
    return np.sort_complex(np.roots([1.0, kv, kp]).astype(complex))


def check_tracking_convergence(factory=None, *, variant: str = "tracking", settings=None, cid="D3"):
    """The designed-convergence check (module docstring) of the pose-tracking variant of ``tracking-convergence``."""
    s = _settings("tracking_convergence", settings)
    sc = load_scenario(s["scenario"])
    v = sc.variant(variant)
    make = resolve_factory(v.controller if factory is None else factory)
    env = sc.make_env(v)
    cfg = env.config
    ctrl = make(env, **copy.deepcopy(v.params))
    ref = cfg.reference
    opts = [sc.start(n).options(ref) for n in ("perturbed", "nominal")]
    steps = int(round(s["duration"] / cfg.dt))
    X, failures = rollout(env, ctrl, opts, steps, seed=sc.run.seed)
    qe, _ = errors(X, cfg.table, ERROR_OF.get(v.controller, "world"))
    lam = np.where(qe[..., :1] >= 0.0, 1.0, -1.0)
    L = 2.0 * dq.log(lam * qe)
    dxi = L[:, 0] - L[:, 1]  # perturbed − nominal: the common sampled-control floor cancels
    nrm = np.linalg.norm(dxi, axis=1)
    lo, hi = s["window"]
    inside = np.flatnonzero((nrm <= hi * nrm[0]) & (nrm >= lo * nrm[0]))
    kp, kv = _gains(v.params)
    stride = max(1, int(round(s["sample_every"] / cfg.dt)))
    tol = s["tolerance"]
    parts, ok = [], not failures
    rate_fit, pole_dev = None, 0.0
    if inside.size < 6 * stride:
        ok = False
        parts.append(
            f"‖δξ‖ did not decay through [{lo:g}, {hi:g}] × ‖δξ(0)‖ within {s['duration']:g} s (final {nrm[-1] / nrm[0]:.1e})"
        )
    else:
        seg = slice(inside[0], inside[-1] + 1, stride)
        t0, t1 = inside[0] * cfg.dt, inside[-1] * cfg.dt
        for group, sl, kpi, kvi in (("rotation", slice(1, 4), kp[1], kv[1]), ("translation", slice(5, 8), kp[5], kv[5])):
            sf = fit_poles(dxi[seg, sl], stride * cfg.dt)
            sd = designed_poles(kpi, kvi)
            rate, rate_d = -sf.real.max(), -sd.real.max()
            dev = np.abs(sf - sd).max() / np.abs(sd).max()
            good = abs(rate / rate_d - 1.0) <= tol and dev <= tol
            ok &= bool(good)
            rate_fit = rate if rate_fit is None else min(rate_fit, rate)
            pole_dev = max(pole_dev, dev)
            parts.append(
                f"{group}: fitted poles {', '.join(f'{z.real:.4f}{z.imag:+.4f}i' for z in sf)} vs designed "
                f"{', '.join(f'{z.real:.4f}{z.imag:+.4f}i' for z in sd)} (k_p = {kpi:g}, k_v = {kvi:g}); decay rate "
                f"{rate:.4f} vs {rate_d:.4f} /s ({100 * (rate / rate_d - 1):+.2f} %), pole error {100 * dev:.2f} % of |s|"
            )
        parts.insert(0, f"fit over t ∈ [{t0:.2f}, {t1:.2f}] s, ‖δξ‖ from {nrm[inside[0]]:.1e} to {nrm[inside[-1]]:.1e}")
    rd = -designed_poles(kp[1], kv[1]).real.max()
    evidence = (
        f"{v.controller} on scenario {sc.name!r} (Δt = {cfg.dt:g} s, no disturbance), declared gains kp = {v.params.get('kp', 3.0)}, "
        f"kv = {v.params.get('kv', 3.0)}; δξ = 2 ln q̂_e(perturbed) − 2 ln q̂_e(nominal), ‖δξ(0)‖ = {nrm[0]:.3g}; "
        + "; ".join(parts)
        + f" (tolerance {100 * tol:g} %)"
        + (f"; runs stopped: {failures}" if failures else "")
    )
    summary = (
        f"decay rate {rate_fit:.3f} /s vs designed {rd:.3f} ± {100 * tol:g} %; poles within {100 * pole_dev:.2g} %"
        if rate_fit is not None
        else "no decay fitted"
    )
    return claim_row(
        cid,
        "tracking converges at its designed rate",
        "Pose-tracking converges at the rate its gains design (perturbed start, no disturbance).",
        evidence,
        ok,
        CONTROLLER,
        summary,
    )


# --------------------------------------------------------------------------- all of them
#: the roles the design checks exercise, and the built-in each defaults to
ROLES = ("pose-following", "pose-following-local", "pose-tracking", "decoupled-pd")
#: the ids of the design checks, in the order :func:`design_checks` runs them
CHECK_IDS = ("D1", "D2", "D3", "D4", "D5", "D6")


def design_checks(controllers: dict | None = None, settings: dict | None = None, only=None) -> list[dict]:
    """Run the design checks D1–D6; ``controllers`` maps roles (:data:`ROLES`) to factories replacing the built-ins.

    ``settings`` maps check names (``error_dynamics``, ``tracking_convergence``,
    ``origin_sensitivity``, ``frame_invariance``, ``claim5_moved``) to overrides of their settings
    (e.g. shorter durations); ``only`` restricts to some check ids. Each row
    has ``id, claim, tests, summary, evidence, passed`` and ``seconds``.
    """
    ctl = dict(controllers or {})
    bad = sorted(set(ctl) - set(ROLES))
    if bad:
        raise ValueError(f"unknown controller role(s) {bad}; expected some of {list(ROLES)}")
    f = {r: resolve_factory(ctl.get(r, r)) for r in ROLES}
    ov = dict(settings or {})
    known = set(DEFAULTS) | set(invariance.DEFAULTS)
    bad = sorted(set(ov) - known)
    if bad:
        raise ValueError(f"unknown check name(s) {bad} in settings; expected some of {sorted(known)}")
    jobs = {
        "D1": lambda: check_error_dynamics(
            f["pose-following"], variant="pose-following", settings=ov.get("error_dynamics"), cid="D1"
        ),
        "D2": lambda: check_error_dynamics(
            f["pose-following-local"], variant="pose-following-local", settings=ov.get("error_dynamics"), cid="D2"
        ),
        "D3": lambda: check_tracking_convergence(f["pose-tracking"], settings=ov.get("tracking_convergence"), cid="D3"),
        "D4": lambda: invariance.check_origin_sensitivity(
            {k: f[k] for k in ("pose-following", "decoupled-pd", "pose-following-local")}, ov.get("origin_sensitivity"), cid="D4"
        ),
        "D5": lambda: invariance.check_frame_invariance(f["pose-following-local"], ov.get("frame_invariance"), cid="D5"),
        "D6": lambda: invariance.check_claim5_moved(f, ov.get("claim5_moved"), cid="D6"),
    }
    if only is not None and not set(only) <= set(jobs):
        raise ValueError(f"unknown check id(s) {sorted(set(only) - set(jobs))}; expected some of {list(jobs)}")
    for name, over in ov.items():  # validate every override before any check runs
        merged_settings(DEFAULTS if name in DEFAULTS else invariance.DEFAULTS, name, over)
    out = []
    for cid, job in jobs.items():
        if only is not None and cid not in only:
            continue
        t0 = time.perf_counter()
        try:
            row = job()
        except Exception as e:  # a controller that cannot be built or run fails its check, not the others
            row = claim_row(
                cid, "error", f"design check {cid} could not run", f"{type(e).__name__}: {e}", False, CONTROLLER, str(e)
            )
        row["seconds"] = round(time.perf_counter() - t0, 3)
        out.append(row)
    return out
