"""The batched simulator of ``PoseFollowing-v0``: the arrays of ``N`` bodies and their compiled step.

:class:`Batch` is the one stepping path of the project. The single env is a
batch of one, the vector env a batch of ``N``, and the benchmark harness runs
all episodes of a variant as one batch; all of them reset, draw noise, step,
and read termination and truncation through these methods, so none of them
re-implements a rule of the task.
"""

from __future__ import annotations

import copy as _copy

import numpy as np

from pf_gym._validate import available_memory
from pf_gym.algebra.compiled import specialisation
from pf_gym.envs import kernel as K
from pf_gym.envs.config import TaskConfig
from pf_gym.envs.starts import draw_episode
from pf_gym.model import disturbances as dist
from pf_gym.model.dynamics import NU, NX, THETA


class Batch:
    """Arrays of ``n`` bodies of one :class:`~pf_gym.envs.config.TaskConfig` and the compiled step.

    After :meth:`step`, ``obs``, ``reward``, ``aux`` (the ``info`` columns,
    layout ``pf_gym.envs.kernel.A_*``), ``terminated`` and ``truncated`` hold
    the outcome of the period for every body. ``rngs`` are the bodies'
    generators (set by :meth:`reset_rows`): the noise of a period is drawn from
    them.
    """

    #: arrays with one row per body: views (:meth:`rows_view`) and compaction (:meth:`compact`) slice exactly these
    ROW_ARRAYS = K.BODY_FIELDS + ("wrench_std", "obs_std")  # the kernel's Bodies and the per-body noise scales

    def __init__(self, cfg: TaskConfig, n: int):
        plant = cfg.plant
        self.cfg = cfg
        self.n = n
        self.x = np.zeros((n, NX))
        self.t = np.zeros(n)
        self.mass = np.full(n, plant.mass)
        self.J = np.repeat(plant.inertia[None], n, axis=0)
        self.Jinv = np.repeat(plant.inertia_inv[None], n, axis=0)
        self.timing = np.zeros((n, 2))
        self.pulses = np.zeros((n, dist.pulse_count(cfg.disturbances), dist.PULSE_WIDTH))
        self.wind = np.zeros((n, dist.wind_count(cfg.disturbances), dist.WIND_WIDTH))
        self.delay = np.zeros((n, plant.action_delay, K.NDELAY))
        self.delay_head = np.zeros(n, dtype=np.int64)
        self._hover = plant.hover_action[: K.NDELAY]
        self.noise = np.zeros((n, dist.WRENCH_NOISE_WIDTH))
        self.obs_noise = np.zeros((n, dist.OBS_NOISE_WIDTH))
        self.wrench_std = np.zeros((n, dist.WRENCH_NOISE_WIDTH))
        self.obs_std = np.zeros((n, dist.OBS_NOISE_WIDTH))
        self.obs = np.zeros((n, K.OBS_DIM))
        self.aux = np.zeros((n, K.NAUX))
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)
        self.rngs: list = [None] * n
        self.step_cfg = cfg.step_config()
        self.t_truncate = float(self.step_cfg[0]["t_truncate"])  #: truncated once ``t >= t_truncate``
        self._table_data = cfg.plant.table.data
        self.any_wrench_noise = False
        self.any_obs_noise = False
        self._bodies = None
        self._direct = None  # see bind_actions
        #: user-defined disturbances (Python callables), evaluated by :meth:`add_user_wrench`
        self.user_disturbances = tuple(s for s in cfg.disturbances if isinstance(s, dist.CallableDisturbance))
        #: with ``strict_disturbances`` off, ``{row: message}`` of the rows whose user disturbance failed last period
        self.strict_disturbances = True
        self.disturbance_errors: dict = {}

    @classmethod
    def row_bytes(cls, cfg: TaskConfig) -> int:
        """Bytes of one body's rows of :attr:`ROW_ARRAYS` for ``cfg`` (measured on a batch of one)."""
        b = cls(cfg, 1)
        return int(sum(getattr(b, name).nbytes for name in cls.ROW_ARRAYS))

    # -- the kernel's view of the arrays ----------------------------------------------------------
    @property
    def bodies(self) -> K.Bodies:
        """The per-body arrays as the kernel's named structure (rebuilt when arrays are replaced)."""
        if self._bodies is None:
            self._bodies = K.Bodies(*(getattr(self, name) for name in K.BODY_FIELDS))
        return self._bodies

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_bodies"] = None  # a compiled structure; rebuilt on demand
        state["_direct"] = None  # compiled code; the owner binds its actions again (bind_actions)
        return state

    # -- reset ----------------------------------------------------------------------------------------
    def reset_rows(self, rows, rngs, options_list) -> None:
        """Reset bodies ``rows``, each with its generator and options; refresh their observations.

        Every row's start is computed (and validated) before any row is
        written, so a rejected start leaves the whole batch as it was --
        generators included: their states are restored, so the draws of the
        rows before the rejected one are not lost from their streams.
        """
        cfg = self.cfg
        rows = [int(i) for i in rows]
        rngs, options_list = list(rngs), list(options_list)
        if not len(rows) == len(rngs) == len(options_list):
            raise ValueError(f"reset_rows: {len(rows)} rows, {len(rngs)} generators and {len(options_list)} option dicts")
        states = [rng.bit_generator.state for rng in rngs]
        drawn = []
        try:
            for rng, opts in zip(rngs, options_list):
                drawn.append(draw_episode(cfg, rng, opts))
        except BaseException:
            for rng, state in zip(reversed(rngs), reversed(states)):  # reversed: a repeated generator gets its first state
                rng.bit_generator.state = state
            raise
        plant = cfg.plant
        for i, rng, (comp, x0, obs_noise) in zip(rows, rngs, drawn):
            self.rngs[i] = rng
            self.x[i] = x0
            self.t[i] = 0.0
            self.mass[i] = plant.mass * comp.mass_scale
            self.J[i] = comp.episode_inertia(plant.inertia)
            self.Jinv[i] = np.linalg.inv(self.J[i])
            self.timing[i, K.TIMING_T] = cfg.timing_law or 0.0
            self.timing[i, K.TIMING_THETA_START] = x0[THETA]
            self.pulses[i] = comp.pulses
            self.wind[i] = comp.wind
            self.delay[i] = self._hover  # the wrench "chosen" before the episode: hover (zeros without gravity)
            self.delay_head[i] = 0
            self.wrench_std[i] = comp.wrench_std
            self.obs_std[i] = comp.obs_std
            self.noise[i] = 0.0
            self.obs_noise[i] = obs_noise
            self.terminated[i] = False
            self.truncated[i] = False
        self.any_wrench_noise = bool(np.any(self.wrench_std > 0))
        self.any_obs_noise = bool(np.any(self.obs_std > 0))
        K.reset_batch(self.bodies, np.asarray(rows, dtype=np.int64), self._table_data, self.step_cfg)

    # -- step -------------------------------------------------------------------------------------------
    def draw_noise(self, rngs=None) -> None:
        """This period's wrench and observation noise, one draw per body from ``rngs`` (default: the bodies' own)."""
        rngs = self.rngs if rngs is None else rngs
        if self.any_wrench_noise:
            for i, rng in enumerate(rngs):
                self.noise[i] = rng.normal(0.0, self.wrench_std[i])
        if self.any_obs_noise:
            for i, rng in enumerate(rngs):
                self.obs_noise[i] = rng.normal(0.0, self.obs_std[i])

    def step(self, actions, noise_rngs=None) -> None:
        """One control period for every body: noise draws, the compiled step, ``terminated`` and ``truncated``.

        ``actions`` is ``(n, 7)`` float64; ``noise_rngs`` overrides the generators
        the noise is drawn from (the vector env uses a spare one for bodies it is
        about to reset). A non-finite action is a ``ValueError`` and nothing is stepped.
        """
        if self.any_wrench_noise or self.any_obs_noise:
            self.draw_noise(noise_rngs)
        if self.user_disturbances:
            self.add_user_wrench(noise_rngs)
        self.advance(actions)

    def step_closed_loop(self, law, actions, unext, active, ext, noise_rngs=None) -> int:
        """:meth:`step` of the ``active`` rows with a compiled law run in the same pass (:mod:`pf_gym.envs.loop`).

        ``law`` has ``step(batch, u, unext, active, ext) -> (bad, bad_next)`` (e.g.
        ``baselines.fused.FusedLaw``); ``unext`` receives the law's actions for the
        next period from the new observations. A non-finite action is a
        ``ValueError`` (nothing is stepped); returns the first row whose next
        action is not finite, or −1. Inactive rows are not stepped.
        """
        if self.any_wrench_noise or self.any_obs_noise:
            self.draw_noise(noise_rngs)
        if self.user_disturbances:
            self.add_user_wrench(noise_rngs)
        bad, bad_next = law.step(self, actions, unext, active, ext)
        if bad >= 0:
            raise ValueError(f"action must be finite; got {np.asarray(actions)[bad].tolist()} (entry {bad} of the batch)")
        return bad_next

    def add_user_wrench(self, rngs=None) -> None:
        """Add this period's wrench of the user-defined disturbances to ``noise`` (one Python call per body and callable).

        The kernel adds ``noise`` ``[f_world, τ_body]`` to the action, so the
        wrench is held over the period like the Gaussian wrench noise. A callable
        that raises or returns a bad wrench is a ``ValueError`` (nothing is
        stepped) -- or, with ``strict_disturbances`` off, its row gets no
        disturbance this period and is listed in ``disturbance_errors``.
        """
        rngs = self.rngs if rngs is None else rngs
        if not self.any_wrench_noise:
            self.noise[:] = 0.0
        errors = {}
        for i in range(self.n):
            try:
                w = self.noise[i]
                for d in self.user_disturbances:
                    f, tau = d.wrench(self.t[i], self.x[i], rngs[i])
                    w[:3] += f
                    w[3:] += tau
            except Exception as e:
                if self.strict_disturbances:
                    raise ValueError(f"user disturbance failed for body {i}: {type(e).__name__}: {e}") from e
                errors[i] = f"user disturbance: {type(e).__name__}: {e}"
                self.noise[i] = 0.0
        self.disturbance_errors = errors

    def bind_actions(self, actions: np.ndarray) -> None:
        """Declare ``actions`` (``(n, 7)`` float64, C order) the array its owner passes to every :meth:`step`.

        Steps with that array call the compiled step through its specialisation
        (:func:`pf_gym.algebra.compiled.specialisation`), without numba's dispatch: about 1 µs a step, a third of
        a single env's ``step``. Any other array goes through the dispatcher. The same machine code either way.
        """
        if not (
            type(actions) is np.ndarray
            and actions.dtype == np.float64
            and actions.shape == (self.n, NU)
            and actions.flags.c_contiguous
        ):
            raise ValueError(f"bind_actions needs a C-contiguous float64 array of shape ({self.n}, {NU})")
        self._direct = (actions, None, None)

    def advance(self, actions) -> None:
        """:meth:`step` without the noise draws (the noise arrays as they are): the compiled step and the flags."""
        bodies = self._bodies if self._bodies is not None else self.bodies
        d = self._direct
        if d is not None and actions is d[0]:
            if d[1] is not bodies:  # the first step, or the arrays were replaced (compaction)
                d = self._direct = (
                    actions,
                    bodies,
                    specialisation(K.step_batch, bodies, actions, self._table_data, self.step_cfg),
                )
            bad = d[2](bodies, actions, self._table_data, self.step_cfg)
        else:
            bad = K.step_batch(bodies, actions, self._table_data, self.step_cfg)
        if bad >= 0:
            raise ValueError(f"action must be finite; got {np.asarray(actions)[bad].tolist()} (entry {bad} of the batch)")

    def kernel_jobs(self, *, step: bool = True) -> list:
        """``(kernel, example arguments)`` of the compiled calls of this batch (reset; the step unless ``step`` is off).

        For :func:`pf_gym.algebra.compiled.precompile`: nothing is run.
        """
        rows = np.zeros(0, dtype=np.int64)
        jobs = [(K.reset_batch, (self.bodies, rows, self._table_data, self.step_cfg))]
        if step:
            jobs.append((K.step_batch, (self.bodies, np.zeros((self.n, NU)), self._table_data, self.step_cfg)))
        return jobs

    # -- views and compaction -----------------------------------------------------------------------------
    def rows_view(self, lo: int, hi: int) -> "Batch":
        """A batch over rows ``lo:hi`` whose arrays are views of this one's (for stepping chunks in threads)."""
        sub = _copy.copy(self)
        for name in self.ROW_ARRAYS:
            setattr(sub, name, getattr(self, name)[lo:hi])
        sub.rngs = self.rngs[lo:hi]
        sub.n = hi - lo
        sub._bodies = None
        sub._direct = None
        return sub

    def compact(self, keep) -> None:
        """Keep only the rows where ``keep`` (bool ``(n,)``) is true (copies; order preserved)."""
        keep = np.asarray(keep, dtype=bool)
        for name in self.ROW_ARRAYS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        self.rngs = [g for g, k in zip(self.rngs, keep) if k]
        self.n = int(keep.sum())
        self._bodies = None


