"""Benchmark a θ-policy against the hand-designed speed laws on the composite score.

    python experiments/eval_theta_policy.py --task saturated-track --json out.json   # the shipped task model
    python experiments/eval_theta_policy.py --task saturated-track --model runs/<run>/best_model.zip --episodes 32
    python experiments/eval_theta_policy.py                      # the shipped sine model (below)

**On a suite task** (``--task NAME``, :func:`pf_gym.bench.suite.theta.compare`): every
controller runs in the harness on the task's first ``--episodes`` test seeds
(default all; common random numbers): the learned θ-policy; the pose-following
law with every built-in profile (slow, fast, sinusoidal, progressive, medium,
conservative); the **best constant** θ_vd, the lowest mean score of a sweep of 20
values over the policy's command range plus 10 around the best, on
``--train-episodes`` training seeds; the **curvature-aware** hand law
``θ_vd(θ) = max(v_min, c·θ̇*(θ))`` (θ̇* the task's time-optimal profile), ``c`` the
best of 15 values in [0.3, 1.5] plus 8 around the best on the same training
seeds; and the **time-optimal bound** (the least time of an exact traversal;
its score has ∫d⊥dt = 0, so no controller can score below it). Paired
differences are ``baseline − learned`` per seed (positive: the policy is better)
with a paired Student-t 95 % interval. ``--json OUT`` writes
``{"controllers": {NAME: {"score": {"mean", "ci95_low", "ci95_high"}, ...}},
"paired_vs_learned": {NAME: {"mean", "ci95_low", "ci95_high"}}}``; the sweeps and
per-seed scores go to ``OUT``'s sibling ``*.details.json``.

**Without --task** (the shipped sine model of ``ThetaPolicy-v0``'s defaults):

Every controller drives the same ``PoseFollowing-v0`` plant (sine reference,
dt = 3 ms, 60 s limit) through the harness interface (``predict``/``reset``),
starting at rest on the reference at θ0 as in study 1:

* **study 1**: the paper's disturbance (``study1_disturbance()``), one episode;
* **randomized**: ThetaPolicy-v0's training distribution of disturbances
  (:func:`pf_gym.rl.theta_policy.default_disturbances`) on ``--seeds``
  held-out reset seeds ``seed_base, seed_base + 1, …`` (disjoint from training,
  which seeds its envs ``0…n_envs−1``, and from the training-time evaluation,
  ``1 000 000…``). The same seed gives every controller the same disturbances,
  so the comparison is paired.

Score (:mod:`pf_gym.model.score`): ``T + 10·∫d⊥dt + 100·failed``, lower is better.
The table gives the mean ± 95 % CI (normal approximation) over the seeds and,
per profile, the paired difference ``profile − learned`` with its CI and the
fraction of seeds on which the learned policy scores lower.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field

PROFILES = ("progressive", "medium", "conservative")
#: shown for reference (not a target of the comparison): the constant θ_vd = 0.075 of study 2
REFERENCE_PROFILES = ("fast",)


@dataclass
class Args:
    """Evaluate a θ-policy against the velocity profiles (composite score)."""

    model: str | None = field(default=None, metadata={"help": "saved θ-policy zip (default: the shipped one)"})
    seeds: int = field(default=100, metadata={"help": "number of held-out randomized-disturbance seeds"})
    seed_base: int = field(default=5_000_000, metadata={"help": "first held-out seed"})
    max_time: float = field(default=60.0, metadata={"help": "episode time limit (s)"})
    task: str | None = field(default=None, metadata={"help": "a suite task: compare on its test seeds (module docstring)"})
    episodes: int | None = field(default=None, metadata={"help": "test seeds of the task (default: all of them)"})
    train_episodes: int = field(default=16, metadata={"help": "training seeds of the task for the sweeps"})
    sweep_points: int | None = field(
        default=None, metadata={"help": "coarse values of each sweep, and half as many fine ones (default 20+10 and 15+8)"}
    )
    json: str | None = field(default=None, metadata={"help": "write the results here (JSON)"})


def _controllers(env, model_path):
    import baselines
    from pf_gym import rl

    ctrls = {"learned-theta": rl.load_controller("learned-theta", model_path, env)}
    for p in PROFILES + REFERENCE_PROFILES:
        ctrls[p] = baselines.make("pose-following", env, profile=p)
    return ctrls


def evaluate(args: Args) -> dict:
    import gymnasium as gym

    import pf_gym  # noqa: F401
    from pf_gym import rl
    from pf_gym.model.disturbances import study1_disturbance
    from pf_gym.rl.theta_features import default_disturbances

    base = dict(reference="sine", dt=3e-3, max_time=args.max_time)
    results = {"study1": {}, "randomized": {}}
    env = gym.make("pf_gym/PoseFollowing-v0", disturbances=[study1_disturbance()], **base)
    for name, ctrl in _controllers(env, args.model).items():
        results["study1"][name] = rl.run_episode(env, ctrl, seed=0)
    env.close()
    env = gym.make("pf_gym/PoseFollowing-v0", disturbances=default_disturbances(), **base)
    seeds = list(range(args.seed_base, args.seed_base + args.seeds))
    for name, ctrl in _controllers(env, args.model).items():
        results["randomized"][name] = [rl.run_episode(env, ctrl, seed=s) for s in seeds]
    env.close()
    results["seeds"] = [seeds[0], seeds[-1]] if seeds else []
    return results


def table(results: dict) -> str:
    import numpy as np

    from pf_gym.rl import mean_ci

    rand = results["randomized"]
    learned = np.array([r["score"] for r in rand["learned-theta"]])
    n = len(learned)
    lines = [
        f"| controller | study 1: score (T s, ∫d⊥dt m·s) | randomized, {n} seeds: score | T (s) | ∫d⊥dt (m·s) | failures "
        "| paired Δ = profile − learned | learned better |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in ["learned-theta", *PROFILES, *REFERENCE_PROFILES]:
        s1 = results["study1"][name]
        runs = rand[name]
        sc = np.array([r["score"] for r in runs])
        m, h = mean_ci(sc)
        mt, ht = mean_ci([r["completion_time"] for r in runs])
        mi, hi = mean_ci([r["int_transverse_distance"] for r in runs])
        fails = sum(r["failed"] for r in runs)
        if name == "learned-theta":
            diff, better = "–", "–"
        else:
            dm, dh = mean_ci(sc - learned)
            diff, better = f"{dm:+.2f} ± {dh:.2f}", f"{np.mean(learned < sc):.0%}"
        label = f"{name} (reference)" if name in REFERENCE_PROFILES else name
        lines.append(
            f"| {label} | {s1['score']:.2f} ({s1['completion_time']:.2f}, {s1['int_transverse_distance']:.3f}) "
            f"| {m:.2f} ± {h:.2f} | {mt:.2f} ± {ht:.2f} | {mi:.3f} ± {hi:.3f} | {fails} | {diff} | {better} |"
        )
    return "\n".join(lines)


def task_table(res: dict) -> str:
    """The comparison on a task as a Markdown table (the README's)."""
    from pf_gym.bench.suite.theta import BOUND, LEARNED

    ctrls, paired = res["controllers"], res["paired_vs_learned"]

    def ci(d):
        return f"{d['mean']:.2f} [{d['ci95_low']:.2f}, {d['ci95_high']:.2f}]"

    lines = [
        "| controller | parameters | score [95 % CI] | T (s) | ∫d⊥dt (m·s) | failures | Δ = baseline − learned [95 % CI] | learned better |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, c in ctrls.items():
        if name == LEARNED:
            par = os.path.basename(c["model"])
        elif name == BOUND:
            par = "exact traversal, from rest"
        else:
            par = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in c["params"].items())
        t = "–" if c.get("completion_time") is None else f"{c['completion_time']:.2f}"
        i = "0" if name == BOUND else f"{c['int_transverse_distance']:.3f}"
        fails = "–" if name == BOUND else f"{c['failures']}/{c['episodes']}"
        diff = "–" if name == LEARNED else ci(paired[name])
        better = "–" if c.get("learned_better") is None else f"{c['learned_better']:.0%}"
        score = ci(c["score"]) if name != BOUND else f"{c['score']['mean']:.2f}"
        if name == BOUND:
            t = f"{c['score']['mean']:.2f}"
        lines.append(f"| {name} | {par} | {score} | {t} | {i} | {fails} | {diff} | {better} |")
    return "\n".join(lines)


def main_task(args: Args) -> dict:
    from pf_gym import rl
    from pf_gym.bench.suite.theta import compare

    t0 = time.time()
    model = args.model or rl.shipped_model_path(args.task)
    sweeps = (
        None
        if args.sweep_points is None
        else {k: (args.sweep_points, args.sweep_points // 2) for k in ("best-constant", "curvature-aware")}
    )
    res = compare(args.task, model, episodes=args.episodes, train_episodes=args.train_episodes, sweeps=sweeps)
    print(task_table(res))
    c = next(iter(res["controllers"].values()))
    sw = res["sweeps"]
    print(
        f"\n(task {args.task}, test seeds {c['seeds'][0]}..{c['seeds'][1]} ({c['episodes']}); score = T + 10·∫d⊥dt + "
        f"100·failed, lower is better; mean and 95 % Student-t CI; Δ: paired t interval over the seeds; best constant "
        f"{sw['best-constant']['best']:.4g} and factor {sw['curvature-aware']['best']:.4g} chosen on {args.train_episodes} "
        f"training seeds; model {model}; {time.time() - t0:.0f} s)"
    )
    if args.json:
        path = os.path.abspath(args.json)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as fh:
            json.dump({"controllers": res["controllers"], "paired_vs_learned": res["paired_vs_learned"]}, fh, indent=1)
        root, _ = os.path.splitext(path)
        with open(root + ".details.json", "w") as fh:
            json.dump({"sweeps": res["sweeps"], "scores": res["scores"], "task": args.task, "model": model}, fh, indent=1)
    return res


def main(argv=None) -> dict:
    import torch

    torch.set_num_threads(1)
    from pf_gym import rl
    from pf_gym.rl.training import parse_dataclass

    args = parse_dataclass(Args, argv)
    if args.task is not None:
        return main_task(args)
    t0 = time.time()
    results = evaluate(args)
    print(table(results))
    print(
        f"\n(score = T + 10·∫d⊥dt + 100·failed, lower is better; mean ± 95 % CI; seeds {results['seeds']}; "
        f"model {args.model or rl.shipped_model_path()}; {time.time() - t0:.0f} s)"
    )
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return results


if __name__ == "__main__":
    main()
