"""θ-policies on the suite's tasks: the env keywords of a task, the hand-designed speed laws to beat, paired statistics.

* :func:`theta_env_kwargs` -- ``ThetaPolicy-v0`` keywords that put the env on a
  task's plant, disturbances and start (what ``experiments/train_theta_policy.py
  --task`` trains on and ``experiments/hyperparams.yml`` spells out);
* :class:`TimeOptimalFraction` -- the curvature-aware hand law: the θ-profile
  ``θ_vd(θ) = max(v_floor, c·θ̇*(θ))`` with ``θ̇*`` the task's time-optimal profile
  (:func:`pf_gym.model.time_optimal.time_optimal`), driven by Theorem 2's law;
* :func:`run_variants` -- episodes of named controllers on a task's seeds in the
  harness (common random numbers: every controller meets the same starts and
  disturbance draws seed for seed);
* :func:`paired_summary` -- the mean and 95 % CI of per-seed differences.
"""

from __future__ import annotations

import numpy as np

from baselines.profiles import Profile
from pf_gym.bench.run.scenario import cached_reference
from pf_gym.bench.suite.catalog import Task, load_task
from pf_gym.envs.config import TaskConfig
from pf_gym.stats import summarize

#: keywords of a task's [env] that ThetaPolicy-v0 takes itself (the rest go to its plant_options)
OWN = ("reference", "dt", "max_time", "disturbances", "mass", "inertia")


def theta_env_kwargs(task) -> dict:
    """``ThetaPolicy-v0`` keywords for ``task`` (a :class:`~pf_gym.bench.suite.catalog.Task` or its name).

    The task's ``[env]`` (plant, limits, tube, arrival radius, disturbances) and
    its one start: a ``random_start`` table, or at rest on the path at ``θ0``.
    A task with several starts, or a start at another θ, is a ``ValueError``.
    """
    t = task if isinstance(task, Task) else load_task(task)
    env = dict(t.scenario.env)
    starts = t.scenario.starts
    if len(starts) != 1:
        raise ValueError(f"task {t.name!r} has {len(starts)} starts; a θ-policy env takes one")
    spec = starts[0].spec
    ref = cached_reference(env.get("reference", "spatial"))
    extra = sorted(set(spec) - {"name", "theta", "random_start", "seeds"})
    if extra or ("random_start" not in spec and float(spec.get("theta", ref.theta0)) != ref.theta0):
        raise ValueError(f"task {t.name!r}: its start {spec} is neither a random_start table nor at rest at θ0")
    out = {k: env[k] for k in OWN if k in env}
    out.setdefault("disturbances", [])
    out["random_start"] = dict(spec["random_start"]) if "random_start" in spec else False
    out["plant_options"] = {k: v for k, v in env.items() if k not in OWN and k != "pace"}  # pace: a setting, not the plant
    return out


def task_plant(task):
    """The nominal :class:`~pf_gym.model.plant.Plant` of a task's ``[env]``."""
    t = task if isinstance(task, Task) else load_task(task)
    kw = dict(t.scenario.env)
    kw["reference"] = cached_reference(kw.get("reference", "spatial"))
    return TaskConfig(**kw).plant


class TimeOptimalFraction(Profile):
    """``θ_vd(θ) = max(v_floor, c · θ̇*(θ))``: a fraction ``c`` of the time-optimal speed profile (a θ-profile).

    ``θ̇*`` is linear between the nodes of the profile's grid, so ``θ_vd′`` is the
    slope of the segment (0 where the floor holds); Theorem 2's law
    ``U_θ = −kθ(θ̇ − θ_vd(θ)) + θ̇ θ_vd′(θ)`` then tracks it. The floor keeps
    ``θ_vd > 0`` (Theorem 1 needs ``θ̇ > 0``), which matters at the start: the
    profile starts from rest, ``θ̇*(θ0) = 0``.
    """

    depends_on = "theta"

    def __init__(self, profile, factor: float, v_floor: float = 0.01):
        if not (np.isfinite(factor) and factor > 0 and np.isfinite(v_floor) and v_floor > 0):
            raise ValueError(f"factor and v_floor must be positive numbers, got {factor!r}, {v_floor!r}")
        self.factor, self.v_floor = float(factor), float(v_floor)
        self.grid = np.asarray(profile.theta, dtype=np.float64)
        self.values = self.factor * np.asarray(profile.theta_dot, dtype=np.float64)
        self.slopes = np.diff(self.values) / np.diff(self.grid)

    def value(self, arg):
        return np.maximum(self.v_floor, np.interp(np.asarray(arg, dtype=np.float64), self.grid, self.values))

    def derivative(self, arg):
        a = np.asarray(arg, dtype=np.float64)
        i = np.clip(np.searchsorted(self.grid, a, side="right") - 1, 0, self.slopes.size - 1)
        inside = (a >= self.grid[0]) & (a < self.grid[-1])
        raw = np.interp(a, self.grid, self.values)
        return np.where(inside & (raw > self.v_floor), self.slopes[i], 0.0)

    def __repr__(self):
        return f"TimeOptimalFraction(factor={self.factor}, v_floor={self.v_floor})"


