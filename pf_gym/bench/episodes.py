"""Batched closed-loop episodes: all starts and seeds of one variant as one batch.

:func:`run_batch` steps ``N`` bodies with :class:`pf_gym.envs.task.Batch` -- the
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
"""

from __future__ import annotations

import math
import traceback

import numpy as np
from gymnasium.utils import seeding

from ..dynamics import NU
from ..envs import kernel as K
from ..envs.task import Batch
from .controllers import profile_of
from .metrics import Accumulator
from .score import composite_score

#: trajectory columns (name, width); the action and disturbance are those applied over the period ending at ``t``
TRAJ_COLUMNS = (
    ("t", 1),
    ("state", 15),
    ("action", NU),
    ("qe", 8),
    ("position_error", 1),
    ("attitude_error", 1),
    ("transverse_distance", 1),
    ("disturbance", 6),
    ("theta_vd", 1),
)
TRAJ_WIDTH = sum(w for _, w in TRAJ_COLUMNS)
#: per-row arrays of a Batch (compaction slices exactly these); other arrays are shared by all rows
_BATCH_ROWS = (
    "x",
    "t",
    "u",
    "mass",
    "J",
    "Jinv",
    "timing",
    "pulses",
    "noise",
    "obs_noise",
    "wrench_std",
    "obs_std",
    "obs",
    "aux",
    "reward",
)
_BATCH_SHARED = ("ulo", "uhi", "cfgv", "obs_lo", "obs_hi")
STATUSES = ("completed", "converged", "timeout", "diverged", "error", "interrupted")
FAILED = ("timeout", "diverged", "error", "interrupted")


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a batch; ``results`` holds every episode (the unfinished ones as ``"interrupted"``)."""

    def __init__(self, results):
        super().__init__("interrupted")
        self.results = results

    def __reduce__(self):  # keep the results when sent back from a worker process
        return (Interrupted, (self.results,))


def _can_compact(b: Batch) -> bool:
    """Only if every per-row array of the batch is known (guards against new Batch fields)."""
    for k, v in vars(b).items():
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == b.n and k not in _BATCH_ROWS + _BATCH_SHARED:
            return False
    return all(hasattr(b, k) for k in _BATCH_ROWS)


def _compact(b: Batch, keep: np.ndarray) -> None:
    for k in _BATCH_ROWS:
        setattr(b, k, np.ascontiguousarray(getattr(b, k)[keep]))
    b.n = int(keep.sum())


class _Predictor:
    """Calls ``predict`` on the whole batch if the controller accepts one, else row by row.

    Returns actions ``(m, 7)`` and ``{row: message}`` for rows whose action could
    not be computed (exception or non-finite values).
    """

    def __init__(self, controller, n: int):
        self.c = controller
        self.batched = None  # unknown until the first call
        self.state = None
        self.states = [None] * n
        self.first = True
        self._es_cache = None

    def _row(self, obs_i, i, start):
        a, self.states[i] = self.c.predict(obs_i, state=self.states[i], episode_start=np.array([start]), deterministic=True)
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        if a.shape != (NU,):
            raise ValueError(f"predict returned an action of shape {a.shape}, expected ({NU},)")
        return a

    def __call__(self, obs, active):
        m = obs.shape[0]
        start = self.first
        self.first = False
        errors = {}
        if self.batched is not False:
            try:
                es = self._es_first if start else self._es
                a, st = self.c.predict(obs, state=self.state, episode_start=es(m), deterministic=True)
                a = np.asarray(a, dtype=np.float64)
                if a.shape == (m, NU):
                    self.batched, self.state = True, st
                    if np.isfinite(a).all():
                        return a, errors
                    bad = ~np.all(np.isfinite(a), axis=1) & active
                    for i in np.flatnonzero(bad):
                        errors[int(i)] = f"non-finite action {a[i].tolist()}"
                    return np.where(np.isfinite(a), a, 0.0), errors
                if self.batched:
                    raise ValueError(f"predict returned actions of shape {a.shape}, expected {(m, NU)}")
            except Exception:
                if self.batched:  # worked before: isolate the failing rows below, stay batched afterwards
                    return self._rows(obs, active, start, errors, keep_batched=True)
            self.batched = False
        return self._rows(obs, active, start, errors)

    @staticmethod
    def _es_first(m):
        return np.ones(m, dtype=bool)

    def _es(self, m):
        if self._es_cache is None or self._es_cache.shape[0] != m:
            self._es_cache = np.zeros(m, dtype=bool)
        return self._es_cache

    def _rows(self, obs, active, start, errors, keep_batched=False):
        out = np.zeros((obs.shape[0], NU))
        for i in np.flatnonzero(active):
            try:
                a = self._row(obs[i], i, start)
            except Exception as e:  # one episode's failure must not end the others
                errors[int(i)] = f"{type(e).__name__}: {e}"
                continue
            if not np.all(np.isfinite(a)):
                errors[int(i)] = f"non-finite action {a.tolist()}"
                continue
            out[i] = a
        if keep_batched:
            self.batched = True
        return out, errors

    def keep(self, mask) -> bool:
        """Drop finished rows; ``False`` if the controller's batch state cannot be sliced."""
        if self.batched and self.state is not None:
            return False
        self.states = [s for s, k in zip(self.states, mask) if k]
        return True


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
) -> list[dict]:
    """Run ``len(seeds)`` episodes of ``controller`` in ``env``'s task as one batch.

    ``options[i]`` are the reset options of episode ``i``. ``success =
    (position_tol, attitude_tol, theta_dot_tol)`` stops an episode as
    ``"converged"`` once ‖p_e‖, the attitude angle and |θ̇ − θ_vd| are all below
    them (θ̇ condition skipped without a profile). ``report(sim_seconds)`` is
    called now and then with the simulated time done. Returns, per episode, a
    dict with ``status``, ``failure``, the metrics of :mod:`pf_gym.bench.metrics`,
    ``score``, ``start_*`` values and ``trajectory`` (dict of arrays, or ``None``
    when ``record_every`` is 0).
    """
    cfg = env.config
    n = len(seeds)
    if len(options) != n:
        raise ValueError(f"options and seeds must have the same length, got {len(options)} and {n}")
    dt, max_time, ref = cfg.dt, cfg.max_time, cfg.ref
    theta_goal = ref.thetaf - cfg.theta_tolerance
    b = Batch(cfg, n)
    rngs = [seeding.np_random(int(s))[0] for s in seeds]
    bad_start = _reset(b, rngs, list(options), seeds)
    t_trunc = getattr(b, "t_truncate", max_time - 1e-9)
    profile = profile_of(controller)
    if hasattr(controller, "reset"):
        controller.reset()
    ids = np.arange(n)
    out: list = [None] * n
    pred = _Predictor(controller, n)
    acc = Accumulator(
        n,
        theta_end=ref.thetaf,
        theta_goal=theta_goal,
        early_time=early_time,
        convergence_threshold=convergence_threshold,
        profile=profile,
        pulses=b.pulses,
        ulo=b.ulo,
        uhi=b.uhi,
    )
    acc.begin(b.t, b.x, b.aux, b.obs[:, 15])
    start_info = [
        {
            "start_theta": float(b.x[i, 13]),
            "start_position_error": float(b.aux[i, K.A_PE]),
            "start_attitude_error": float(b.aux[i, K.A_AE]),
            "start_qe_scalar": float(b.obs[i, 15]),
        }
        for i in range(n)
    ]
    rec_ids, rec_rows = [], []
    u_applied = np.zeros((n, NU))

    def record(rows):
        if record_every and rows.size:
            rec_ids.append(ids[rows])
            rec_rows.append(_record_rows(b, u_applied, acc.theta_dot_error(), rows))

    active = np.ones(n, dtype=bool)
    n_active = n
    record(np.arange(n))
    step = 0

    def finish(rows, status, failures):
        nonlocal n_active
        for j, r in enumerate(rows):
            m = acc.result(r)
            i = int(ids[r])
            completed = status[j] in ("completed", "converged")
            failed = status[j] in FAILED
            ctime = m["completion_time"] if (completed and m["completion_time"] is not None) else max_time
            ok = math.isfinite(m["int_transverse_distance"])
            out[i] = {
                "status": status[j],
                "failed": failed,
                "failure": failures[j],
                **start_info[i],
                **m,
                "completion_time": m["completion_time"] if completed else None,
                "score": composite_score(ctime, m["int_transverse_distance"], failed) if ok else None,
            }
            if report is not None:
                report(max(0.0, max_time - m["duration"]))
        active[rows] = False
        n_active = int(active.sum())

    try:
        if bad_start:
            rows = np.array(sorted(bad_start))
            finish(rows, ["error"] * rows.size, [bad_start[int(r)] for r in rows])
        while n_active:
            acts, errors = pred(b.obs, active)
            if errors:
                rows = np.array(sorted(errors))
                finish(rows, ["error"] * rows.size, [errors[int(r)] for r in rows])
                if not n_active:
                    break
            if n_active < b.n:
                acts[~active] = 0.0
            u_applied = acts
            if b.any_wrench_noise or b.any_obs_noise:
                b.draw_noise(rngs)
            b.step(acts)
            step += 1
            acc.update(dt, b.x, b.aux, b.obs[:, 15], acts)
            aux = b.aux
            term = aux[:, K.A_TERM] > 0
            done = active & (term | (b.t >= t_trunc))
            conv = None
            if success is not None:
                tw = b.obs[:, 23:31]
                conv = (aux[:, K.A_PE] < success[0]) & (aux[:, K.A_AE] < success[1]) & ~term
                conv &= np.sqrt(np.einsum("ij,ij->i", tw, tw)) < success[0]
                tde = acc.theta_dot_error()
                if tde is not None:
                    conv &= np.abs(tde) < success[2]
                done |= active & conv
            if record_every and step % record_every == 0:
                record(np.flatnonzero(active & ~done))
            if done.any():
                rows = np.flatnonzero(done)
                record(rows)
                fail = aux[:, K.A_FAIL].astype(int)
                st, why = [], []
                for r in rows:
                    if fail[r] > 0:
                        st.append("diverged"), why.append(K.FAILURES[fail[r]])
                    elif term[r]:
                        st.append("completed"), why.append("")
                    elif conv is not None and conv[r]:
                        st.append("converged"), why.append("")
                    else:
                        (
                            st.append("timeout"),
                            why.append(
                                f"theta did not reach {ref.thetaf} - {cfg.theta_tolerance} within max_time = {max_time} s"
                            ),
                        )
                finish(rows, st, why)
                if n_active and n_active <= 0.75 * b.n and _can_compact(b) and pred.keep(active):
                    keep = active.copy()
                    _compact(b, keep)
                    acc.keep(keep)
                    ids = ids[keep]
                    rngs = [g for g, k in zip(rngs, keep) if k]
                    u_applied = u_applied[keep]
                    active = np.ones(b.n, dtype=bool)
            if report is not None and step % 1000 == 0:
                report(1000 * dt * n_active)
    except KeyboardInterrupt:
        rows = np.flatnonzero(active)
        finish(rows, ["interrupted"] * rows.size, ["interrupted by the user"] * rows.size)
        _attach(out, rec_ids, rec_rows, n, record_every)
        raise Interrupted(out) from None
    _attach(out, rec_ids, rec_rows, n, record_every)
    return out


