"""How hard the built-in velocity profiles push the actuators on a task: clip fractions, peak wrench, arrival.

For each profile, runs the batched pose-following law for ``--seeds`` episodes
(``--radius`` m random starts, or the rest start at θ0 with ``--radius 0``) in
one :class:`pf_gym.envs.simulator.Batch` and prints the fraction of control
periods with a clipped action (``aux[A_CLIP]``), the peak ``|f_i|``, ``‖f‖``,
``|τ_i|`` the law asked for, the arrival time, the failures, and the task's
time-optimal bound. Task keywords are env keywords as ``key=value`` (Python
literals).

    python experiments/plant_limits.py reference='"track"' force_limit=2.0 torque_limit=0.05 --seeds 4
    python experiments/plant_limits.py reference='"climb"' gravity=9.81 force_norm_limit=14.7 --seeds 4
"""

from __future__ import annotations

import argparse
import ast

import numpy as np
from gymnasium.utils import seeding

import baselines
from pf_gym.envs import kernel as K
from pf_gym.envs.config import TaskConfig
from pf_gym.envs.simulator import Batch
from pf_gym.model.time_optimal import time_optimal

PROFILES = ("fast", "sinusoidal", "slow")


def run(cfg: TaskConfig, profile, seeds: int, radius: float, **law) -> dict:
    b = Batch(cfg, seeds)
    opts = [{"random_start": {"radius": radius, "max_angle": 0.5}} if radius > 0 else {} for _ in range(seeds)]
    b.reset_rows(range(seeds), [seeding.np_random(s)[0] for s in range(seeds)], opts)
    ctrl = baselines.make("pose-following", cfg.plant, profile=profile, **law)
    active = np.ones(seeds, dtype=bool)
    steps = np.zeros(seeds)
    clipped = np.zeros(seeds)
    peak = np.zeros(3)
    end_t = np.full(seeds, np.nan)
    fail = [""] * seeds
    while active.any():
        u, _ = ctrl.predict(b.obs)
        u[~active] = cfg.plant.hover_action
        peak = np.maximum(
            peak, [np.abs(u[active, :3]).max(), np.linalg.norm(u[active, :3], axis=1).max(), np.abs(u[active, 3:6]).max()]
        )
        b.step(u)
        steps += active
        clipped += active & (b.aux[:, K.A_CLIP] > 0)
        done = active & (b.terminated | b.truncated)
        for i in np.flatnonzero(done):
            fail[i] = K.FAILURES[int(b.aux[i, K.A_FAIL])] or ("timeout" if b.truncated[i] and not b.terminated[i] else "")
            end_t[i] = b.t[i]
        active &= ~done
    ok = np.array([f == "" for f in fail])
    return {
        "clip": float(clipped.sum() / steps.sum()),
        "clip_max": float((clipped / steps).max()),
        "peak": peak,
        "arrival": float(np.mean(end_t[ok])) if ok.any() else float("nan"),
        "failures": [f for f in fail if f],
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task", nargs="*", help="env keywords key=value (Python literals)")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--radius", type=float, default=0.0, help="random-start radius (m); 0: the rest start at θ0")
    ap.add_argument("--profiles", default=",".join(PROFILES))
    ns = ap.parse_args(argv)
    kw = {}
    for item in ns.task:
        key, _, value = item.partition("=")
        kw[key] = ast.literal_eval(value)
    cfg = TaskConfig(**kw)
    plant = cfg.plant
    try:
        prof = time_optimal(plant)
        bound = f"{prof.total_time:.2f} s ({'; '.join(prof.constraints)})"
    except ValueError as e:
        bound = f"none ({e})"
    print(f"task {kw}; length {plant.reference.length:.2f} m; time-optimal bound {bound}")
    print(
        f"{'profile':>12} {'clip frac':>9} {'worst ep':>8} {'max|f_i|':>8} {'max‖f‖':>7} {'max|τ_i|':>8} {'arrival':>8}  failures"
    )
    for name in ns.profiles.split(","):
        spec = float(name) if name.replace(".", "", 1).isdigit() else name
        r = run(cfg, spec, ns.seeds, ns.radius)
        f = ",".join(sorted(set(r["failures"]))) or "-"
        print(
            f"{name:>12} {r['clip']:9.3f} {r['clip_max']:8.3f} {r['peak'][0]:8.2f} {r['peak'][1]:7.2f} {r['peak'][2]:8.3f} "
            f"{r['arrival']:8.2f}  {len(r['failures'])}/{ns.seeds} {f}"
        )


if __name__ == "__main__":
    main()
