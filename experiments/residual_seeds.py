"""Residual policies of several training seeds: per-seed test comparisons, the aggregate over seeds, learning curves.

    python experiments/residual_seeds.py --runs runs/res_mm_0 runs/res_mm_1 runs/res_mm_2 \
        --task model-mismatch --png docs/residual-curves-model-mismatch.png --json seeds.json

For every run directory (written by ``experiments/train_residual.py``) its ``best_model.zip`` -- chosen on
training seeds only -- is compared with its base and the decoupled PD on the task's test seeds in the harness
(``experiments/eval_residual.py``: common random numbers, paired per test seed). Printed and written:

* per training seed: the residual's mean test score, the base's, the paired ``base − residual`` with its
  paired-t 95 % CI, and the failures;
* over the training seeds: the mean of the per-seed means, with a percentile bootstrap 95 % CI over the
  training seeds (:func:`seed_bootstrap`; with 3 seeds a coarse interval: it cannot be wider than the seeds' range);
* the learning curves: the selection score (mean over the run's selection seeds, all training seeds of the
  task) against the training steps, read from each run's ``evaluation.json``; the figure shows the mean
  over the runs with a band from the lowest to the highest run, and the base controller's score on the same
  selection seeds (the zero correction, :func:`base_selection_score`).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


@dataclass
class Args:
    """Compare the residual policies of several training seeds with their base on a task's test seeds."""

    runs: list[str] = field(default_factory=list, metadata={"help": "run directories of experiments/train_residual.py"})
    task: str = field(default="model-mismatch", metadata={"help": "a suite task"})
    png: str | None = field(default=None, metadata={"help": "write the learning curves to this PNG"})
    json: str | None = field(default=None, metadata={"help": "write the comparison to this JSON file"})
    tuned: str | None = field(
        default=None,
        metadata={"help": "a tuned.json of pf-gym tune --task: also compare with its tuned controllers on the task"},
    )


def seed_bootstrap(values, reps: int = 10_000, seed: int = 0) -> dict:
    """Mean of ``values`` (one per training seed) with the percentile bootstrap 95 % CI (resampling the seeds)."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1 or v.size < 1:
        raise ValueError(f"values must be a non-empty 1-D sample, got shape {v.shape}")
    idx = np.random.default_rng(seed).integers(0, v.size, size=(reps, v.size))
    means = v[idx].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return {"mean": float(v.mean()), "ci95_low": float(lo), "ci95_high": float(hi), "n": int(v.size)}


class ZeroCorrection:
    """A policy whose correction is always zero: ``Residual-v0`` with it is the base controller."""

    def __init__(self, action_dim: int):
        self.action_dim = int(action_dim)

    def predict(self, obs, deterministic: bool = True):
        return np.zeros((len(obs), self.action_dim), dtype=np.float32), None


def base_selection_score(run: str) -> float:
    """The base controller's mean score on the run's selection seeds (the zero correction on its eval env)."""
    from pf_gym.rl.residual import evaluate_residual

    with open(os.path.join(run, "config.json")) as fh:
        cfg = json.load(fh)
    first, last = cfg["selection"]["seeds"]
    dim = int(cfg["policy_config"]["action_dim"])
    return evaluate_residual(ZeroCorrection(dim), cfg["eval_env_kwargs"], range(first, last + 1))["mean_score"]


def curves(runs) -> list:
    """Each run's ``(timesteps, selection score)`` of its periodic evaluations (the final one excluded)."""
    out = []
    for run in runs:
        with open(os.path.join(run, "evaluation.json")) as fh:
            hist = [h for h in json.load(fh)["history"] if not h.get("final")]
        out.append((np.array([h["timesteps"] for h in hist]), np.array([h["mean_score"] for h in hist])))
    return out


