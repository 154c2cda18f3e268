"""Steps per second of ``pf_gym/PoseFollowing-v0`` against Gymnasium's ``Pendulum-v1``.

Both envs are created with ``gym.make`` (so with their default wrappers) and
stepped with a zero action in the same process, resetting whenever an episode
ends; then the closed loop ``baselines.make("pose-following", env)`` +
``env.step`` is timed. Each measurement is repeated and the best and median
rates are printed. The bar: PoseFollowing-v0's zero-action rate is at least
Pendulum-v1's.

    NUMBA_NUM_THREADS=1 python experiments/bench_env.py [--steps 100000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass

import numpy as np


@dataclass
class Args:
    steps: int = 100_000
    """env steps per timed repeat"""
    repeats: int = 5
    """timed repeats per measurement (best and median are reported)"""
    warmup: int = 2_000
    """untimed steps before the first repeat (kernel compilation, caches)"""
    seed: int = 0
    """seed of the first reset"""


def parse_args(argv=None) -> Args:
    d = Args()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=d.steps, help="env steps per timed repeat")
    p.add_argument("--repeats", type=int, default=d.repeats, help="timed repeats per measurement")
    p.add_argument("--warmup", type=int, default=d.warmup, help="untimed steps before timing")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the first reset")
    return Args(**vars(p.parse_args(argv)))


def rate_zero_action(env, steps: int) -> float:
    """Steps per second of ``env.step(0)``, resetting at episode ends."""
    a = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    step, reset = env.step, env.reset
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return steps / (time.perf_counter() - t0)


def rate_closed_loop(env, ctrl, steps: int) -> float:
    """Steps per second of ``ctrl.predict`` + ``env.step``, resetting at episode ends."""
    obs, _ = env.reset()
    predict, step = ctrl.predict, env.step
    t0 = time.perf_counter()
    for _ in range(steps):
        a, _ = predict(obs)
        obs, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            obs, _ = env.reset()
            ctrl.reset()
    return steps / (time.perf_counter() - t0)


def measure(fn, repeats: int) -> tuple[float, float]:
    rates = [fn() for _ in range(repeats)]
    return max(rates), statistics.median(rates)


def main(argv=None) -> dict:
    args = parse_args(argv)
    import gymnasium as gym

    import baselines
    import pf_gym  # noqa: F401  (registers the env ids)

    results = {}
    envs = {}
    for name in ("pf_gym/PoseFollowing-v0", "Pendulum-v1"):
        env = gym.make(name)
        env.reset(seed=args.seed)
        rate_zero_action(env, args.warmup)
        envs[name] = env
    # interleave the repeats so that both envs see the same machine load
    rates = {name: [] for name in envs}
    for _ in range(args.repeats):
        for name, env in envs.items():
            rates[name].append(rate_zero_action(env, args.steps))
    for name, r in rates.items():
        results[name] = (max(r), statistics.median(r))
        envs[name].close()

    env = gym.make("pf_gym/PoseFollowing-v0")
    env.reset(seed=args.seed)
    ctrl = baselines.make("pose-following", env)
    rate_closed_loop(env, ctrl, args.warmup)
    results["closed loop"] = measure(lambda: rate_closed_loop(env, ctrl, args.steps), args.repeats)
    env.close()

    print(f"steps/s over {args.repeats} x {args.steps} steps (best, median):")
    print(
        f"  PoseFollowing-v0, zero action, gym.make : {results['pf_gym/PoseFollowing-v0'][0]:10.0f} {results['pf_gym/PoseFollowing-v0'][1]:10.0f}"
    )
    print(f"  Pendulum-v1,      zero action, gym.make : {results['Pendulum-v1'][0]:10.0f} {results['Pendulum-v1'][1]:10.0f}")
    ratio = [a / b for a, b in zip(results["pf_gym/PoseFollowing-v0"], results["Pendulum-v1"])]
    print(f"  ratio PoseFollowing / Pendulum            : {ratio[0]:10.2f} {ratio[1]:10.2f}")
    print(
        f"  PoseFollowing-v0 + baselines 'pose-following' (closed loop): {results['closed loop'][0]:10.0f} {results['closed loop'][1]:10.0f}"
    )
    print("  bar (PoseFollowing >= Pendulum, medians):", "met" if ratio[1] >= 1.0 else "NOT met")
    results["ratio"] = tuple(ratio)
    return results


if __name__ == "__main__":
    main()
