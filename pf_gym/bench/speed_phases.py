"""Cost of one body-step by phase (rows of ``pf-gym speed``): where the time of the vector env goes.

At ``N`` bodies of the default task (zero action), each phase is timed as its
own compiled loop over the same arrays, in CPU time of this process (other
processes on the machine then hardly change it), best of ``repeats``:

* ``RK4`` -- :func:`pf_gym.model.dynamics.rk4_body`, the integrator alone;
* ``reference table`` -- one :func:`~pf_gym.model.references.table.eval_into` per body;
* ``error`` -- the observation (:func:`pf_gym.envs.kernel.observe_row`: the
  dual-quaternion error, its scalars, the transverse distance) and its clipping;
* ``step, the rest`` -- the compiled step (:func:`pf_gym.envs.kernel.step_batch`)
  minus the three above: applied wrench, disturbances, divergence checks, reward;
* ``bookkeeping`` -- the vector env's ``step`` minus the compiled step (the
  returned copies, ``info``, autoreset);
* ``metrics`` -- the harness's running metrics (:class:`pf_gym.bench.accumulator.Accumulator`);
* ``controller (predict)`` -- the batched ``pose-following`` ``predict``;
* ``controller (fused)`` -- the extra cost of the law inside the step
  (:class:`baselines.ClosedLoopVectorEnv`'s step minus the vector env's).

The total is the vector env's step; its ratio to ``RK4`` is the practical
limit of this workload (the integrator is the one part no layout change removes).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba as nb
import numpy as np

from pf_gym.algebra.compiled import NJIT, NJIT_NORC
from pf_gym.envs import kernel as K
from pf_gym.model.dynamics import NX, THETA, input_parts, rk4_body
from pf_gym.model.references.table import NCH, eval_into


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
        K.observe_row(x[i], t[i], r[i], obs[i], aux[i], obs_noise[i])
        K.clip_obs(obs[i], c)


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
    from pf_gym.bench.accumulator import Accumulator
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
    step = _cpu_ns(lambda: K.step_batch(bodies, zero, data, cfg), n, calls, repeats)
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