def curvature_aware(env, factor: float, v_floor: float = 0.01, **law):
    """The pose-following law (eqs. 8–10) with :class:`TimeOptimalFraction` of the env's plant as its profile."""
    import baselines
    from pf_gym.envs import plant_of, rules_of
    from pf_gym.model.time_optimal import time_optimal

    plant = plant_of(env)
    prof = time_optimal(plant, theta_end=rules_of(env).theta_end(plant.reference))
    return baselines.make("pose-following", env, profile=TimeOptimalFraction(prof, factor, v_floor), **law)


def run_variants(task, variants: dict, split: str = "test", seeds: int | None = None) -> dict:
    """``{name: [row, ...]}`` (rows in seed order) of ``variants`` ``{name: (controller, params)}`` on ``task``'s seeds.

    ``controller`` is a harness spec or a factory ``factory(env, **params)``.
    """
    from pf_gym.bench.run.runner import run_scenario

    t = task if isinstance(task, Task) else load_task(task)
    tables = [{"name": n, "controller": c, "params": dict(p)} for n, (c, p) in variants.items()]
    res = run_scenario(t.make_scenario(split, seeds, variants=tables), progress=False)
    out: dict = {n: [] for n in variants}
    for r in sorted(res.rows, key=lambda r: (r["variant"], r["seed"])):
        out[r["variant"]].append(r)
    return out


