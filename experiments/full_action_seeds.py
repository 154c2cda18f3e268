"""Learning curves and per-seed scores of several full-action runs (``experiments/train_full_action.py``).

    python experiments/full_action_seeds.py --runs runs/sac_paper-sine_0 runs/sac_paper-sine_1 runs/sac_paper-sine_2 \
        --png docs/sac-curves-paper-sine.png --json sac-seeds.json

Each run's periodic evaluations (its selection seeds, from its ``config.json``) against training steps, their
mean and min-max band over the runs, and the pose-following law (the env's defaults) on the same selection
seeds as a line; per seed, the best evaluation (the model kept) and the last, and the bootstrap over the seeds
of the kept models' selection scores. The test-seed comparison is the suite's (docs/learning.md).
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from residual_seeds import curves, plot_curves, seed_bootstrap  # noqa: E402


@dataclass
class Args:
    """Learning curves and per-seed scores of several full-action runs."""

    runs: list[str] = field(default_factory=list, metadata={"help": "run directories of experiments/train_full_action.py"})
    png: str | None = field(default=None, metadata={"help": "write the learning curves to this PNG"})
    json: str | None = field(default=None, metadata={"help": "write the per-seed table to this JSON file"})


def law_selection_score(run: str) -> float:
    """pose-following (the env's defaults) on the run's selection seeds and evaluation env."""
    import gymnasium as gym

    import baselines
    from pf_gym import rl

    with open(os.path.join(run, "config.json")) as fh:
        cfg = json.load(fh)
    a = cfg["args"]
    env = gym.make("pf_gym/PoseFollowing-v0", **cfg["eval_env_kwargs"])
    ctrl = baselines.make("pose-following", env)
    scores = [rl.run_episode(env, ctrl, seed=s)["score"] for s in range(a["eval_seed"], a["eval_seed"] + a["eval_episodes"])]
    env.close()
    return float(np.mean(scores))


def main(argv=None) -> dict:
    import pf_gym  # noqa: F401
    from pf_gym.rl.training import parse_dataclass

    args = parse_dataclass(Args, argv)
    if not args.runs:
        raise SystemExit("--runs: give the run directories")
    rows = []
    for run, (t, s) in zip(args.runs, curves(args.runs)):
        with open(os.path.join(run, "evaluation.json")) as fh:
            hist = json.load(fh)["history"]
        final = [h for h in hist if h.get("final")]
        k = int(np.argmin(s))
        rows.append(
            {
                "run": run,
                "best_timesteps": int(t[k]),
                "best_selection_score": float(s[k]),
                "last_periodic_score": float(s[-1]),
                "final_score": float(final[-1]["mean_score"]) if final else None,
                "evaluations": int(len(s)),
            }
        )
    law = law_selection_score(args.runs[0])
    agg = seed_bootstrap([r["best_selection_score"] for r in rows]) if len(rows) > 1 else None
    print("run | evaluations | best (kept) at | best selection score | last periodic | final")
    for r in rows:
        print(
            f"{os.path.basename(r['run'].rstrip('/'))} | {r['evaluations']} | {r['best_timesteps']} | "
            f"{r['best_selection_score']:.2f} | {r['last_periodic_score']:.2f} | {r['final_score']}"
        )
    print(f"pose-following (defaults) on the same selection seeds: {law:.2f}")
    if agg:
        print(
            f"kept models over {agg['n']} seeds (bootstrap over seeds): {agg['mean']:.2f} [{agg['ci95_low']:.2f}, {agg['ci95_high']:.2f}]"
        )
    if args.png:
        plot_curves(
            args.runs, law, args.png, "Full-action agent: selection score while training", "pose-following (defaults)", log=True
        )
        print(f"learning curves -> {args.png}")
    out = {"per_seed": rows, "law_selection_score": law, "over_seeds": agg}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