def plot_curves(
    runs, base_score: float, path: str, title: str, base_label: str = "base law (zero correction)", log: bool = False
) -> None:
    """The runs' selection scores against steps, their mean and min-max band, and ``base_score`` as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cs = curves(runs)
    n = min(len(t) for t, _ in cs)
    t = cs[0][0][:n]
    y = np.stack([s[:n] for _, s in cs])
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for (tt, s), run in zip(cs, runs):
        ax.plot(tt, s, lw=0.8, alpha=0.5, label=os.path.basename(run.rstrip("/")))
    ax.plot(t, y.mean(axis=0), color="k", lw=2, label=f"mean of {len(runs)} seeds")
    ax.fill_between(t, y.min(axis=0), y.max(axis=0), color="k", alpha=0.12, label="min-max over seeds")
    ax.axhline(base_score, color="C3", ls="--", label=base_label)
    ax.set_xlabel("training steps (decisions)")
    ax.set_ylabel("selection score (training seeds), lower is better")
    if log:
        ax.set_yscale("log")
    else:
        lo, hi = float(np.min(y)), float(np.max(y))
        span = max(hi, base_score) - min(lo, base_score) or 1.0
        ax.set_ylim(min(lo, base_score) - 0.1 * span, max(hi, base_score) + 0.1 * span)
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tuned_rows(path: str, task: str) -> dict:
    """``{"tuned LABEL": (spec, params, rows)}``: the task's tuned controllers of a ``pf-gym tune --task`` file, run in
    the harness on the task's test seeds (the same seeds, hence the same mass and inertia draws, as the residual's)."""
    from pf_gym.bench.suite.catalog import load_task
    from pf_gym.bench.suite.theta import run_variants
    from pf_gym.bench.tune.tuned import load_task_tuned

    t = load_task(task)
    entries = load_task_tuned(path, {task: (t.train.first, t.train.stop, list(range(t.test.first, t.test.stop)))})[task]
    for label, e in entries.items():
        if e["env"]:
            raise ValueError(f"--tuned: {label!r} was tuned with env overrides {e['env']}; compare it with pf-gym suite --tuned")
    variants = {f"tuned {label}": (e["spec"], e["params"]) for label, e in entries.items()}
    rows = run_variants(task, variants, split="test")
    return {n: (variants[n][0], variants[n][1], rows[n]) for n in variants}


def main(argv=None) -> dict:
    sys.path.insert(0, HERE)
    import eval_residual

    from pf_gym.bench.suite.theta import paired_summary
    from pf_gym.rl.training import parse_dataclass
    from pf_gym.stats import summarize

    args = parse_dataclass(Args, argv)
    if not args.runs:
        raise SystemExit("--runs: give at least one run directory")
    for r in args.runs:
        if not os.path.isfile(os.path.join(r, "best_model.zip")):
            raise SystemExit(f"--runs: {r!r} has no best_model.zip")
    t0 = time.time()
    tuned = tuned_rows(args.tuned, args.task) if args.tuned else {}
    per_seed = []
    for r in args.runs:
        cmp = eval_residual.main(["--model", os.path.join(r, "best_model.zip"), "--task", args.task])
        base = next(n for n in cmp["controllers"] if n.startswith("base"))
        with open(os.path.join(r, "config.json")) as fh:
            cfg = json.load(fh)
        per_seed.append(
            {
                "run": r,
                "training_seed": cfg["seeds"]["model_seed"],
                "timesteps": cfg["timesteps"],
                "wall_time_s": cfg["wall_time_s"],
                "best_timesteps": cfg["selection"]["best_timesteps"],
                "residual": cmp["controllers"]["residual"]["score"],
                "residual_failures": cmp["controllers"]["residual"]["failures"],
                "base": cmp["controllers"][base]["score"],
                "base_failures": cmp["controllers"][base]["failures"],
                "base_minus_residual": cmp["paired_other_minus_residual"][base],
                "decoupled_pd_minus_residual": cmp["paired_other_minus_residual"]["decoupled-pd"],
            }
        )
        for n, (spec, params, rows) in tuned.items():
            if [r["seed"] for r in rows] != cmp["seeds"]:
                raise RuntimeError(f"{n}: its episodes ran on other seeds than the residual's")
            sc = [r["score"] for r in rows]
            per_seed[-1][f"{n} − residual"] = paired_summary(sc, cmp["controllers"]["residual"]["scores"])
            s = summarize(sc)
            per_seed[-1][n] = {
                "spec": spec,
                "params": params,
                "mean": s["mean"],
                "ci95_low": s["ci95_low"],
                "ci95_high": s["ci95_high"],
                "failures": int(sum(bool(r["failed"]) for r in rows)),
            }
    out = {
        "task": args.task,
        "per_seed": per_seed,
        "over_seeds": {
            "residual": seed_bootstrap([p["residual"]["mean"] for p in per_seed]),
            "base_minus_residual": seed_bootstrap([p["base_minus_residual"]["mean"] for p in per_seed]),
        },
    }
    out["wall_time_s"] = round(time.time() - t0, 1)
    print("\ntraining seed | steps (best at) | train wall s | residual test score | failures | base − residual [95 % CI]")
    for p in per_seed:
        d, s = p["base_minus_residual"], p["residual"]
        print(
            f"{p['training_seed']} | {p['timesteps']} ({p['best_timesteps']}) | {p['wall_time_s']} | "
            f"{s['mean']:.2f} [{s['ci95_low']:.2f}, {s['ci95_high']:.2f}] | {p['residual_failures']}/32 | "
            f"{d['mean']:.2f} [{d['ci95_low']:.2f}, {d['ci95_high']:.2f}]"
        )
        for n in tuned:
            t, d = p[n], p[f"{n} − residual"]
            print(
                f"   {n} ({t['params']}): {t['mean']:.2f} [{t['ci95_low']:.2f}, {t['ci95_high']:.2f}], "
                f"{t['failures']}/32 failures; {n} − residual {d['mean']:.2f} [{d['ci95_low']:.2f}, {d['ci95_high']:.2f}]"
            )
    for n in tuned:
        out["over_seeds"][f"{n} − residual"] = seed_bootstrap([p[f"{n} − residual"]["mean"] for p in per_seed])
    a, d = out["over_seeds"]["residual"], out["over_seeds"]["base_minus_residual"]
    print(
        f"over {a['n']} training seeds (bootstrap over seeds): residual {a['mean']:.2f} [{a['ci95_low']:.2f}, "
        f"{a['ci95_high']:.2f}], base − residual {d['mean']:.2f} [{d['ci95_low']:.2f}, {d['ci95_high']:.2f}]"
    )
    for n in tuned:
        d = out["over_seeds"][f"{n} − residual"]
        print(f"   {n} − residual {d['mean']:.2f} [{d['ci95_low']:.2f}, {d['ci95_high']:.2f}]")
    if args.png:
        base = base_selection_score(args.runs[0])
        out["base_selection_score"] = base
        plot_curves(args.runs, base, args.png, f"Residual-v0 on {args.task}: selection score while training")
        print(f"learning curves -> {args.png}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2, default=str)
    return out


if __name__ == "__main__":
    main()
