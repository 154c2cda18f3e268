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

import copy
import math
import time
import traceback

import numba as nb
import numpy as np
from gymnasium.utils import seeding

from baselines.fused import fused_law
from pf_gym._validate import float_array, shown
from pf_gym.algebra.compiled import NJIT
from pf_gym.bench.run.controllers import profile_of
from pf_gym.bench.run.metrics import E_NOW, S_CE, S_DONE, S_TDE, Accumulator
from pf_gym.bench.run.signals import SIGPIPE, Stopped, pending, stop_if_output_closed
from pf_gym.envs import kernel as env_kernel
from pf_gym.envs.simulator import Batch
from pf_gym.model.dynamics import NU, NX, THETA, THETA_DOT
from pf_gym.model.score import episode_score

#: steps between looks at the clock: ``report`` is called every 1000 steps, or sooner once a second has passed
#: (a slow controller's worker shows it is alive: :data:`pf_gym.bench.run.backends.STALL_TIMEOUT`)
REPORT_EVERY = 8  # divides 1000

STATUSES = ("completed", "converged", "failed", "timeout", "diverged", "error", "interrupted")
FAILED = ("failed", "timeout", "diverged", "error", "interrupted")
#: failure codes of the task's own criteria (a tube, an arrival radius): status "failed", not "diverged"
TASK_FAILURES = (env_kernel.FAIL_TUBE, env_kernel.FAIL_OFF_PATH)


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
    ``"converged"`` once the Cartesian error ‖p − p_d(θ)‖ (and the velocity error's norm), the attitude angle
    and |θ̇ − θ_vd| are all below them (frame-invariant errors, not the paper's ‖p_e‖) (θ̇ condition skipped without a profile). ``report(sim_seconds)`` is
    called now and then with the simulated time done. ``factory()`` makes a
    fresh controller, for a per-observation controller's one-instance-per-episode
    (:mod:`pf_gym.bench.run.episodes`). Returns, per episode, a dict with
    ``status``, ``failure``, the metrics of :mod:`pf_gym.bench.run.metrics`,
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
    b.bind_actions(pred.out)  # per-observation controllers fill pred.out: its steps skip numba's dispatch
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
            "start_distance": float(acc.S[i, S_CE + E_NOW]),  # ‖p − p_d(θ)‖ at reset, as the accumulator measures it
            "start_position_error": float(b.aux[i, env_kernel.A_PE]),
            "start_attitude_error": float(b.aux[i, env_kernel.A_AE]),
            "start_qe_scalar": float(b.obs[i, env_kernel.OBS_QE]),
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
    reported_step, reported_at = 0, time.monotonic()  # the last report

    def finish(rows, status, failures, tracebacks=None):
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
            if tracebacks and tracebacks.get(int(r)):
                out[i]["traceback"] = tracebacks[int(r)]
            out[i].update(pred.episode_stats(int(r)))
            if report is not None:
                report(max(0.0, max_time - m["duration"]))
        active[rows] = False
        acc.stop(rows)
        pred.out[rows] = 0.0
        n_active = int(active.sum())
        idx = np.flatnonzero(active).tolist()

    def finish_errors(errors, tracebacks=None):
        if not errors:
            return
        rows = np.array(sorted(errors), dtype=np.int64)
        finish(rows, ["error"] * rows.size, [errors[int(r)] for r in rows], tracebacks)

    try:
        if bad_start:
            finish_errors(bad_start)
        while n_active:
            if pending() is not None:  # a stop whose KeyboardInterrupt a controller swallowed (bare except)
                raise Stopped(pending())
            if law is not None:
                acts, u_next, u_spare, errors = u_next, u_spare, u_next, {}
            else:
                acts, errors = pred(b.obs, active, idx)
            if n_active < b.n and (pred.batched or law is not None):
                acts[~active] = 0.0
            if errors:
                finish_errors(errors, pred.tracebacks)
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
                fail = b.aux[:, env_kernel.A_FAIL].astype(int)
                term, conv = b.terminated, acc.conv
                st, why = [], []
                for r in rows:
                    if fail[r] > 0:
                        st.append("failed" if fail[r] in TASK_FAILURES else "diverged"), why.append(env_kernel.FAILURES[fail[r]])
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
                    b.bind_actions(pred.out)  # compacted with the batch
                    acc.keep(keep)
                    ids = ids[keep]
                    if law is not None:
                        ext, u_next, u_spare = ext[keep], np.ascontiguousarray(u_next[keep]), np.zeros((b.n, NU))
                    active = np.ones(b.n, dtype=bool)
                    bad = np.zeros(b.n, dtype=bool)
                    idx = list(range(b.n))
            if report is not None and step % REPORT_EVERY == 0:  # progress, and a pool worker's sign of life
                now = time.monotonic()
                if step % 1000 == 0 or now - reported_at >= 1.0:
                    report((step - reported_step) * dt * n_active)
                    reported_step, reported_at = step, now
    except KeyboardInterrupt as e:
        rows = np.flatnonzero(active)
        why = "interrupted: the output pipe was closed" if getattr(e, "signum", None) == SIGPIPE else "interrupted by the user"
        finish(rows, ["interrupted"] * rows.size, [why] * rows.size)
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


def error_rows(n: int, message: str, tb: str = "", *, lost: bool = False) -> list[dict]:
    """Result dicts for episodes that could not be run at all (their variant failed to start).

    ``lost=True``: episodes that never ran because their worker died (marked ``"lost": True``); studies count them
    apart, neither successes nor failures (:func:`pf_gym.bench.montecarlo.convergence.lost`).
    """
    extra = {"lost": True} if lost else {}
    return [
        {"status": "error", "failed": True, "failure": message, "traceback": tb, "trajectory": None, **extra} for _ in range(n)
    ]


def format_exception(e: BaseException) -> tuple[str, str]:
    return f"{type(e).__name__}: {e}", "".join(traceback.format_exception(type(e), e, e.__traceback__))


# ----------------------------------------------------------------------------------------------------
# Asking a controller for the actions of a batch of episodes: batched when it can, one observation at a time otherwise.
#
# A controller that declares ``batched = True`` (or ``False``) is called that way;
# otherwise the first call tries the whole batch ``(N, obs_dim)`` and falls back
# to one observation per call if that raises or returns anything but ``(N, 7)``.
# A per-observation controller gets **its own instance per episode** -- a fresh
# one from its factory when the harness has one (a spec, a class), else a deep
# copy of the object as it was before the first call (sharing the env and its
# plant) -- so a controller that keeps its memory in attributes sees one episode
# only. Each call gets a fresh copy of the observation (the harness's buffers
# are rewritten in place every period); the project's own controllers, which keep
# no reference to it, read the buffer directly.

_SHAPE = (NU,)
ES_TRUE = np.ones(1, dtype=bool)
ES_FALSE = np.zeros(1, dtype=bool)
ES_TRUE.flags.writeable = False
ES_FALSE.flags.writeable = False


@nb.njit(**NJIT)
def non_finite_rows(u, active, bad) -> int:
    """Mark in ``bad`` the active rows of ``u`` with a non-finite entry; returns how many."""
    n = 0
    for i in range(u.shape[0]):
        b = False
        if active[i]:
            for k in range(u.shape[1]):
                if not np.isfinite(u[i, k]):
                    b = True
        bad[i] = b
        n += b
    return n


def _message(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


class Predictor:
    """The actions ``(m, 7)`` of a batch of ``n`` episodes from ``controller`` (module docstring).

    ``factory()`` makes a fresh controller (for per-observation controllers);
    without it, deep copies are used, sharing the objects in ``share`` (the env,
    its plant). ``copy_obs=False`` passes the batch's observation buffer itself
    to a batched controller.
    """

    def __init__(self, controller, n: int, *, factory=None, share=(), copy_obs: bool = True, ours: bool | None = None):
        self.c = controller
        self.ours = _ours(controller) if ours is None else ours
        declared = getattr(controller, "batched", None)
        self.batched = declared if isinstance(declared, bool) else None
        self.factory = factory
        self.copy_obs = copy_obs
        self.memo = {id(x): x for x in share}
        self.template = None
        if self.batched is not True and factory is None:
            try:
                self.template = copy.deepcopy(controller, dict(self.memo))
            except Exception as e:  # reported only if a per-observation instance is needed
                self.template = e
        self.state = None
        self.rows = None
        self.states = [None] * n
        self.first = True
        self.tracebacks = {}  # {row: traceback} of the last call's failed rows
        self.out = np.zeros((n, NU))
        self._es = np.zeros(n, dtype=bool)

    def __call__(self, obs, active, idx):
        """Actions for the rows ``idx`` (list of ints; ``active`` the same as a mask) and ``{row: message}`` of failed rows."""
        start = self.first
        self.first = False
        self.tracebacks = {}
        if self.rows is not None:  # one instance per episode, made: the per-observation path
            return self._one_by_one(obs, idx, start, self.rows)
        m = obs.shape[0]
        if self.batched is not False:
            declared = self.batched is True
            try:
                ret = self.c.predict(
                    obs.copy() if self.copy_obs else obs,
                    state=self.state,
                    episode_start=np.ones(m, dtype=bool) if start else self._episode_start(m),
                    deterministic=True,
                )
                a, st = action_pair(ret, (m, NU))
                self.batched, self.state = True, st
                return (a if a.flags.writeable and a.flags.c_contiguous else np.array(a)), {}
            except Exception as e:
                stop_if_output_closed(e)
                tb = format_exception(e)[1]
                if (
                    declared and start and not self.ours
                ):  # a batched controller that does not take a batch: never one shared instance per row
                    msg = (
                        f"the controller declares batched = True, but predict on a batch of shape {obs.shape} failed "
                        f"({_message(e)}); declare batched = False if it takes one observation at a time"
                    )
                    self.tracebacks = dict.fromkeys(idx, tb)
                    return self.out, {i: msg for i in idx}
                if self.batched:
                    if not self.ours:  # its rows cannot be told apart (it may keep memory per row): the batch's error
                        self.tracebacks = dict.fromkeys(idx, tb)
                        return self.out, {i: _message(e) for i in idx}
                    return self._one_by_one(obs, idx, start, [self.c] * m)  # stateless: find the failing rows
            self.batched = False
        if self.rows is None:
            try:
                self.rows = self._instances(m)
            except Exception as e:
                msg = f"cannot give each episode its own instance of this per-observation controller ({_message(e)}); pass its class or factory, or accept a batch in predict"
                return self.out, {i: msg for i in idx}
        return self._one_by_one(obs, idx, start, self.rows)

    def episode_stats(self, row: int) -> dict:
        """The ``episode_stats()`` of row ``row``'s own instance (a per-observation controller that has it, such as
        the MPC controllers' solver statistics), as finite numbers; ``{}`` otherwise. A method that raises or returns
        something else is recorded as ``episode_stats_error``, never costing the episode's row."""
        if self.rows is None or row >= len(self.rows):
            return {}
        fn = getattr(self.rows[row], "episode_stats", None)
        if not callable(fn):
            return {}
        try:
            stats = fn()
            if not isinstance(stats, dict):
                raise TypeError(f"episode_stats() returned {type(stats).__name__}, expected a dict of numbers")
            out = {}
            for k, v in stats.items():
                if isinstance(k, str) and isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
                    out[k] = (int(v) if isinstance(v, (int, np.integer)) else float(v)) if math.isfinite(v) else None
            return out
        except Exception as e:  # noqa: BLE001 - the user's method; the row stays
            stop_if_output_closed(e)
            return {"episode_stats_error": _message(e)}

    def _episode_start(self, m):
        if self._es.shape[0] != m:
            self._es = np.zeros(m, dtype=bool)
        return self._es

    def _instances(self, m) -> list:
        if self.factory is not None:
            rows = [self.factory() for _ in range(m)]
        elif isinstance(self.template, Exception):
            raise self.template
        else:
            rows = [copy.deepcopy(self.template, dict(self.memo)) for _ in range(m)]
        for c in rows:
            reset = getattr(c, "reset", None)
            if callable(reset):
                reset()
        return rows

    def _one_by_one(self, obs, idx, start, ctrls):
        out = self.out  # as many rows as the batch (compacted with it)
        obs = obs.copy()
        es = ES_TRUE if start else ES_FALSE
        states = self.states
        errors = {}
        for i in idx:
            try:
                out[i], states[i] = action_pair(
                    ctrls[i].predict(obs[i], state=states[i], episode_start=es, deterministic=True), _SHAPE
                )
            except Exception as e:  # one episode's failure must not end the others
                stop_if_output_closed(e)
                errors[i] = _message(e)
                self.tracebacks[i] = format_exception(e)[1]
                out[i] = 0.0
        return out, errors

    def keep(self, mask) -> bool:
        """Drop finished rows (``mask``: the rows that stay); ``False`` if the batch must keep its rows.

        A batched controller is told which rows leave by ``drop(rows)`` (their positions in the batch before, sorted)
        just before the batch shrinks; one without ``drop`` (but the project's own, which keep no memory per row)
        and one that returns a ``state`` keep the full batch, finished rows included (:mod:`pf_gym.envs.protocol`).
        """
        mask = np.asarray(mask, dtype=bool)
        if self.batched:
            if self.state is not None:
                return False
            if not self.ours:
                drop = getattr(self.c, "drop", None)
                if not callable(drop):
                    return False
                drop(np.flatnonzero(~mask))
        self.states = [s for s, k in zip(self.states, mask) if k]
        if self.rows is not None:
            self.rows = [c for c, k in zip(self.rows, mask) if k]
        self.out = np.ascontiguousarray(self.out[mask])
        return True


def action_pair(ret, shape) -> tuple:
    """``predict``'s ``(action, state)`` checked: a pair, the action real numbers (as the env requires) of ``shape``."""
    if type(ret) is not tuple and not (isinstance(ret, (tuple, list)) and len(ret) == 2):
        raise TypeError(
            f"predict must return the pair (action, state), as Stable-Baselines3's does; it returned {shown(ret)} "
            "(return `action, None` for a controller without state)"
        )
    if len(ret) != 2:
        raise TypeError(f"predict must return the pair (action, state); it returned a tuple of {len(ret)} items")
    a, st = ret
    if type(a) is not np.ndarray or a.dtype.kind not in "fiu":
        b = float_array(a)
        if b is None:
            raise ValueError(f"predict returned an action that is not real numbers (the env refuses it too): {shown(a)}")
        a = b
    if a.shape != shape:
        raise ValueError(f"predict returned an action of shape {a.shape}, expected {shape}")
    if a.dtype != np.float64:
        a = a.astype(np.float64)
    return a, st


# ----------------------------------------------------------------------------------------------------
# Trajectories of a batch of episodes: every ``record_every``-th period of every body, written by one compiled call.
#
# Rows are appended to one growing buffer (column 0 the episode's id, then the
# layout :data:`TRAJ_COLUMNS`) and split per episode at the end
# (:meth:`Recorder.trajectories`). The action recorded is the input the plant
# applied over the period ending at ``t`` (the kernel's ``AUX_U``: the action
# chosen ``action_delay`` periods earlier, clipped to the box and the norm
# limits; θ̈ is 0 under a timing law); zero at reset.

#: trajectory columns (name, width); the action and disturbance are those applied over the period ending at ``t``
TRAJ_COLUMNS = (
    ("t", 1),
    ("state", NX),
    ("action", NU),
    ("qe", 8),
    ("position_error", 1),
    ("attitude_error", 1),
    ("transverse_distance", 1),
    ("disturbance", 6),
    ("theta_vd", 1),
)
TRAJ_WIDTH = sum(w for _, w in TRAJ_COLUMNS)
#: which rows :func:`record_rows` writes: all, the active ones not done this period, the ones done this period
ALL, RUNNING, DONE = 0, 1, 2
_C_X, _C_U, _C_QE, _C_PE = 2, 2 + NX, 2 + NX + NU, 2 + NX + NU + 8
_C_DIST, _C_VD = _C_PE + 3, _C_PE + 9


@nb.njit(**NJIT)
def record_rows(buf, pos, ids, which, active, done, t, x, obs, aux, tde, has_tde):
    """Append the selected rows (``which``; ``done`` is nonzero for the rows done this period) at ``buf[pos:]``.

    Returns the new ``pos``, or −1 if ``buf`` is too small (nothing is written then).
    """
    n = x.shape[0]
    need = 0
    for i in range(n):
        if which == ALL or (which == RUNNING and active[i] and done[i] == 0.0) or (which == DONE and done[i] != 0.0):
            need += 1
    if pos + need > buf.shape[0]:
        return -1
    for i in range(n):
        if not (which == ALL or (which == RUNNING and active[i] and done[i] == 0.0) or (which == DONE and done[i] != 0.0)):
            continue
        r = buf[pos]
        r[0] = ids[i]
        r[1] = t[i]
        for k in range(NX):
            r[_C_X + k] = x[i, k]
        for k in range(NU):
            r[_C_U + k] = aux[i, env_kernel.A_U + k]
        for k in range(8):
            r[_C_QE + k] = obs[i, env_kernel.OBS_QE + k]
        r[_C_PE] = aux[i, env_kernel.A_PE]
        r[_C_PE + 1] = aux[i, env_kernel.A_AE]
        r[_C_PE + 2] = aux[i, env_kernel.A_DPERP]
        for k in range(6):
            r[_C_DIST + k] = aux[i, env_kernel.A_DIST + k]
        r[_C_VD] = x[i, THETA_DOT] - tde[i] if has_tde else np.nan
        pos += 1
    return pos


class Recorder:
    """The recorded rows of a batch of ``n`` episodes (module docstring)."""

    def __init__(self, n: int, rows_per_episode: int = 64):
        self.n = n
        self.buf = np.empty((max(64, n * rows_per_episode), 1 + TRAJ_WIDTH))  # doubled when full
        self.pos = 0

    def record(self, which, ids, active, done, b, tde) -> None:
        """Append the rows of batch ``b`` selected by ``which`` (ids ``ids``, ``done`` nonzero for the rows done this
        period, θ̇ − θ_vd ``tde`` or ``None``)."""
        args = (ids, which, active, done, b.t, b.x, b.obs, b.aux, b.x[:, 0] if tde is None else tde, tde is not None)
        pos = record_rows(self.buf, self.pos, *args)
        while pos < 0:
            self.buf = np.concatenate([self.buf, np.empty_like(self.buf)])
            pos = record_rows(self.buf, self.pos, *args)
        self.pos = pos

    def trajectories(self) -> list:
        """Per episode, a :func:`trajectory_dict` of its rows in time order (``None`` if none were recorded)."""
        if self.pos == 0:
            return [None] * self.n
        data = self.buf[: self.pos]
        order = np.argsort(data[:, 0], kind="stable")
        data = data[order]
        bounds = np.searchsorted(data[:, 0], np.arange(self.n + 1))
        out = []
        for i in range(self.n):
            block = data[bounds[i] : bounds[i + 1], 1:]
            # a row recorded twice at its last step (periodic + final) appears twice: drop exact repeats in t
            if block.shape[0] > 1:
                block = block[np.concatenate([[True], np.diff(block[:, 0]) > 0])]
            out.append(trajectory_dict(block) if block.shape[0] else None)
        return out


def trajectory_dict(block: np.ndarray) -> dict:
    """Named columns of a recorded block (see :data:`TRAJ_COLUMNS`); adds ``theta`` and ``theta_dot``."""
    d, c = {}, 0
    for name, w in TRAJ_COLUMNS:
        d[name] = block[:, c] if w == 1 else block[:, c : c + w]
        c += w
    d["theta"] = d["state"][:, THETA]
    d["theta_dot"] = d["state"][:, THETA_DOT]
    return d
