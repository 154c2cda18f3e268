"""Soak test: a long closed-loop run with random disturbances and periodic resets.

Drives ``pf_gym/PoseFollowing-v0`` with the pose-following controller for
``--steps`` control periods (default 10⁶), with randomized pulses, wind, wrench
noise and mass randomization, resetting to a random start every
``--reset-every`` steps (or when an episode ends). Prints, per report interval:

* the largest drift of the attitude norm ``|‖q‖ − 1|`` and of the dual-quaternion
  norm of the observed pose error (``|‖r_e‖ − 1|`` and ``|r_e · d_e|``);
* the resident memory (``/proc/self/statm``) and the number of live Python
  objects, which must stay flat;
* episodes ended, failures (with their seeds) and steps/s.

Usage: ``python experiments/soak.py [--steps 1000000] [--reset-every 20000] [--seed 0]``
"""

from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np


def rss_mib() -> float:
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--reset-every", type=int, default=20_000)
    ap.add_argument("--report-every", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.steps < 1 or args.reset_every < 1 or args.report_every < 1:
        ap.error("--steps, --reset-every and --report-every must be positive")

    import gymnasium as gym

    import baselines
    import pf_gym  # noqa: F401
    from pf_gym.model import disturbances as D

    specs = [
        D.RandomPulse(start=(0.1, 0.9), duration=(0.01, 0.1), force_magnitude=(0.0, 6.0), torque_magnitude=(0.0, 0.02)),
        D.Wind(force=(0.3, -0.2, 0.1)),
        D.WrenchNoise(force_std=0.2, torque_std=0.002),
        D.MassRandomization(mass_range=(0.8, 1.2), inertia_range=(0.8, 1.2)),
    ]
    env = gym.make("pf_gym/PoseFollowing-v0", disturbances=specs, inertia=(0.01, 0.02, 0.03))
    ctrl = baselines.make("pose-following", env, profile="fast")
    seed = args.seed
    obs, info = env.reset(seed=seed, options={"random_start": True})
    since_reset = 0
    episodes = 0
    failures = []
    q_drift = re_drift = rd_drift = 0.0
    t0 = time.perf_counter()
    t_last = t0
    print(
        f"{'steps':>9} {'|q|-1':>10} {'|r_e|-1':>10} {'r_e.d_e':>10} {'RSS MiB':>8} {'objects':>9} {'episodes':>8} {'fail':>5} {'steps/s':>9}"
    )
    rss0 = rss_mib()
    for k in range(1, args.steps + 1):
        action, _ = ctrl.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        since_reset += 1
        q_drift = max(q_drift, abs(np.linalg.norm(obs[6:10]) - 1.0))
        re_drift = max(re_drift, abs(np.linalg.norm(obs[15:19]) - 1.0))
        rd_drift = max(rd_drift, abs(float(obs[15:19] @ obs[19:23])))
        if not np.all(np.isfinite(obs)):
            failures.append((seed, "non-finite observation"))
        if terminated or truncated or since_reset >= args.reset_every:
            if info["failure"]:
                failures.append((seed, info["failure"]))
            episodes += 1
            seed += 1
            obs, info = env.reset(seed=seed, options={"random_start": True})
            since_reset = 0
        if k % args.report_every == 0:
            now = time.perf_counter()
            nobj = len(gc.get_objects())
            print(
                f"{k:>9} {q_drift:>10.2e} {re_drift:>10.2e} {rd_drift:>10.2e} {rss_mib():>8.1f} {nobj:>9d} "
                f"{episodes:>8} {len(failures):>5} {args.report_every / (now - t_last):>9.0f}"
            )
            t_last = now
    total = time.perf_counter() - t0
    print(
        f"\n{args.steps} steps in {total:.1f} s ({args.steps / total:.0f} steps/s); {episodes} episodes; "
        f"RSS {rss0:.1f} -> {rss_mib():.1f} MiB; failures: {failures if failures else 'none'}"
    )
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