def paired_summary(a, b) -> dict:
    """Mean and 95 % Student-t CI of ``a − b`` over paired samples (paired t interval)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired samples must be two 1-D arrays of one length, got {a.shape} and {b.shape}")
    s = summarize(a - b)
    return {"mean": s["mean"], "ci95_low": s["ci95_low"], "ci95_high": s["ci95_high"], "n": int(a.size)}


#: the built-in velocity profiles (baselines.profiles.PRESETS), each with the pose-following law
BUILTIN_PROFILES = ("slow", "fast", "sinusoidal", "progressive", "medium", "conservative")
LEARNED, BEST_CONSTANT, CURVATURE_AWARE, BOUND = "learned-theta", "best-constant", "curvature-aware", "time-optimal-bound"


def _mean_score(rows) -> float:
    return float(np.mean([r["score"] for r in rows]))


def sweep(task, make, values, seeds: int) -> tuple:
    """``(best value, {value: mean score})`` of the variants ``make(value) -> (controller, params)`` on the first
    ``seeds`` training seeds (lowest mean score; ties go to the first value)."""
    vs = [float(v) for v in values]
    res = run_variants(task, {f"v{i}": make(v) for i, v in enumerate(vs)}, split="train", seeds=seeds)
    means = {v: _mean_score(res[f"v{i}"]) for i, v in enumerate(vs)}
    return min(vs, key=lambda v: means[v]), means


def refine(task, make, lo: float, hi: float, n: int, n_fine: int, seeds: int) -> tuple:
    """A sweep of ``n`` values over ``[lo, hi]``, then ``n_fine`` more within one coarse step of the best one."""
    coarse = np.linspace(lo, hi, n)
    best, means = sweep(task, make, coarse, seeds)
    step = coarse[1] - coarse[0]
    fine = [v for v in np.linspace(max(lo, best - step), min(hi, best + step), n_fine + 2)[1:-1] if v not in means]
    if fine:  # none when n_fine is 0, or when every fine value is a coarse one already
        means.update(sweep(task, make, fine, seeds)[1])
    best = min(means, key=lambda v: means[v])
    return best, dict(sorted(means.items()))


#: the sweeps' sizes (coarse values, then fine values around the best) of the two hand-tuned baselines
SWEEPS = {"best-constant": (20, 10), "curvature-aware": (15, 8)}


def compare(
    task, model_path, episodes: int | None = None, train_episodes: int = 16, v_range=None, sweeps: dict | None = None
) -> dict:
    """The comparison of ``experiments/eval_theta_policy.py`` (its docstring): the learned θ-policy, every built-in
    profile, the best constant speed and the curvature-aware hand law on the same test seeds, and the time-optimal bound.
    ``sweeps``: ``{name: (coarse, fine)}`` sizes of the two sweeps on the training seeds (default :data:`SWEEPS`).

    Returns ``{"controllers": {...}, "paired_vs_learned": {...}, "sweeps": {...}, "rows": {...}}``.
    """
    from pf_gym.bench.suite.bounds import task_bound
    from pf_gym.rl.models import read_meta

    t = task if isinstance(task, Task) else load_task(task)
    meta = read_meta(model_path)
    lo, hi = v_range or meta["policy_config"]["v_range"]
    sizes = {**SWEEPS, **(sweeps or {})}
    for name, (n, n_fine) in sizes.items():
        if name not in SWEEPS or isinstance(n, bool) or isinstance(n_fine, bool) or int(n) != n or int(n_fine) != n_fine:
            raise ValueError(f"sweeps[{name!r}] must be (coarse, fine) counts of {sorted(SWEEPS)}, got {(n, n_fine)!r}")
        if n < 2 or n_fine < 0:
            raise ValueError(f"sweeps[{name!r}]: need at least 2 coarse values and 0 or more fine ones, got {(n, n_fine)!r}")
    const_best, const_means = refine(
        t, lambda v: ("pose-following", {"profile": v}), lo, hi, *sizes["best-constant"], train_episodes
    )
    fac_best, fac_means = refine(
        t, lambda c: (curvature_aware, {"factor": c, "v_floor": lo}), 0.3, 1.5, *sizes["curvature-aware"], train_episodes
    )
    variants = {LEARNED: (f"learned-theta:{model_path}", {})}
    variants.update({p: ("pose-following", {"profile": p}) for p in BUILTIN_PROFILES})
    variants[BEST_CONSTANT] = ("pose-following", {"profile": const_best})
    variants[CURVATURE_AWARE] = (curvature_aware, {"factor": fac_best, "v_floor": lo})
    rows = run_variants(t, variants, split="test", seeds=episodes)
    seeds = [r["seed"] for r in rows[LEARNED]]
    for name, rs in rows.items():
        if [r["seed"] for r in rs] != seeds:
            raise RuntimeError(f"{name}: its episodes ran on other seeds than the learned policy's")
    bound = task_bound(t.scenario)
    bound_scores = [bound.at(r.get("start_theta")) for r in rows[LEARNED]]
    scores = {n: [r["score"] for r in rs] for n, rs in rows.items()}
    scores[BOUND] = [float(b) for b in bound_scores]
    described = {
        LEARNED: {"controller": "learned-theta", "model": str(model_path)},
        BEST_CONSTANT: {"controller": "pose-following", "params": {"profile": const_best}, "selected_on": "train"},
        CURVATURE_AWARE: {
            "controller": "pose-following",
            "params": {"profile": f"max({lo:g}, c·θ̇*(θ))", "factor": fac_best},
            "selected_on": "train",
        },
        BOUND: {"controller": None, "note": "time-optimal exact traversal from rest (a lower bound of T, ∫d⊥dt = 0)"},
    }
    controllers = {}
    for name, sc in scores.items():
        s = summarize(sc)
        entry = {"score": {k: s[k] for k in ("mean", "ci95_low", "ci95_high")}}
        entry.update(described.get(name, {"controller": "pose-following", "params": {"profile": name}}))
        if name in rows:
            rs = rows[name]
            for key in ("completion_time", "int_transverse_distance"):
                vals = [r[key] for r in rs if r.get(key) is not None]
                entry[key] = summarize(vals)["mean"] if vals else None
            entry["failures"] = int(sum(bool(r["failed"]) for r in rs))
            entry["learned_better"] = float(np.mean(np.asarray(scores[LEARNED]) < np.asarray(sc))) if name != LEARNED else None
        entry["episodes"] = len(sc)
        entry["seeds"] = [seeds[0], seeds[-1]]
        controllers[name] = entry
    paired = {}
    for name, sc in scores.items():
        if name != LEARNED:
            d = paired_summary(sc, scores[LEARNED])
            paired[name] = {k: d[k] for k in ("mean", "ci95_low", "ci95_high")}
    sweeps = {
        BEST_CONSTANT: {"values": list(const_means), "train_mean_score": list(const_means.values()), "best": const_best},
        CURVATURE_AWARE: {"values": list(fac_means), "train_mean_score": list(fac_means.values()), "best": fac_best},
        "train_seeds": t.seeds("train", train_episodes)[:: train_episodes - 1] if train_episodes > 1 else [t.train.first],
    }
    return {"controllers": controllers, "paired_vs_learned": paired, "sweeps": sweeps, "scores": scores}
