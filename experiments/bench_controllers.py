"""Benchmark and closed-loop figures of the hand-designed controllers (``baselines``).

Prints three tables:

1. the cost of ``predict`` per observation -- one observation per call, and a
   batch of ``--n-batch`` observations per call;
2. convergence of pose-following on study 2's "spatial" reference from
   ``--n-starts`` random starts (3 m, uniform attitudes), fast profile: how many
   converge (pose error < 1e-3 and |θ̇ − θ_vd| < 1e-4 from some time on until
   θ reaches θf), the worst final errors and the time to converge;
3. the sampled-control residual: the largest pose error of pose-following
   ("fast") started on the moving reference pose, for several control periods,
   with and without ``lookahead=0.5``, and the observed order in dt.

Usage::

    NUMBA_NUM_THREADS=1 python experiments/bench_controllers.py [--n-batch 1024] [--n-starts 64] [--skip-closed-loop]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

ENV_ID = "pf_gym/PoseFollowing-v0"


@dataclass
class Args:
    """Options of the benchmark (each field is a ``--flag``)."""

    n_batch: int = field(default=1024, metadata={"help": "observations per call in the batched predict timing"})
    n_single: int = field(default=20000, metadata={"help": "calls in the single-observation timing"})
    n_starts: int = field(default=64, metadata={"help": "random starts of the convergence study"})
    seed: int = field(default=0, metadata={"help": "first seed of the random starts (start i uses seed + i)"})
    dts: tuple = field(default=(4e-3, 2e-3, 1e-3, 5e-4), metadata={"help": "control periods of the residual table"})
    skip_closed_loop: bool = field(default=False, metadata={"help": "only time predict"})


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        helptext = f"{f.metadata['help']} (default {f.default})"
        if isinstance(f.default, bool):
            parser.add_argument(flag, action="store_true", help=f.metadata["help"])
        elif isinstance(f.default, tuple):
            parser.add_argument(flag, type=float, nargs="+", default=list(f.default), help=helptext)
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default, help=helptext)
    ns = parser.parse_args()
    return Args(
        **{
            f.name: (tuple(getattr(ns, f.name)) if isinstance(f.default, tuple) else getattr(ns, f.name))
            for f in dataclasses.fields(Args)
        }
    )


def _user_profile(theta):
    return 0.05 + 0.02 * theta


def controller_cases():
    """(label, env kwargs, controller name, controller params)."""
    return [
        ("pose-following fast", {}, "pose-following", {"profile": "fast"}),
        ("pose-following fast, lookahead 0.5", {}, "pose-following", {"profile": "fast", "lookahead": 0.5}),
        ("pose-following sinusoidal", {}, "pose-following", {"profile": "sinusoidal"}),
        ("pose-following progressive (δ)", {}, "pose-following", {"profile": "progressive"}),
        ("pose-following user callable profile", {}, "pose-following", {"profile": _user_profile}),
        ("pose-tracking (T = 14.445)", {"timing_law": 14.445}, "pose-tracking", {}),
        ("decoupled-pd fast", {}, "decoupled-pd", {"profile": "fast"}),
    ]


def random_observations(env, n, seed):
    from pf_gym.envs.simulator import Batch

    b = Batch(env.unwrapped.config, n)
    b.reset_rows(list(range(n)), [np.random.default_rng(seed + i) for i in range(n)], [{"random_start": True}] * n)
    obs = b.obs.copy()
    if env.unwrapped.timing_law is None:
        obs[:, 14] = np.random.default_rng(seed).uniform(0.0, 0.1, n)
    return obs


def _best_of(fn, repeats):
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_predict(args: Args) -> None:
    import baselines

    print(f"## predict cost (µs per observation; best of 5; N = {args.n_batch} for the batch)")
    print(f"{'controller':40s} {'single':>9s} {'batched':>9s}")
    for label, env_kwargs, name, params in controller_cases():
        env = gym.make(ENV_ID, reference="spatial", **env_kwargs)
        ctrl = baselines.make(name, env, **params)
        obs = random_observations(env, args.n_batch, args.seed)
        ctrl.predict(obs[:2])  # compile / load the cache
        singles = [o.copy() for o in obs[: min(len(obs), 256)]]
        k = args.n_single

        def run_single(ctrl=ctrl, singles=singles, k=k):
            for i in range(k):
                ctrl.predict(singles[i % len(singles)])

        def run_batch(ctrl=ctrl, obs=obs):
            for _ in range(20):
                ctrl.predict(obs)

        t_single = _best_of(run_single, 5) / k * 1e6
        t_batch = _best_of(run_batch, 5) / (20 * len(obs)) * 1e6
        print(f"{label:40s} {t_single:9.2f} {t_batch:9.3f}")


def rollout(env, name, options, seed=0, **params):
    """Yield ``(t, batch)`` after each control step (the env's own compiled batch)."""
    import baselines
    from pf_gym.envs.simulator import Batch

    ctrl = baselines.make(name, env, **params)
    b = Batch(env.unwrapped.config, len(options))
    b.reset_rows(list(range(len(options))), [np.random.default_rng(seed + i) for i in range(len(options))], options)
    t = 0.0
    yield t, b
    while True:
        a, _ = ctrl.predict(b.obs)
        b.step(a)
        t += env.unwrapped.dt
        yield t, b


def bench_convergence(args: Args) -> None:
    from pf_gym.envs import kernel as K

    print(f"\n## convergence on 'spatial' from {args.n_starts} random starts (radius 3 m, uniform attitudes), profile fast")
    print(
        f"{'J':8s} {'dt':>6s} {'look':>5s} {'q_e,w<0':>7s} {'conv':>6s} {'max pe':>9s} {'max ae':>9s} "
        f"{'max dθ̇':>9s} {'t_conv med':>10s} {'t_conv max':>10s} {'t_end max':>9s} {'wall s':>7s}"
    )
    n = args.n_starts
    for inertia, label in (((0.01, 0.01, 0.01), "iso"), ((0.01, 0.02, 0.03), "aniso")):
        for dt, look in ((1e-3, 0.5), (1e-3, 0.0), (2e-3, 0.5)):
            env = gym.make(ENV_ID, reference="spatial", dt=dt, inertia=inertia)
            last_bad = np.zeros(n)
            end = np.full(n, np.nan)
            final = np.full((n, 3), np.nan)
            fail = np.zeros(n)
            done = np.zeros(n, bool)
            neg = None
            t0 = time.perf_counter()
            for t, b in rollout(
                env, "pose-following", [{"random_start": {"radius": 3.0}}] * n, seed=args.seed, profile="fast", lookahead=look
            ):
                aux = b.aux
                if neg is None:
                    neg = int(np.sum(b.obs[:, 15] < 0))
                speed = np.abs(aux[:, K.A_THETA_DOT] - 0.075)
                ok = (aux[:, K.A_PE] < 1e-3) & (aux[:, K.A_AE] < 1e-3) & (speed < 1e-4)
                last_bad[~done & ~ok] = t
                new = ~done & b.terminated
                end[new] = t
                final[new] = np.c_[aux[new, K.A_PE], aux[new, K.A_AE], speed[new]]
                fail[new] = aux[new, K.A_FAIL]
                done |= new
                if done.all() or t > 60.0:
                    break
            wall = time.perf_counter() - t0
            conv = int(np.sum((last_bad < end) & (fail == 0)))
            print(
                f"{label:8s} {dt:6.0e} {look:5.1f} {neg:7d} {conv:3d}/{n:<3d} {np.nanmax(final[:, 0]):9.2e} "
                f"{np.nanmax(final[:, 1]):9.2e} {np.nanmax(final[:, 2]):9.2e} {np.median(last_bad):10.2f} "
                f"{last_bad.max():10.2f} {np.nanmax(end):9.2f} {wall:7.2f}"
            )


def residual(dt, lookahead):
    from pf_gym.algebra import quat
    from pf_gym.envs import kernel as K

    env = gym.make(ENV_ID, reference="spatial", dt=dt)
    ref = env.unwrapped.reference
    v = 0.075
    start = {
        "theta": 0.0,
        "theta_dot": v,
        "v": v * ref.d_position(0.0),
        "w": v * quat.rotate(quat.conj(ref.attitude(0.0)), ref.omega(0.0)),
    }
    pe = ae = 0.0
    for _, b in rollout(env, "pose-following", [start], profile="fast", lookahead=lookahead):
        pe = max(pe, b.aux[0, K.A_PE])
        ae = max(ae, b.aux[0, K.A_AE])
        if b.terminated[0]:
            return pe, ae


def bench_residual(args: Args) -> None:
    print("\n## sampled-control residual on 'spatial', profile fast, from the moving reference pose")
    print(
        "   (largest position error ‖p_e‖ [m] / attitude error [rad] over the run; order = log(ratio)/log(dt ratio) against the previous dt)"
    )
    print(
        f"{'dt':>8s} | {'pe (look 0)':>11s} {'ae (look 0)':>11s} {'order':>5s} | {'pe (look .5)':>12s} {'ae (look .5)':>12s} {'order':>5s}"
    )
    prev = None
    for dt in args.dts:
        r0 = residual(dt, 0.0)
        r5 = residual(dt, 0.5)
        if prev is None:
            o0 = o5 = "   - "
        else:
            ratio = prev[2] / dt
            o0 = f"{math.log(prev[0][0] / r0[0]) / math.log(ratio):5.2f}"
            o5 = f"{math.log(prev[1][0] / r5[0]) / math.log(ratio):5.2f}"
        print(f"{dt:8.1e} | {r0[0]:11.2e} {r0[1]:11.2e} {o0} | {r5[0]:12.2e} {r5[1]:12.2e} {o5}")
        prev = (r0, r5, dt)


def main() -> None:
    args = parse_args()
    import pf_gym  # noqa: F401  (registers the env)

    bench_predict(args)
    if not args.skip_closed_loop:
        bench_convergence(args)
        bench_residual(args)


if __name__ == "__main__":
    main()