def _attach(out, rec_ids, rec_rows, n, record_every):
    trajs = _split_records(rec_ids, rec_rows, n) if record_every else [None] * n
    for i in range(n):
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


def _record_rows(b: Batch, u, tde, rows) -> np.ndarray:
    aux = b.aux[rows]
    u = np.clip(u[rows], b.ulo, b.uhi)
    vd = np.full(rows.size, np.nan) if tde is None else b.x[rows, 14] - tde[rows]
    return np.concatenate(
        [
            b.t[rows, None],
            b.x[rows],
            u,
            b.obs[rows, 15:23],
            aux[:, K.A_PE, None],
            aux[:, K.A_AE, None],
            aux[:, K.A_DT, None],
            aux[:, K.A_DIST : K.A_DIST + 6],
            vd[:, None],
        ],
        axis=1,
    )


def _split_records(rec_ids, rec_rows, n) -> list:
    if not rec_rows:
        return [None] * n
    idc = np.concatenate(rec_ids)
    data = np.concatenate(rec_rows)
    order = np.argsort(idc, kind="stable")
    idc, data = idc[order], data[order]
    bounds = np.searchsorted(idc, np.arange(n + 1))
    out = []
    for i in range(n):
        block = data[bounds[i] : bounds[i + 1]]
        # a row recorded twice at its last step (periodic + final) appears twice: drop exact repeats in t
        if block.shape[0] > 1:
            keep = np.concatenate([[True], np.diff(block[:, 0]) > 0])
            block = block[keep]
        out.append(trajectory_dict(block))
    return out


def trajectory_dict(block: np.ndarray) -> dict:
    """Named columns of a recorded block (see :data:`TRAJ_COLUMNS`); adds ``theta`` and ``theta_dot``."""
    d, c = {}, 0
    for name, w in TRAJ_COLUMNS:
        d[name] = block[:, c] if w == 1 else block[:, c : c + w]
        c += w
    d["theta"] = d["state"][:, 13]
    d["theta_dot"] = d["state"][:, 14]
    return d


def error_rows(n: int, message: str, tb: str = "") -> list[dict]:
    """Result dicts for episodes that could not be run at all (their variant failed to start)."""
    return [{"status": "error", "failed": True, "failure": message, "traceback": tb, "trajectory": None} for _ in range(n)]


def format_exception(e: BaseException) -> tuple[str, str]:
    return f"{type(e).__name__}: {e}", "".join(traceback.format_exception(type(e), e, e.__traceback__))
