"""Batched closed-loop episodes: all starts and seeds of one variant as one batch.

:func:`run_batch` steps ``N`` bodies with :class:`pf_gym.envs.simulator.Batch` -- the
compiled kernel of ``PoseFollowing-v0``, so the maths is the env's -- and asks
the controller for all ``N`` actions at once when its ``predict`` accepts a
batch (the baselines do), one row at a time otherwise. Episode ``i`` uses the
generator ``gymnasium.utils.seeding.np_random(seed_i)``, exactly as
``env.reset(seed=seed_i, options=options_i)`` would, so every controller run
with the same seeds and starts meets the same start states and disturbance
draws (common random numbers), and any episode can be re-run in the plain env.

Bodies that finish (θ reached θf, diverged, time limit, or a stop criterion)
are frozen: their metrics are taken at that step and their rows are dropped
from the batch (compaction). An exception or a non-finite action from the
controller for one row ends that episode only, recorded as an error.

Statuses (:data:`STATUSES`): ``completed`` -- θ reached θf − theta_tolerance
with the body within the task's ``arrival_radius`` when it sets one (the row's
``arrived``); ``converged`` -- the success criterion stopped it; ``failed`` --
the task's own criterion ended it (``failure`` "left the tube" or "finished
off the path"); ``diverged`` -- a divergence bound or a non-finite state;
``timeout``; ``error``; ``interrupted``. ``completion_time`` is null unless the
episode completed or converged after θ reached θf.
"""

from __future__ import annotations

import math
import traceback

import numpy as np
from gymnasium.utils import seeding

from baselines.fused import fused_law
from pf_gym.bench.accumulator import Accumulator
from pf_gym.bench.controllers import profile_of
from pf_gym.bench.metrics import S_DONE, S_TDE
from pf_gym.bench.predictor import Predictor, non_finite_rows
from pf_gym.bench.recorder import ALL, DONE, RUNNING, TRAJ_COLUMNS, TRAJ_WIDTH, Recorder, trajectory_dict  # noqa: F401 - re-exported
from pf_gym.envs import kernel as K
from pf_gym.envs.simulator import Batch
from pf_gym.model.dynamics import NU, THETA
from pf_gym.model.score import episode_score

