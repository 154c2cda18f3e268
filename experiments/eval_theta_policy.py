"""Benchmark a θ-policy against the hand-designed velocity profiles on the composite score.

    python experiments/eval_theta_policy.py                      # the shipped model
    python experiments/eval_theta_policy.py --model runs/<run>/best_model.zip --seeds 100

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
    json_out: str | None = field(default=None, metadata={"help": "also write all per-episode results here"})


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


def main(argv=None) -> dict:
    import torch

    torch.set_num_threads(1)
    from pf_gym import rl
    from pf_gym.rl.training import parse_dataclass

    args = parse_dataclass(Args, argv)
    t0 = time.time()
    results = evaluate(args)
    print(table(results))
    print(
        f"\n(score = T + 10·∫d⊥dt + 100·failed, lower is better; mean ± 95 % CI; seeds {results['seeds']}; "
        f"model {args.model or rl.shipped_model_path()}; {time.time() - t0:.0f} s)"
    )
    if args.json_out:
        os.makedirs(os.path.dirname(os.path.abspath(args.json_out)), exist_ok=True)
        with open(args.json_out, "w") as fh:
            json.dump(results, fh, indent=1)
    return results


if __name__ == "__main__":
    main()
