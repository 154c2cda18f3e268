"""Throughput of the envs: steps per second, against Gymnasium's Pendulum-v1.

One run prints, in env-steps per second (a vector step of ``N`` bodies counts
``N``, minus the bodies being autoreset, as ``gymnasium.utils.performance``
counts them):

* ``Pendulum-v1`` through ``gym.make`` with a zero action (the yardstick);
* ``pf_gym/PoseFollowing-v0`` through ``gym.make`` with a zero action;
* the same single env in closed loop with the ``pose-following`` controller;
* the vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)
  at each ``N`` of ``--sizes``, with a zero action and in closed loop with the
  batched ``pose-following`` controller (one ``predict`` on ``(N, 31)`` per step),
  and the same closed loop fused into the step (:class:`baselines.ClosedLoopVectorEnv`:
  one compiled call per step for plant and controller);
* with ``--threads T``, the vector env stepped by ``T`` threads as well;
* the harness around a controller (:mod:`pf_gym.bench.speed.throughput`): its
  overhead per body-step for a pure-Python per-observation controller beyond
  the controller's own ``predict`` (target ≤ 5 µs), the batched built-in in the
  harness, and the extra cost of a Python disturbance callable;

the episodes table at scale (:mod:`pf_gym.bench.speed.storage`: bytes per episode, seconds to write 10⁶ rows
while a run goes and at its end, against the targets); the cost of one body-step by phase (:mod:`pf_gym.bench.speed.throughput`: RK4,
reference table, error, the rest of the step, vector-env bookkeeping, metrics,
controller) and its ratio to RK4 alone; and each rate divided by
Pendulum-v1's, with the project's speed targets. Every
row is the best of ``--repeats`` timed blocks (other processes on the machine
only ever slow a block down); episodes that end are reset inside the timed loop.
Compilation and the first resets happen before timing.

    NUMBA_NUM_THREADS=1 python experiments/bench_speed.py [--sizes 1,64,1024,8192] [--seconds 1] [--quick]
    pf-gym speed --quick
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT, NJIT_NORC
from pf_gym.bench.speed.storage import excess
from pf_gym.envs import kernel
from pf_gym.model.dynamics import NX, THETA, input_parts, rk4_body
from pf_gym.model.references.table import NCH, eval_into

ENV_ID = "pf_gym/PoseFollowing-v0"
#: the speed targets (README, Speed): (case, N or None) -> (kind, value); kind "ratio" is × Pendulum-v1, "rate" env-steps/s
TARGETS = {
    ("single, zero action", None): ("ratio", 2.0),
    ("single + pose-following", None): ("ratio", 1.5),
    ("vector, zero action", 8192): ("rate", 5_000_000.0),
    ("vector + pose-following, fused", 8192): ("rate", 2_500_000.0),
}


def shortfall(got: float, target: float, kind: str) -> str:
    """``ok``, or by how much ``got`` falls short of the lower bound ``target`` (``kind`` "ratio": × Pendulum-v1;
    "rate": env-steps/s) and the fraction of it reached."""
    if got >= target:
        return "ok"
    by = f"{target - got:.2g}× Pendulum" if kind == "ratio" else f"{target - got:,.0f}/s"
    return f"MISSED by {by} ({got / target:.0%} of it)"


@dataclass
class Args:
    sizes: tuple = (1, 64, 1024, 8192)
    """numbers of bodies of the vector-env rows"""
    seconds: float = 1.0
    """timed seconds per block"""
    repeats: int = 3
    """timed blocks per row (the best is reported)"""
    steps: int | None = None
    """if set, each block is this many env-steps instead of ``seconds`` long"""
    threads: int = 1
    """if > 1, also time the vector env stepped by this many threads"""
    reference: str = "spatial"
    """reference of the PoseFollowing-v0 env"""
    profile: str = "fast"
    """velocity profile of the pose-following controller"""
    json: str | None = None
    """write the rows to this JSON file"""
    check: bool = False
    """exit with status 1 if a target is missed"""
    quick: bool = False
    """a fast smoke run: only the sizes <= 1024; 0.25 s blocks; 2 repeats"""
    storage_rows: int | None = None
    """rows of the episodes-table rows (:mod:`pf_gym.bench.speed.storage`); None: 10⁶, 10⁵ for a smoke run; 0: skip"""


@dataclass
class Row:
    case: str
    n: int | None
    rate: float
    """env-steps per second"""
    threads: int = 1
    reset_ms: float | None = None
    """wall time of one full reset of the vector env (ms)"""
    ratio: float | None = None
    target: str = ""
    ok: bool | None = None


def parse_args(argv=None) -> Args:
    d = Args()
    ap = argparse.ArgumentParser(prog="pf-gym speed", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--sizes", default=",".join(map(str, d.sizes)), help="comma-separated N of the vector-env rows (default %(default)s)"
    )
    ap.add_argument("--seconds", type=float, default=d.seconds, help="timed seconds per block (default %(default)s)")
    ap.add_argument("--repeats", type=int, default=d.repeats, help="timed blocks per row, best reported (default %(default)s)")
    ap.add_argument("--steps", type=int, default=None, help="env-steps per block instead of --seconds")
    ap.add_argument(
        "--threads",
        type=int,
        default=d.threads,
        help="also time the vector env with this many threads (sizes >= 2 x pf_gym.envs.vector.MIN_ROWS_PER_THREAD)",
    )
    ap.add_argument("--reference", default=d.reference, help="reference of the env (default %(default)s)")
    ap.add_argument("--profile", default=d.profile, help="velocity profile of the controller (default %(default)s)")
    ap.add_argument("--json", default=None, help="write the results to this JSON file")
    ap.add_argument("--check", action="store_true", help="exit with status 1 if a target is missed")
    ap.add_argument("--quick", action="store_true", help="smoke run: sizes <= 1024 only, 0.25 s blocks, 2 repeats")
    ap.add_argument(
        "--storage-rows",
        type=int,
        default=None,
        help="rows the episodes table is written with (default 10^6; 10^5 with --quick or blocks under 0.25 s; 0 skips it)",
    )
    ns = ap.parse_args(argv)
    try:
        sizes = tuple(int(s) for s in ns.sizes.split(",") if s.strip())
    except ValueError:
        ap.error(f"--sizes must be comma-separated integers, got {ns.sizes!r}")
    seconds, repeats = ns.seconds, ns.repeats
    if ns.quick:
        sizes = tuple(s for s in sizes if s <= 1024) or (1,)
        seconds, repeats = min(seconds, 0.25), min(repeats, 2)
    if not sizes or any(s < 1 for s in sizes):
        ap.error("--sizes must be integers >= 1")
    if not 0 < seconds <= MAX_SECONDS:
        ap.error(f"--seconds must be a number in (0, {MAX_SECONDS:g}] (timed seconds per block), got {ns.seconds!r}")
    if ns.storage_rows is not None and not 0 <= ns.storage_rows <= 10_000_000:
        ap.error(f"--storage-rows must be an integer in [0, 10^7], got {ns.storage_rows}")
    if repeats < 1 or (ns.steps is not None and ns.steps < 1) or ns.threads < 1:
        ap.error(f"--repeats, --steps and --threads must be >= 1, got {repeats}, {ns.steps} and {ns.threads}")
    _check_names(ap, ns)
    return Args(
        sizes=sizes,
        seconds=seconds,
        repeats=repeats,
        steps=ns.steps,
        threads=ns.threads,
        reference=ns.reference,
        profile=ns.profile,
        json=ns.json,
        check=ns.check,
        quick=ns.quick,
        storage_rows=ns.storage_rows if ns.storage_rows is not None else (100_000 if ns.quick or seconds < 0.25 else 1_000_000),
    )


#: the longest timed block (``--seconds``): an hour
MAX_SECONDS = 3600.0


def _check_names(ap, ns) -> None:
    """``--reference`` and ``--profile`` among the built-in names, ``--json`` writable: before any row is timed."""
    from baselines.profiles import PRESETS
    from pf_gym.model.references import REFERENCES

    if ns.reference not in REFERENCES:
        ap.error(f"--reference: unknown reference {ns.reference!r}; valid names: {sorted(REFERENCES)}")
    if ns.profile not in PRESETS:
        ap.error(f"--profile: unknown profile {ns.profile!r}; valid names: {sorted(PRESETS)}")
    if ns.json is not None:
        path = os.path.abspath(ns.json)
        if os.path.isdir(path):
            ap.error(f"--json: {ns.json!r} is a folder; give a file name")
        probe = f"{path}.{os.getpid()}.probe"
        try:
            with open(probe, "w"):
                pass
            os.unlink(probe)
        except OSError as e:
            ap.error(f"--json: cannot write {ns.json!r}: {e.strerror or e}")


def machine() -> dict:
    """CPU model, core count and library versions of this run."""
    import gymnasium
    import numba

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {
        "cpu": cpu,
        "nproc": usable,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "gymnasium": gymnasium.__version__,
        "NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "unset"),
        "loadavg": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
    }


def _time_blocks(step_block, chunk: int, n: int, args: Args) -> float:
    """Best env-steps/s over ``args.repeats`` blocks.

    ``step_block(k)`` makes ``k`` step calls of ``n`` bodies and returns the env-steps done;
    a block is ``args.steps`` env-steps, or as many chunks of ``chunk`` calls as fit in
    ``args.seconds``.
    """
    best = 0.0
    for _ in range(args.repeats):
        steps = 0
        t0 = time.perf_counter()
        if args.steps is not None:
            while steps < args.steps:
                steps += step_block(min(chunk, -(-(args.steps - steps) // n)))
        else:
            while True:
                steps += step_block(chunk)
                if time.perf_counter() - t0 >= args.seconds:
                    break
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def bench_single(env, policy=None, args: Args | None = None) -> float:
    """Steps/s of a single env with a zero action, or with ``policy(obs) -> action``."""
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    state = {"obs": env.reset(seed=0)[0]}

    def block(k: int) -> int:
        obs = state["obs"]
        for _ in range(k):
            a = zero if policy is None else policy(obs)
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                obs, _ = env.reset()
        state["obs"] = obs
        return k

    block(50)  # warm up (compilation, caches)
    return _time_blocks(block, 500, 1, args)


def bench_vector(venv, policy=None, args: Args | None = None) -> float:
    """Env-steps/s of a vector env with zero actions, with ``policy(obs) -> actions``, or (``policy="fused"``) ``step()``."""
    n = venv.num_envs
    zero = np.zeros(venv.action_space.shape)
    state = {"obs": venv.reset(seed=0)[0], "prev_done": np.zeros(n, dtype=bool)}

    def block(k: int) -> int:
        obs, prev, steps = state["obs"], state["prev_done"], 0
        for _ in range(k):
            if policy == "fused":
                obs, _, term, trunc, _ = venv.step()
            else:
                obs, _, term, trunc, _ = venv.step(zero if policy is None else policy(obs))
            steps += n - int(np.count_nonzero(prev))  # NEXT_STEP: reset bodies did not step
            prev = term | trunc
        state["obs"], state["prev_done"] = obs, prev
        return steps

    block(3)
    return _time_blocks(block, max(1, 20_000 // n), n, args)


def _controller(env, args: Args):
    import baselines

    ctrl = baselines.make("pose-following", env, profile=args.profile)
    return lambda obs: ctrl.predict(obs)[0]


def _closed_loop(n: int, threads: int, args: Args):
    import baselines

    return baselines.ClosedLoopVectorEnv(
        n,
        controller="pose-following",
        controller_params={"profile": args.profile},
        reference=args.reference,
        threads=threads,
        max_episode_steps=120_000,  # as gym.make_vec passes the registered limit to the vector env
    )


def run(args: Args, out=None) -> tuple[dict, list[Row]]:
    """Time every row; print each as it completes. Returns ``(machine(), rows)`` (the harness rows in ``machine()["harness"]``)."""
    out = sys.stdout if out is None else out
    import gymnasium as gym

    import pf_gym  # noqa: F401  (registers the env ids)

    info = machine()
    print(
        f"machine: {info['cpu']}, {info['nproc']} cores usable; Python {info['python']}, numpy {info['numpy']}, "
        f"numba {info['numba']}, gymnasium {info['gymnasium']}; NUMBA_NUM_THREADS={info['NUMBA_NUM_THREADS']}; "
        f"load average {info['loadavg']} (other processes slow the rows down)",
        file=out,
    )
    print(
        f"blocks: {args.repeats} × {f'{args.steps} env-steps' if args.steps else f'{args.seconds:g} s'} per row, best reported; "
        f"reference {args.reference!r}, controller pose-following/{args.profile}",
        file=out,
    )
    print(f"{'case':<28} {'N':>6} {'thr':>3} {'env-steps/s':>13} {'× Pendulum':>11} {'reset ms':>9}  target", file=out)
    rows: list[Row] = []

    def emit(row: Row) -> None:
        rows.append(row)
        row.ratio = row.rate / rows[0].rate
        key = next((k for k in TARGETS if k[0] == row.case and (k[1] is None or k[1] == row.n)), None)
        if key is not None:
            kind, value = TARGETS[key]
            got = row.ratio if kind == "ratio" else row.rate
            row.ok = got >= value
            row.target = (f"≥ {value:g}× Pendulum" if kind == "ratio" else f"≥ {value:,.0f}") + "  " + shortfall(got, value, kind)
        n = "" if row.n is None else str(row.n)
        reset = "" if row.reset_ms is None else f"{row.reset_ms:9.1f}"
        print(
            f"{row.case:<28} {n:>6} {row.threads:>3} {row.rate:>13,.0f} {row.ratio:>11.2f} {reset:>9}  {row.target}",
            file=out,
            flush=True,
        )

    env = gym.make("Pendulum-v1")
    emit(Row("Pendulum-v1, zero action", None, bench_single(env, args=args)))
    env.close()
    env = gym.make(ENV_ID, reference=args.reference)
    emit(Row("single, zero action", None, bench_single(env, args=args)))
    emit(Row("single + pose-following", None, bench_single(env, _controller(env, args), args=args)))
    env.close()

    configs = [(n, 1) for n in args.sizes]
    if args.threads > 1:
        from pf_gym.envs.vector import MIN_ROWS_PER_THREAD

        configs += [(n, args.threads) for n in args.sizes if n >= 2 * MIN_ROWS_PER_THREAD]
    for n, threads in configs:
        venv = gym.make_vec(
            ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", reference=args.reference, threads=threads
        )
        t0 = time.perf_counter()
        venv.reset(seed=0)
        reset_ms = 1e3 * (time.perf_counter() - t0)
        emit(Row("vector, zero action", n, bench_vector(venv, args=args), threads=threads, reset_ms=reset_ms))
        emit(Row("vector + pose-following", n, bench_vector(venv, _controller(venv, args), args=args), threads=threads))
        venv.close()
        loop = _closed_loop(n, threads, args)
        emit(Row("vector + pose-following, fused", n, bench_vector(loop, "fused", args=args), threads=threads))
        loop.close()

    harness = harness_rows(repeats=args.repeats, seconds=2.0 if args.quick else 4.0, profile=args.profile)
    print_rows(harness, out)
    info["harness"] = [asdict(r) for r in harness]

    n_phase = max(args.sizes)
    phases = phase_rows(n_phase, repeats=args.repeats, reference=args.reference)
    print_phases(phases, out, n_phase)
    info["phases"] = {"n": n_phase, "rows": [asdict(r) for r in phases]}

    n_rows = 1_000_000 if args.storage_rows is None else args.storage_rows
    if n_rows:
        from pf_gym.bench.speed.storage import print_storage, storage_rows

        storage = storage_rows(n_rows, dict_rows=min(20_000, max(1_000, n_rows // 10)))
        print_storage(storage, out, n_rows)
        info["storage"] = {"rows": n_rows, "measures": [asdict(r) for r in storage]}
    return info, rows


def main(argv=None) -> int:
    """Entry point of ``experiments/bench_speed.py`` and ``pf-gym speed``."""
    args = parse_args(argv)
    info, rows = run(args)
    missed = [r for r in rows if r.ok is False] + [Row(h["case"], h["n"], 0.0) for h in info["harness"] if h["ok"] is False]
    missed += [Row(m["measure"], None, 0.0) for m in info.get("storage", {}).get("measures", []) if m["ok"] is False]
    if args.json:
        from pf_gym.bench.run.files import write_json

        write_json(args.json, {"machine": info, "args": asdict(args), "rows": [asdict(r) for r in rows]})
    if missed:
        print(f"{len(missed)} target(s) missed: " + "; ".join(r.case + ("" if r.n is None else f" N={r.n}") for r in missed))
    return 1 if (args.check and missed) else 0


if __name__ == "__main__":
    raise SystemExit(main())


# ----------------------------------------------------------------------------------------------------
# Cost of the benchmark harness around a controller, and of a user-defined disturbance (rows of ``pf-gym speed``).
#
# * ``harness, Python per-observation`` -- :func:`pf_gym.bench.run.episodes.run_batch`
#   with a pure-Python controller that answers one observation per call: the wall
#   time per body-step *beyond the controller's own predict* (time inside
#   ``predict`` is measured and subtracted). This is everything the harness does
#   around it: the compiled step of the plant, the metrics (all of
#   :mod:`pf_gym.bench.run.metrics`, contour and lag included), trajectory recording
#   every ``record_every`` periods, and the per-observation calls. Target ≤ 5 µs.
# * ``harness + pose-following`` -- the same with the batched built-in
#   controller, in body-steps per second (its predict included).
# * ``Python disturbance`` -- the extra time per body-step of a trivial
#   ``(t, state, theta, rng) -> (force, torque)`` callable
#   (:mod:`pf_gym.model.user_disturbance`), on the single env.
#
# Each row is the best of ``repeats`` timed runs (other processes only slow a run down).

#: target of the per-observation overhead (µs per body-step beyond predict)
OVERHEAD_TARGET_US = 5.0
_ZERO = np.zeros(7)


@dataclass
class HarnessRow:
    case: str
    n: int
    us_per_step: float
    """µs per body-step (beyond predict for the per-observation row)"""
    record_every: int = 0
    target: str = ""
    ok: bool | None = None


class _PerObservation:
    """A pure-Python controller: one observation per call, constant action; counts its own time."""

    batched = False
    inside = 0.0

    def __init__(self, env=None):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        t0 = time.perf_counter()
        a = _ZERO if observation.shape == (31,) else None
        _PerObservation.inside += time.perf_counter() - t0
        return a, state


def _gust(t, state, theta, rng):
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def _best(fn, repeats: int) -> float:
    fn()  # compile, warm caches
    return min(fn() for _ in range(repeats))


def harness_rows(repeats: int = 3, seconds: float = 2.0, reference: str = "sine", profile: str = "fast") -> list[HarnessRow]:
    """Time the harness rows (module docstring); ``seconds`` of simulated time per episode at dt = 1 ms."""
    import baselines
    from pf_gym.bench.run.episodes import run_batch
    from pf_gym.envs.pose_following import PoseFollowingEnv

    dt = 1e-3
    rows = []
    for n, rec in ((1, 0), (1, 10), (16, 0), (16, 10)):
        env = PoseFollowingEnv(reference=reference, dt=dt, max_time=seconds * (4 if n == 1 else 1))  # setup amortized

        def once(n=n, rec=rec, env=env):
            _PerObservation.inside = 0.0
            t0 = time.perf_counter()
            res = run_batch(env, _PerObservation(), [{}] * n, list(range(n)), record_every=rec, factory=_PerObservation)
            wall = time.perf_counter() - t0
            steps = sum(r["duration"] for r in res) / dt
            return (wall - _PerObservation.inside) / steps * 1e6

        us = _best(once, repeats)
        rows.append(
            HarnessRow(
                "harness, Python per-observation",
                n,
                us,
                rec,
                f"≤ {OVERHEAD_TARGET_US:g} µs beyond predict  " + excess(us, OVERHEAD_TARGET_US, "µs"),
                us <= OVERHEAD_TARGET_US,
            )
        )
    for n in (1, 64, 1024):
        env = PoseFollowingEnv(reference=reference, dt=dt, max_time=seconds if n < 64 else seconds / 8)
        ctrl = baselines.make("pose-following", env, profile=profile)

        def once(n=n, env=env, ctrl=ctrl):
            t0 = time.perf_counter()
            res = run_batch(env, ctrl, [{}] * n, list(range(n)), record_every=0)
            return (time.perf_counter() - t0) / (sum(r["duration"] for r in res) / dt) * 1e6

        rows.append(HarnessRow("harness + pose-following", n, _best(once, repeats)))
    plain = PoseFollowingEnv(reference=reference, dt=dt)
    gusty = PoseFollowingEnv(reference=reference, dt=dt, disturbances=[_gust])

    def per_step(env, k=2000):
        env.reset(seed=0)
        zero = np.zeros(7)
        t0 = time.perf_counter()
        for _ in range(k):
            env.step(zero)
        return (time.perf_counter() - t0) / k * 1e6

    extra = _best(lambda: per_step(gusty), repeats) - _best(lambda: per_step(plain), repeats)
    rows.append(HarnessRow("Python disturbance (extra)", 1, extra))
    return rows


def print_rows(rows: list[HarnessRow], out) -> None:
    print(f"\n{'harness case':<34} {'N':>5} {'rec':>4} {'µs/body-step':>13}  target", file=out)
    for r in rows:
        print(f"{r.case:<34} {r.n:>5} {r.record_every:>4} {r.us_per_step:>13.3f}  {r.target}", file=out, flush=True)


# ----------------------------------------------------------------------------------------------------
# Cost of one body-step by phase (rows of ``pf-gym speed``): where the time of the vector env goes.
#
# At ``N`` bodies of the default task (zero action), each phase is timed as its
# own compiled loop over the same arrays, in CPU time of this process (other
# processes on the machine then hardly change it), best of ``repeats``:
#
# * ``RK4`` -- :func:`pf_gym.model.dynamics.rk4_body`, the integrator alone;
# * ``reference table`` -- one :func:`~pf_gym.model.references.table.eval_into` per body;
# * ``error`` -- the observation (:func:`pf_gym.envs.kernel.observe_row`: the
#   dual-quaternion error, its scalars, the transverse distance) and its clipping;
# * ``step, the rest`` -- the compiled step (:func:`pf_gym.envs.kernel.step_batch`)
#   minus the three above: applied wrench, disturbances, divergence checks, reward;
# * ``bookkeeping`` -- the vector env's ``step`` minus the compiled step (the
#   returned copies, ``info``, autoreset);
# * ``metrics`` -- the harness's running metrics (:class:`pf_gym.bench.run.metrics.Accumulator`);
# * ``controller (predict)`` -- the batched ``pose-following`` ``predict``;
# * ``controller (fused)`` -- the extra cost of the law inside the step
#   (:class:`baselines.ClosedLoopVectorEnv`'s step minus the vector env's).
#
# The total is the vector env's step; its ratio to ``RK4`` is the practical
# limit of this workload (the integrator is the one part no layout change removes).


@dataclass
class PhaseRow:
    phase: str
    ns_per_body_step: float


@nb.njit(**NJIT_NORC)
def _rk4_rows(x, u, mass, J, Jinv, dt, substeps):
    for i in range(x.shape[0]):
        f, tau, thdd = input_parts(u[i])
        rk4_body(x[i], f, tau, thdd, mass[i], J[i], Jinv[i], dt, substeps)


@nb.njit(**NJIT_NORC)
def _table_rows(x, data, th0, h, out):
    for i in range(x.shape[0]):
        eval_into(data, th0, h, x[i, THETA], out[i])


@nb.njit(**NJIT_NORC)
def _error_rows(x, t, r, obs, aux, obs_noise, cfg):
    c = cfg[0]
    for i in range(x.shape[0]):
        kernel.observe_row(x[i], t[i], r[i], obs[i], aux[i], obs_noise[i])
        kernel.clip_obs(obs[i], c)


@nb.njit(**NJIT)
def _table_scratch(n):
    return np.empty((n, NCH))


def _cpu_ns(fn, n: int, calls: int, repeats: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(calls):
            fn()
        best = min(best, (time.process_time() - t0) / calls)
    return best / n * 1e9


def phase_rows(n: int = 8192, repeats: int = 5, calls: int = 10, reference: str = "spatial") -> list[PhaseRow]:
    """The per-phase cost (ns per body-step) at ``n`` bodies (module docstring)."""
    import baselines
    from pf_gym.bench.run.metrics import Accumulator
    from pf_gym.envs.vector import PoseFollowingVectorEnv

    venv = PoseFollowingVectorEnv(n, reference=reference)
    venv.reset(seed=0)
    b = venv._batch
    cfg = b.step_cfg
    c = cfg[0]
    zero = np.zeros((n, 7))
    x = b.x.copy()
    mass, J, Jinv = b.mass, b.J, b.Jinv
    tab = _table_scratch(n)
    obs, aux = b.obs.copy(), b.aux.copy()
    data = b._table_data
    _table_rows(b.x, data, c["theta0"], c["h"], tab)
    rk4 = _cpu_ns(lambda: _rk4_rows(x, zero, mass, J, Jinv, float(c["dt"]), int(c["substeps"])), n, calls, repeats)
    table = _cpu_ns(lambda: _table_rows(b.x, data, c["theta0"], c["h"], tab), n, calls, repeats)
    error = _cpu_ns(lambda: _error_rows(b.x, b.t, tab, obs, aux, b.obs_noise, cfg), n, calls, repeats)
    bodies = b.bodies
    step = _cpu_ns(lambda: kernel.step_batch(bodies, zero, data, cfg), n, calls, repeats)
    total = _cpu_ns(lambda: venv.step(zero), n, calls, repeats)
    plant = venv.plant
    acc = Accumulator(n, plant.table, dt=plant.dt, pulses=b.pulses)
    acc.begin(b.t, b.x, b.aux, b.obs)
    metrics = _cpu_ns(lambda: acc.update(b.x, b.aux, b.obs, b.truncated), n, calls, repeats)
    ctrl = baselines.make("pose-following", venv)
    predict = _cpu_ns(lambda: ctrl.predict(b.obs), n, calls, repeats)
    venv.close()
    loop = baselines.ClosedLoopVectorEnv(n, reference=reference)
    loop.reset(seed=0)
    fused = _cpu_ns(loop.step, n, calls, repeats) - total
    loop.close()
    rows = [
        PhaseRow("RK4", rk4),
        PhaseRow("reference table", table),
        PhaseRow("error (observation)", error),
        PhaseRow("step, the rest", step - rk4 - table - error),
        PhaseRow("bookkeeping (vector env)", total - step),
        PhaseRow("total: vector env step", total),
        PhaseRow("metrics (harness)", metrics),
        PhaseRow("controller (predict)", predict),
        PhaseRow("controller (fused)", fused),
    ]
    assert x.shape[1] == NX
    return rows


def print_phases(rows: list[PhaseRow], out, n: int) -> None:
    rk4 = rows[0].ns_per_body_step
    print(f"\n{'cost per body-step (N = ' + str(n) + ', CPU time)':<40} {'ns':>8} {'× RK4':>7}", file=out)
    for r in rows:
        print(f"{r.phase:<40} {r.ns_per_body_step:>8.1f} {r.ns_per_body_step / rk4:>7.2f}", file=out, flush=True)