STATUSES = ("completed", "converged", "failed", "timeout", "diverged", "error", "interrupted")
FAILED = ("failed", "timeout", "diverged", "error", "interrupted")
#: failure codes of the task's own criteria (a tube, an arrival radius): status "failed", not "diverged"
TASK_FAILURES = (K.FAIL_TUBE, K.FAIL_OFF_PATH)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a batch; ``results`` holds every episode (the unfinished ones as ``"interrupted"``)."""

    def __init__(self, results):
        super().__init__("interrupted")
        self.results = results

    def __reduce__(self):  # keep the results when sent back from a worker process
        return (Interrupted, (self.results,))


def _ours(controller) -> bool:
    """A controller of this project (baselines, learned): it keeps no reference to the observation it is given."""
    return type(controller).__module__.split(".")[0] in ("baselines", "pf_gym")


def run_batch(
    env,
    controller,
    options: list,
    seeds: list,
    *,
    record_every: int = 10,
    early_time: float = 3.0,
    convergence_threshold: float = 1e-2,
    success=None,
    report=None,
    factory=None,
    contour_check_every: int | None = None,
) -> list[dict]:
    """Run ``len(seeds)`` episodes of ``controller`` in ``env``'s task as one batch.

    ``options[i]`` are the reset options of episode ``i``. ``success =
    (position_tol, attitude_tol, theta_dot_tol)`` stops an episode as
    ``"converged"`` once ‖p_e‖, the attitude angle and |θ̇ − θ_vd| are all below
    them (θ̇ condition skipped without a profile). ``report(sim_seconds)`` is
    called now and then with the simulated time done. ``factory()`` makes a
    fresh controller, for a per-observation controller's one-instance-per-episode
    (:mod:`pf_gym.bench.predictor`). Returns, per episode, a dict with
    ``status``, ``failure``, the metrics of :mod:`pf_gym.bench.accumulator`,
    ``score``, ``start_*`` values and ``trajectory`` (dict of arrays, or ``None``
    when ``record_every`` is 0).
    """
    cfg = env.config
    n = len(seeds)
    if len(options) != n:
        raise ValueError(f"options and seeds must have the same length, got {len(options)} and {n}")
    dt, max_time, ref = cfg.dt, cfg.max_time, cfg.reference
    plant = cfg.plant
    theta_goal = ref.thetaf - cfg.theta_tolerance
    b = Batch(cfg, n)
    b.strict_disturbances = False  # a failing user disturbance ends its episode only
    rngs = [seeding.np_random(int(s))[0] for s in seeds]
    bad_start = _reset(b, rngs, list(options), seeds)
    profile = profile_of(controller)
    if hasattr(controller, "reset"):
        controller.reset()
    ids = np.arange(n)
    out: list = [None] * n
    share = (env, getattr(env, "unwrapped", env), cfg, plant, plant.reference, plant.table, plant.table.data)
    pred = Predictor(controller, n, factory=factory, share=share, copy_obs=not _ours(controller))
    acc = Accumulator(
        n,
        plant.table,
        dt=dt,
        closed=ref.closed,
        theta_goal=theta_goal,
        early_time=early_time,
        convergence_threshold=convergence_threshold,
        profile=profile,
        pulses=b.pulses,
        success=success,
        contour_check_every=contour_check_every,
    )
    acc.begin(b.t, b.x, b.aux, b.obs)
    start_info = [
        {
            "start_theta": float(b.x[i, THETA]),
            "start_position_error": float(b.aux[i, K.A_PE]),
            "start_attitude_error": float(b.aux[i, K.A_AE]),
            "start_qe_scalar": float(b.obs[i, K.OBS_QE]),
        }
        for i in range(n)
    ]
    rec = Recorder(n) if record_every else None
    # a built-in controller with a compiled law runs inside the step (baselines.fused): the same actions, bit for
    # bit, in one compiled call per period; anything else -- and this batch once a fused action is not finite --
    # goes through the Predictor
    law = fused_law(controller, cfg)
    if law is not None:
        ext, u_next, u_spare = np.zeros(n), np.zeros((n, NU)), np.zeros((n, NU))
        if law.start(b, np.arange(n), u_next, ext) >= 0:
            law = None
    has_tde = acc.theta_dot_error() is not None

    def record(which):
        if record_every:
            rec.record(which, ids, active, acc.S[:, S_DONE], b, acc.S[:, S_TDE] if has_tde else None)

    active = np.ones(n, dtype=bool)
    idx = list(range(n))  # the active rows, in order
    bad = np.zeros(n, dtype=bool)
    n_active = n
    record(ALL)
    step = 0

    def finish(rows, status, failures):
        nonlocal n_active, idx
        for j, r in enumerate(rows):
            m = acc.result(r)
            i = int(ids[r])
            completed = status[j] in ("completed", "converged")
            failed = status[j] in FAILED
            ctime = m["completion_time"] if (completed and m["completion_time"] is not None) else max_time
            idp = m["int_transverse_distance"]
            score = episode_score(ctime, idp, failed, max_time)["score"] if math.isfinite(idp) else None
            out[i] = {
                "status": status[j],
                "failed": failed,
                "arrived": status[j] == "completed",
                "failure": failures[j],
                **start_info[i],
                **m,
                "completion_time": m["completion_time"] if completed else None,
                "score": score,
            }
            if report is not None:
                report(max(0.0, max_time - m["duration"]))
        active[rows] = False
        acc.stop(rows)
        pred.out[rows] = 0.0
        n_active = int(active.sum())
        idx = np.flatnonzero(active).tolist()

    def finish_errors(errors):
        if not errors:
            return
        rows = np.array(sorted(errors), dtype=np.int64)
        finish(rows, ["error"] * rows.size, [errors[int(r)] for r in rows])

    try:
        if bad_start:
            finish_errors(bad_start)
        while n_active:
            if law is not None:
                acts, u_next, u_spare, errors = u_next, u_spare, u_next, {}
            else:
                acts, errors = pred(b.obs, active, idx)
            if n_active < b.n and (pred.batched or law is not None):
                acts[~active] = 0.0
            if errors:
                finish_errors(errors)
                acts[~active] = 0.0
                if not n_active:
                    break
            try:
                if law is not None:
                    if b.step_closed_loop(law, acts, u_next, active, ext) >= 0:
                        law = None  # the next actions come from predict (its errors name the rows)
                else:
                    b.step(acts)
            except ValueError:  # a non-finite action: nothing was stepped, this period's noise is drawn
                if not non_finite_rows(acts, active, bad):
                    raise
                finish_errors({int(r): f"non-finite action {acts[r].tolist()}" for r in np.flatnonzero(bad)})
                acts[~active] = 0.0
                if not n_active:
                    break
                b.advance(acts)  # the step without new noise draws: the other episodes' draws are unchanged
            if b.disturbance_errors:
                finish_errors({r: m for r, m in b.disturbance_errors.items() if active[r]})
                if not n_active:
                    break
            step += 1
            n_done = acc.update(b.x, b.aux, b.obs, b.truncated)
            if record_every and step % record_every == 0:
                record(RUNNING)
            if n_done:
                rows = np.flatnonzero(acc.done)
                record(DONE)
                fail = b.aux[:, K.A_FAIL].astype(int)
                term, conv = b.terminated, acc.conv
                st, why = [], []
                for r in rows:
                    if fail[r] > 0:
                        st.append("failed" if fail[r] in TASK_FAILURES else "diverged"), why.append(K.FAILURES[fail[r]])
                    elif term[r]:
                        st.append("completed"), why.append("")
                    elif conv[r]:
                        st.append("converged"), why.append("")
                    else:
                        st.append("timeout")
                        why.append(f"theta did not reach {ref.thetaf} - {cfg.theta_tolerance} within max_time = {max_time} s")
                finish(rows, st, why)
                if n_active and n_active <= 0.75 * b.n and pred.keep(active):
                    keep = active.copy()
                    b.compact(keep)
                    acc.keep(keep)
                    ids = ids[keep]
                    if law is not None:
                        ext, u_next, u_spare = ext[keep], np.ascontiguousarray(u_next[keep]), np.zeros((b.n, NU))
                    active = np.ones(b.n, dtype=bool)
                    bad = np.zeros(b.n, dtype=bool)
                    idx = list(range(b.n))
            if report is not None and step % 1000 == 0:
                report(1000 * dt * n_active)
    except KeyboardInterrupt:
        rows = np.flatnonzero(active)
        finish(rows, ["interrupted"] * rows.size, ["interrupted by the user"] * rows.size)
        _attach(out, rec, record_every)
        raise Interrupted(out) from None
    _attach(out, rec, record_every)
    return out


def _attach(out, rec, record_every):
    trajs = rec.trajectories() if record_every else [None] * len(out)
    for i in range(len(out)):
        if out[i] is not None:
            out[i]["trajectory"] = trajs[i]


def _reset(b: Batch, rngs, options, seeds) -> dict:
    """Reset all rows; a start the env rejects fails only its episode (``{row: message}``)."""
    n = b.n
    try:
        b.reset_rows(list(range(n)), rngs, options)
        return {}
    except ValueError:
        pass
    bad = {}
    for i in range(n):
        rngs[i] = seeding.np_random(int(seeds[i]))[0]
        try:
            b.reset_rows([i], [rngs[i]], [options[i]])
        except ValueError as e:
            bad[i] = f"invalid start: {e}"
            b.reset_rows([i], [seeding.np_random(0)[0]], [{}])  # a valid placeholder, never stepped
    return bad


def error_rows(n: int, message: str, tb: str = "") -> list[dict]:
    """Result dicts for episodes that could not be run at all (their variant failed to start)."""
    return [{"status": "error", "failed": True, "failure": message, "traceback": tb, "trajectory": None} for _ in range(n)]


def format_exception(e: BaseException) -> tuple[str, str]:
    return f"{type(e).__name__}: {e}", "".join(traceback.format_exception(type(e), e, e.__traceback__))
