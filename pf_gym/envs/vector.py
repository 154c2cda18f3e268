"""``pf_gym/PoseFollowing-v0`` as a natively batched vector env.

``gym.make_vec("pf_gym/PoseFollowing-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds :class:`PoseFollowingVectorEnv`: ``N`` bodies held as ``(N, ...)`` arrays
in one :class:`~pf_gym.envs.simulator.Batch` and advanced by one call of the
compiled step (:func:`pf_gym.envs.kernel.step_batch`) -- the same routine, on
the same arrays, as the single env, which is a batch of one. Sub-env ``i``
reproduces ``gym.make("pf_gym/PoseFollowing-v0", **kwargs)`` reset with seed
``seed + i`` step for step.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pf_gym._validate import float_array, integer, shown
from pf_gym.envs import kernel as K
from pf_gym.envs.config import PlantShortcuts, TaskConfig, action_high_f32, observation_bounds
from pf_gym.envs.info import InfoExtras, infos_from_aux
from pf_gym.envs.simulator import Batch, check_memory
from pf_gym.envs.starts import RESET_OPTIONS, check_starts, split_options  # noqa: F401 - re-exported
from pf_gym.model.dynamics import NU

CONFIG_KEYWORDS = TaskConfig.keywords()

#: fewest bodies per thread worth a thread (below it the step runs in the calling thread: the
#: hand-off to a thread costs more than it saves; ``pf-gym speed --threads 2`` measures both)
MIN_ROWS_PER_THREAD = 2048


def _autoreset_mode(value) -> AutoresetMode:
    """An ``AutoresetMode`` from itself, its value (``"NextStep"``) or snake case (``"next_step"``)."""
    if isinstance(value, AutoresetMode):
        return value
    if isinstance(value, str):
        key = value.replace("_", "").lower()
        for m in AutoresetMode:
            if m.value.lower() == key:
                return m
    raise ValueError(
        f"autoreset_mode must be an AutoresetMode or one of {[m.value for m in AutoresetMode]} "
        f"(or snake case, e.g. 'next_step'), got {value!r}"
    )


class PoseFollowingVectorEnv(PlantShortcuts, VectorEnv):
    r"""
    ``N`` independent ``PoseFollowing-v0`` bodies, simulated as ``(N, ...)`` arrays.

    Everything per body -- dynamics, reward, termination, observation, ``info``
    -- is that of :class:`~pf_gym.envs.pose_following.PoseFollowingEnv` (its
    docstring is the spec), computed by the same compiled step on all rows at
    once. ``step`` is one kernel call plus a fixed number of numpy operations;
    Python loops run only over the bodies being reset and, when a noise
    disturbance is configured, over the bodies drawing their noise.

    ## Spaces

    ``single_action_space`` / ``single_observation_space`` are the single env's
    ``action_space`` / ``observation_space``; ``action_space`` and
    ``observation_space`` are them batched: ``(N, 7)`` and ``(N, 31)``.

    ## Seeding

    Each body owns a ``np.random.Generator`` (start, random pulses, noise, mass
    randomization), as the single env owns ``np_random``. ``reset(seed=s)``
    seeds body ``i`` with ``s + i`` (as ``SyncVectorEnv``); ``seed`` may also be
    a list of ``N`` ints or ``None`` (``None``: keep the body's generator, or
    seed it from entropy at the first reset). ``np_random`` is the tuple of the
    generators.

    ## Reset options

    ``options`` is ``None``, a dict for all bodies, or a list of ``N`` dicts.
    In a dict, an entry with a leading per-env axis of length ``N`` is split
    across the bodies: ``p``, ``v``, ``w`` of shape ``(N, 3)``, ``q`` of shape
    ``(N, 4)``, ``theta`` and ``theta_dot`` of shape ``(N,)``, ``random_start``
    as a list of ``N`` values (see :func:`split_options`). The key
    ``reset_mask`` (bool array ``(N,)``, Gymnasium's convention) resets only
    those bodies; the returned ``info`` then carries values only where the mask
    is set (``_key`` masks).

    ## Autoreset

    ``metadata["autoreset_mode"]`` is the mode chosen with ``autoreset_mode``
    (default ``NEXT_STEP``, Gymnasium's default), with the semantics of
    ``SyncVectorEnv``:

    * ``NEXT_STEP``: a body whose episode ended (``terminated or truncated``) is
      reset at the *next* ``step``, whose action for it is ignored; for that body
      the step returns the reset observation and reset ``info``, reward 0 and
      ``terminated = truncated = False``.
    * ``SAME_STEP``: a body whose episode ends is reset within the same ``step``;
      the step returns the reset observation and reset ``info``, and the ending
      observation and ``info`` under ``info["final_obs"]`` (object array, ``None``
      elsewhere) and ``info["final_info"]`` (dict of arrays), masked by
      ``info["_final_obs"]`` / ``info["_final_info"]``.
    * ``DISABLED``: no automatic reset; reset ended bodies with
      ``reset(options={"reset_mask": ended})``. Stepping an ended body raises
      ``gymnasium.error.ResetNeeded``.

    Automatic resets draw from each body's generator and use
    ``autoreset_options`` (default ``None``: the default start, like
    ``SyncVectorEnv``, which calls ``env.reset()`` without options); these are
    checked at construction (each body's start computed once), so an automatic
    reset cannot fail. A rejected ``reset`` leaves every body as it was:
    states, clocks, step counts, generators and seeds.

    ## Episode end

    ``terminated`` as in the single env. ``truncated`` when ``t ≥ max_time``, or
    after ``max_episode_steps`` steps if given: ``gym.make_vec`` passes the
    registered 120 000, as ``gym.make`` adds a ``TimeLimit`` of 120 000 steps to
    the single env.

    ## Info

    The single env's keys, each an array over the bodies with its ``_key``
    mask: float arrays ``(N,)`` for the scalars, ``disturbance`` ``(N, 6)``,
    ``action_clipped`` bool ``(N,)``, ``failure`` object ``(N,)`` of strings;
    and the keys plant options add (``contour_error`` ``(N,)``,
    ``applied_action`` ``(N, 7)``, ``episode_mass`` ``(N,)``,
    ``episode_inertia`` ``(N, 3, 3)``; :class:`~pf_gym.envs.info.InfoExtras`).

    ## Arguments

    ``num_envs`` (``N`` ≥ 1, and its arrays must fit in the available memory:
    ``pf_gym.envs.simulator.check_memory``); every keyword of the single env (``reference``,
    ``mass``, ``inertia``, ``dt``, ``substeps``, ``disturbances``,
    ``timing_law``, ``max_time``, ... -- one validated
    :class:`~pf_gym.envs.config.TaskConfig` shared by the bodies); and

    * ``max_episode_steps``: step limit per episode (``None``: only ``max_time``).
    * ``autoreset_mode``: an ``AutoresetMode`` or its name: ``"next_step"``
      (default), ``"same_step"``, ``"disabled"`` (or ``"NextStep"``, ...).
    * ``autoreset_options``: reset options of the automatic resets (as for ``reset``).
    * ``copy``: return a copy of the observation array (default ``True``); with
      ``False`` the returned array is overwritten by the next step.
    * ``threads``: split the bodies into this many contiguous chunks stepped in
      parallel threads (the compiled step releases the GIL); results are
      identical to ``threads=1``. Default 1.

    ``reference``, ``mass``, ``inertia`` (3×3), ``dt``, ``timing_law`` and
    ``config`` are attributes, so ``baselines.make(name, vec_env)`` works; ``state``
    (N, 15) and ``time`` (N,) are the true states and clocks.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        autoreset_options=None,
        copy: bool = True,
        threads: int = 1,
        render_mode: str | None = None,
        **kwargs,
    ):
        unknown = sorted(set(kwargs) - set(CONFIG_KEYWORDS))
        if unknown:
            accepted = [
                "num_envs",
                "max_episode_steps",
                "autoreset_mode",
                "autoreset_options",
                "copy",
                "threads",
                "render_mode",
                *CONFIG_KEYWORDS,
            ]
            raise TypeError(f"PoseFollowingVectorEnv: unknown keyword argument(s) {unknown}; accepted: {accepted}")
        num_envs = integer(num_envs, "num_envs", lo=1)
        max_episode_steps = integer(max_episode_steps, "max_episode_steps", lo=1, allow_none=True)
        mode = _autoreset_mode(autoreset_mode)
        threads = integer(threads, "threads", lo=1)
        if render_mode is not None:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported by the vector env; render single envs "
                "(gym.make_vec(..., vectorization_mode='sync', render_mode=...))"
            )
        if not isinstance(copy, (bool, np.bool_)):
            raise ValueError(f"copy must be True or False, got {copy!r}")

        self.config = cfg = TaskConfig(**kwargs)
        check_memory(cfg, num_envs)
        self.num_envs = n = num_envs
        self.max_episode_steps = max_episode_steps
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.copy = bool(copy)
        self._autoreset_options = split_options(autoreset_options, n, "autoreset_options")
        check_starts(cfg, self._autoreset_options, "autoreset_options")

        high = action_high_f32(cfg)
        self.single_action_space = spaces.Box(-high, high, (NU,), np.float32)
        low, high = observation_bounds(cfg)
        self.single_observation_space = spaces.Box(low, high, (K.OBS_DIM,), np.float64)
        try:  # where the available memory is unknown, check_memory cannot refuse up front
            self.action_space = batch_space(self.single_action_space, n)
            self.observation_space = batch_space(self.single_observation_space, n)
            self._batch = Batch(cfg, n)
            self._u = np.zeros((n, NU))
            self._batch.bind_actions(self._u)  # every step passes self._u: the compiled step without dispatch
        except MemoryError:
            raise MemoryError(f"num_envs = {n}: not enough memory for the arrays of {n} bodies") from None
        self._extras = InfoExtras(cfg)
        self._rngs: list = [None] * n
        self._seeds: list = [None] * n
        self._steps = np.zeros(n, dtype=np.int64)
        self._ended = np.zeros(n, dtype=bool)  # episode ended at the last step (reset pending)
        self._any_ended = False
        self._started = False
        self._spare_rng = np.random.default_rng(0)  # absorbs the noise draws of bodies being reset

        self.threads = int(threads)
        self._pool = None
        self._chunks = []
        k = min(self.threads, n // MIN_ROWS_PER_THREAD)
        if k > 1:
            self._chunks = self._chunk_batches(k)
            self._pool = ThreadPoolExecutor(max_workers=k - 1, thread_name_prefix="pf_gym-vector")

    # -- threaded step: the same compiled step on contiguous row views ----------------------
    def _chunk_batches(self, k: int) -> list:
        b = self._batch
        bounds = np.linspace(0, b.n, k + 1).round().astype(int)
        return [(b.rows_view(lo, hi), slice(lo, hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]

    def _kernel_step(self, u: np.ndarray, noise_rngs) -> None:
        b = self._batch
        if self._pool is None:
            b.step(u, noise_rngs)
            return
        bad = np.flatnonzero(~np.isfinite(u).all(axis=1))
        if bad.size:  # checked up front so that no chunk advances (as in the serial step)
            raise ValueError(f"action must be finite; got {u[bad[0]].tolist()} (entry {bad[0]} of the batch)")
        if b.any_wrench_noise or b.any_obs_noise:
            b.draw_noise(noise_rngs)
        (first, rows0), rest = self._chunks[0], self._chunks[1:]
        futures = [self._pool.submit(sub.advance, u[rows]) for sub, rows in rest]
        first.advance(u[rows0])  # the calling thread steps the first chunk
        for f in futures:
            f.result()

    # -- seeding ---------------------------------------------------------------------
    @property
    def np_random(self) -> tuple:
        """The generators of the bodies (seeded from entropy if not yet seeded)."""
        for i, rng in enumerate(self._rngs):
            if rng is None:
                self._rngs[i], self._seeds[i] = seeding.np_random()
        return tuple(self._rngs)

    @property
    def np_random_seed(self) -> tuple:
        """The seeds of the bodies' generators (``None`` where not yet seeded)."""
        return tuple(self._seeds)

    def _seed_list(self, seed) -> list:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != n:
                raise ValueError(f"seed as a list must have num_envs = {n} entries, got {len(seed)}")
            for s in seed:
                integer(s, "seed entries", allow_none=True)
            return [None if s is None else int(s) for s in seed]
        raise ValueError(f"seed must be None, an int or a list of {n} ints, got {seed!r}")

    # -- state -----------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """True states ``(N, 15)`` ``[p, ṗ, q, ω, θ, θ̇]`` (a copy)."""
        return self._batch.x.copy()

    @property
    def time(self) -> np.ndarray:
        """Simulated time ``t`` (s) of each body since its last reset (a copy)."""
        return self._batch.t.copy()

    @property
    def episode_mass(self) -> np.ndarray:
        """Mass of each body this episode (after ``mass_randomization`` and ``model_mismatch``)."""
        return self._batch.mass.copy()

    @property
    def episode_inertia(self) -> np.ndarray:
        """Inertia matrix ``(N, 3, 3)`` of each body this episode (after ``mass_randomization`` and ``model_mismatch``)."""
        return self._batch.J.copy()

    # -- info --------------------------------------------------------------------------
    def _infos(self, rows: np.ndarray | None = None) -> dict:
        """Batched ``info`` (:func:`pf_gym.envs.info.infos_from_aux`); with ``rows`` (bool mask) only those carry values."""
        info = infos_from_aux(self._batch.aux, rows)
        return self._extras.add_batched(info, self._batch, rows) if self._extras.any else info

    def _obs(self) -> np.ndarray:
        return self._batch.obs.copy() if self.copy else self._batch.obs

    # -- API -----------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        """Reset all bodies (or those in ``options["reset_mask"]``); see the class docstring."""
        n = self.num_envs
        seeds = self._seed_list(seed)
        mask = None
        if isinstance(options, dict) and "reset_mask" in options:
            options = dict(options)
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray):
                raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(mask)}")
            if mask.shape != (n,):
                raise ValueError(f"options['reset_mask'] must have shape ({n},), got {mask.shape}")
            if mask.dtype != np.bool_:
                raise TypeError(f"options['reset_mask'] must have dtype bool, got {mask.dtype}")
            if not mask.any():
                raise ValueError("options['reset_mask'] must contain at least one True value")
            if not self._started and not mask.all():
                raise gym.error.ResetNeeded("the first reset must reset every body (no reset_mask, or an all-True one)")
        opts = split_options(options, n)
        rows = np.arange(n) if mask is None else np.flatnonzero(mask)
        before = (list(self._rngs), list(self._seeds))
        for i in rows:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], self._seeds[i] = seeding.np_random(seeds[i])
        try:
            self._reset_rows(rows, [opts[i] for i in rows])
        except BaseException:  # a rejected reset leaves every body as it was: generators and seeds too
            self._rngs, self._seeds = before
            raise
        self._started = True
        return self._obs(), self._infos(mask)

    def _reset_rows(self, rows: np.ndarray, options_list: list) -> None:
        self._batch.reset_rows(rows, [self._rngs[i] for i in rows], options_list)
        self._steps[rows] = 0
        self._ended[rows] = False
        self._any_ended = bool(self._ended.any())

    def _autoreset(self, rows: np.ndarray) -> None:
        try:
            self._reset_rows(rows, [self._autoreset_options[i] for i in rows])
        except ValueError as e:  # not expected (the options were checked): stop rather than step on
            self._started = False
            raise gym.error.ResetNeeded(f"the automatic reset of bodies {rows.tolist()} failed ({e}); call reset()") from e

    def step(self, actions):
        """Advance every body by one control period (autoreset per ``metadata["autoreset_mode"]``)."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        n = self.num_envs
        if type(actions) is not np.ndarray or actions.dtype.kind not in "fiu":  # no strings, booleans, complex, objects
            a = float_array(actions)
            if a is None:
                raise ValueError(f"actions must be real numbers of shape ({n}, {NU}), got {shown(actions)}")
            actions = a
        if actions.shape != (n, NU):
            raise ValueError(f"actions must have shape (num_envs, {NU}) = ({n}, {NU}), got shape {actions.shape}")
        u = self._u
        u[...] = actions
        mode = self.autoreset_mode
        ended = self._ended.copy() if self._any_ended else None
        if ended is not None:
            if mode == AutoresetMode.DISABLED:
                raise gym.error.ResetNeeded(
                    f"bodies {np.flatnonzero(ended).tolist()} ended; with autoreset_mode=DISABLED reset them with "
                    "reset(options={'reset_mask': mask})"
                )
            u[ended] = 0.0  # their actions are ignored (they are reset below)
        b = self._batch
        rngs = None if ended is None else [self._spare_rng if e else g for e, g in zip(ended, self._rngs)]
        self._kernel_step(u, rngs)
        self._steps += 1
        terminated = b.terminated.copy()
        truncated = b.truncated.copy()
        if self.max_episode_steps is not None:
            truncated |= self._steps >= self.max_episode_steps
        reward = b.reward.copy()

        if mode == AutoresetMode.NEXT_STEP:
            if ended is not None:
                rows = np.flatnonzero(ended)
                self._autoreset(rows)
                reward[ended] = 0.0
                terminated[ended] = False
                truncated[ended] = False
            self._ended = terminated | truncated
            self._any_ended = bool(self._ended.any())
            return self._obs(), reward, terminated, truncated, self._infos()

        done = terminated | truncated
        if mode == AutoresetMode.SAME_STEP and done.any():
            rows = np.flatnonzero(done)
            final_obs = np.full(n, None, dtype=object)
            for i in rows:
                final_obs[i] = b.obs[i].copy()
            final_info = self._infos(done)
            self._autoreset(rows)
            info = self._infos()
            info.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
            return self._obs(), reward, terminated, truncated, info
        if mode == AutoresetMode.DISABLED:
            self._ended = done
            self._any_ended = bool(done.any())
        return self._obs(), reward, terminated, truncated, self._infos()

    def close_extras(self, **kwargs) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
            self._chunks = []

    def __repr__(self) -> str:
        return f"PoseFollowingVectorEnv(num_envs={self.num_envs}, autoreset_mode={self.autoreset_mode.value})"


def _declared_signature():
    """``PoseFollowingVectorEnv(num_envs, *, <its own options>, <every plant keyword of TaskConfig>)``: the same
    keywords, defaults and order as ``PoseFollowingEnv`` (``inspect.signature`` and IDEs show them all)."""
    import inspect

    own = inspect.signature(PoseFollowingVectorEnv.__init__)
    params = [p for p in own.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
    return own.replace(parameters=params + TaskConfig.parameters())


PoseFollowingVectorEnv.__init__.__signature__ = _declared_signature()
