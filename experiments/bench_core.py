"""Micro-benchmarks of the core: one RK4 step, one dual-quaternion product, one state → error map.

Each row is the best of ``--repeat`` timings, divided by the number of operations
in the timed call (per body for the batched rows). Compiled functions are
called once before timing, so compilation is not counted.

    NUMBA_NUM_THREADS=1 python experiments/bench_core.py [--n 1024] [--repeat 7] [--reference spatial]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass
class Args:
    n: int = 1024
    """batch size of the batched rows"""
    repeat: int = 7
    """timings per row (the best one is reported)"""
    reference: str = "spatial"
    """reference of the error-conversion rows"""
    seed: int = 0
    """seed of the random states"""


def parse_args(argv=None) -> Args:
    d = Args()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=d.n, help="batch size of the batched rows")
    ap.add_argument("--repeat", type=int, default=d.repeat, help="timings per row (best reported)")
    ap.add_argument("--reference", default=d.reference, help="reference of the error rows")
    ap.add_argument("--seed", type=int, default=d.seed, help="seed of the random states")
    ns = ap.parse_args(argv)
    if ns.n < 1 or ns.repeat < 1:
        ap.error("--n and --repeat must be >= 1")
    return Args(n=ns.n, repeat=ns.repeat, reference=ns.reference, seed=ns.seed)


# --------------------------------------------------------------------------- compiled loops
def _compiled_loops():
    """Compile-on-demand helpers (defined here so that importing this file does no work)."""
    from pf_gym.algebra.compiled import dq_mul
    from pf_gym.model.dynamics import rk4_body
    from pf_gym.model.errors import body_error
    from pf_gym.model.references.table import NCH, eval_into

    @nb.njit(cache=False)
    def rk4_steps(x, f, tau, thdd, mass, J, Jinv, dt, steps):
        for _ in range(steps):
            rk4_body(x, f, tau, thdd, mass, J, Jinv, dt, 1)

    @nb.njit(cache=False)
    def dq_mul_rows(a, b, out):
        for i in range(a.shape[0]):
            r, d = dq_mul(
                (a[i, 0], a[i, 1], a[i, 2], a[i, 3]),
                (a[i, 4], a[i, 5], a[i, 6], a[i, 7]),
                (b[i, 0], b[i, 1], b[i, 2], b[i, 3]),
                (b[i, 4], b[i, 5], b[i, 6], b[i, 7]),
            )
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = r
            out[i, 4], out[i, 5], out[i, 6], out[i, 7] = d

    @nb.njit(cache=False)
    def errors_rows(x, tab, th0, h, out):
        r = np.empty(NCH)
        for i in range(x.shape[0]):
            eval_into(tab, th0, h, x[i, 13], r)
            er, ed, wea, web, _, _ = body_error(x[i], r)
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = er
            out[i, 4], out[i, 5], out[i, 6], out[i, 7] = ed
            out[i, 8], out[i, 9], out[i, 10] = wea
            out[i, 11], out[i, 12], out[i, 13] = web

    return rk4_steps, dq_mul_rows, errors_rows


# --------------------------------------------------------------------------- timing
def best_time(fn, ops: int, repeat: int) -> float:
    """Best seconds per operation of ``fn()`` (which performs ``ops`` operations)."""
    fn()  # warm-up (compilation, caches)
    calls = 1
    while True:  # calls per timing so that one timing lasts >= 20 ms
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        if time.perf_counter() - t0 >= 0.02:
            break
        calls *= 2
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / (calls * ops)


def fmt(seconds: float) -> str:
    return f"{seconds * 1e9:9.1f} ns" if seconds < 1e-6 else f"{seconds * 1e6:9.2f} µs"


def main(argv=None) -> list[tuple[str, str, float]]:
    args = parse_args(argv)
    from pf_gym.algebra import dq
    from pf_gym.model.dynamics import NU, integrate, make_state, rk4_batch
    from pf_gym.model.errors import body_error, state_to_error
    from pf_gym.model.references import make_reference

    rng = np.random.default_rng(args.seed)
    n = args.n
    ref = make_reference(args.reference)
    tab = ref.table()

    def states(k):
        q = rng.standard_normal((k, 4))
        return make_state(
            p=rng.uniform(-2, 2, (k, 3)),
            v=rng.uniform(-1, 1, (k, 3)),
            q=q / np.linalg.norm(q, axis=1, keepdims=True),
            w=rng.uniform(-3, 3, (k, 3)),
            theta=rng.uniform(ref.theta0, ref.thetaf, k),
            theta_dot=rng.uniform(0, 1, k),
        )

    xb = states(n)
    x1 = xb[0].copy()
    ub = np.concatenate([rng.uniform(-2, 2, (n, 3)), rng.uniform(-0.02, 0.02, (n, 3)), rng.uniform(-1, 1, (n, 1))], axis=1)
    u1 = ub[0].copy()
    assert ub.shape == (n, NU)
    J = np.diag([0.01, 0.02, 0.03])
    Jinv = np.linalg.inv(J)
    Jb, Jinvb, mb = np.broadcast_to(J, (n, 3, 3)).copy(), np.broadcast_to(Jinv, (n, 3, 3)).copy(), np.ones(n)
    dt = 1e-3
    rk4_steps, dq_mul_rows, errors_rows = _compiled_loops()
    steps = 1000

    qa, qb = dq.from_pose(xb[:, 0:3], xb[:, 6:10]), dq.from_pose(xb[::-1, 0:3], xb[::-1, 6:10])
    qa1, qb1 = qa[0].copy(), qb[0].copy()
    qout = np.empty_like(qa)
    eout = np.empty((n, 14))
    r1 = tab.evaluate(x1[13])
    x_loop = x1.copy()
    x_batch = xb.copy()
    f1, tau1 = tuple(u1[0:3]), tuple(u1[3:6])

    rows = [
        ("RK4 step", "integrate(), single body", best_time(lambda: integrate(x1, u1, dt, inertia=J), 1, args.repeat)),
        ("RK4 step", f"integrate(), N={n}, per body", best_time(lambda: integrate(xb, ub, dt, inertia=J), n, args.repeat)),
        (
            "RK4 step",
            "compiled rk4_body in a compiled loop",
            best_time(lambda: rk4_steps(x_loop, f1, tau1, u1[6], 1.0, J, Jinv, dt, steps), steps, args.repeat),
        ),
        (
            "RK4 step",
            f"compiled rk4_batch, N={n}, per body",
            best_time(lambda: rk4_batch(x_batch, ub, mb, Jb, Jinvb, dt, 1), n, args.repeat),
        ),
        ("dq product", "dq.mul, single", best_time(lambda: dq.mul(qa1, qb1), 1, args.repeat)),
        ("dq product", f"dq.mul, N={n}, per product", best_time(lambda: dq.mul(qa, qb), n, args.repeat)),
        (
            "dq product",
            f"compiled dq_mul in a loop, N={n}, per product",
            best_time(lambda: dq_mul_rows(qa, qb, qout), n, args.repeat),
        ),
        (
            "state → error",
            f"state_to_error ({args.reference}), single",
            best_time(lambda: state_to_error(x1, ref), 1, args.repeat),
        ),
        (
            "state → error",
            f"state_to_error ({args.reference}), N={n}, per body",
            best_time(lambda: state_to_error(xb, ref), n, args.repeat),
        ),
        ("state → error", "compiled body_error, single call from Python", best_time(lambda: body_error(x1, r1), 1, args.repeat)),
        (
            "state → error",
            f"compiled eval_into + body_error loop, N={n}, per body",
            best_time(lambda: errors_rows(xb, tab.data, tab.theta0, tab.h, eout), n, args.repeat),
        ),
    ]

    # the compiled batch agrees with the numpy reference (so the timings compare like with like)
    qe, we = state_to_error(xb, ref)
    assert np.allclose(eout[:, :8], qe, atol=1e-6) and np.allclose(qout, dq.mul(qa, qb), atol=1e-12)

    w1 = max(len(r[0]) for r in rows)
    w2 = max(len(r[1]) for r in rows)
    print(
        f"pf_gym core micro-benchmarks (numba {nb.__version__}, {nb.config.NUMBA_NUM_THREADS} thread(s), best of {args.repeat})"
    )
    print(f"{'operation':<{w1}}  {'variant':<{w2}}  {'time / op':>12}")
    print("-" * (w1 + w2 + 16))
    for op, variant, t in rows:
        print(f"{op:<{w1}}  {variant:<{w2}}  {fmt(t):>12}")
    return rows


if __name__ == "__main__":
    main()