#: bytes per body of a stepping env besides its rows of the batch (:meth:`Batch.row_bytes`): its
#: generator (~0.9 kB), the bounds of the batched spaces (~0.7 kB) and the arrays one step returns,
#: ``info`` included (~0.9 kB) -- measured with tracemalloc (``tests/envs/test_reliability.py``)
BODY_OVERHEAD_BYTES = 2500


def estimated_bytes(cfg: TaskConfig, n: int) -> int:
    """Memory ``n`` stepping bodies of ``cfg`` need (bytes; within ~15 % for the vector env)."""
    return n * (Batch.row_bytes(cfg) + BODY_OVERHEAD_BYTES)


def check_memory(cfg: TaskConfig, n: int, name: str = "num_envs") -> None:
    """Refuse ``n`` bodies (argument ``name``) whose arrays would not fit in the memory this process may still use.

    The limit is :func:`pf_gym._validate.available_memory` (``MemAvailable``, or a
    cgroup's limit); where it cannot be read, nothing is refused.
    """
    avail = available_memory()
    if avail is None:
        return
    per = estimated_bytes(cfg, 1)
    if n * per > avail:
        raise ValueError(
            f"{name} = {n} needs about {n * per / 2**30:.3g} GiB ({per / 1024:.2g} kiB per body) but only "
            f"{avail / 2**30:.3g} GiB are available; at most about {int(avail // per)} bodies fit"
        )
