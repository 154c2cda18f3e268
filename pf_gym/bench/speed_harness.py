"""Cost of the benchmark harness around a controller, and of a user-defined disturbance (rows of ``pf-gym speed``).

* ``harness, Python per-observation`` -- :func:`pf_gym.bench.episodes.run_batch`
  with a pure-Python controller that answers one observation per call: the wall
  time per body-step *beyond the controller's own predict* (time inside
  ``predict`` is measured and subtracted). This is everything the harness does
  around it: the compiled step of the plant, the metrics (all of
  :mod:`pf_gym.bench.metrics`, contour and lag included), trajectory recording
  every ``record_every`` periods, and the per-observation calls. Target ≤ 5 µs.
* ``harness + pose-following`` -- the same with the batched built-in
  controller, in body-steps per second (its predict included).
* ``Python disturbance`` -- the extra time per body-step of a trivial
  ``(t, state, theta, rng) -> (force, torque)`` callable
  (:mod:`pf_gym.model.user_disturbance`), on the single env.

Each row is the best of ``repeats`` timed runs (other processes only slow a run down).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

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
    from pf_gym.bench.episodes import run_batch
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
                f"≤ {OVERHEAD_TARGET_US:g} µs beyond predict" + ("  ok" if us <= OVERHEAD_TARGET_US else "  MISSED"),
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
