"""``Residual-v0`` natively batched: ``N`` episodes in one :class:`~pf_gym.envs.simulator.Batch`.

One compiled step per control period for all running rows
(:func:`~pf_gym.rl.residual_maps.step_active`), one ``predict`` of the base
controller for all rows, the θ-policy's features on all rows at once. The
single env :class:`pf_gym.rl.residual.ResidualEnv` is a batch of one, and
:func:`pf_gym.rl.vec_env.sb3_vec_env` (``core=ResidualBatch``) wraps it as an SB3 ``VecEnv``.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from pf_gym._validate import finite_number, positive_number
from pf_gym.envs import kernel as K
from pf_gym.envs import plant_of
from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.envs.simulator import Batch
from pf_gym.model.dynamics import NU
from pf_gym.model.score import FAILURE_PENALTY, W_DEVIATION, episode_score
from pf_gym.rl.full_action import V_REF
from pf_gym.rl.residual_maps import (
    DEFAULT_BASE,
    O_BASE,
    OBS_DIM,
    OWN_KEYWORDS,
    Tables,
    correction_bounds,
    jsonable,
    make_base,
    seed_range,
    step_active,
)
from pf_gym.rl.theta_features import FEATURE_CLIP, ThetaFeatures, default_disturbances, default_random_start
from pf_gym.rl.theta_loop import decision_steps


class ResidualBatch:
    """``n`` episodes of ``Residual-v0`` with the keywords of :class:`ResidualEnv` (its docstring), in one batch.

    :meth:`reset_rows` starts episodes, :meth:`step` makes one decision for every
    row: ``(observations (n, OBS_DIM) float32, reward (n,), terminated, truncated, ends)``
    with ``ends`` a dict ``row -> {"completion_time", "failed", "score", "int_transverse_distance", "episode_seed"}``
    for the rows whose episode ended. Row ``i`` is ``ResidualEnv`` reset with its seed, decision for decision.
    """

    render_mode = None

    def __init__(
        self,
        n: int = 1,
        *,
        reference="sine",
        dt: float = 3e-3,
        decision_period: float = 0.03,
        base=DEFAULT_BASE,
        base_params: dict | None = None,
        force_bound: float = 2.0,
        torque_bound: float = 0.02,
        theta_ddot_bound: float = 0.0,
        disturbances=None,
        random_start=True,
        episode_seeds: dict | None = None,
        progress_weight: float | None = None,
        max_time: float = 60.0,
        mass: float = 1.0,
        inertia=(0.01, 0.01, 0.01),
        plant_options: dict | None = None,
    ):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be a positive integer (rows of the batch), got {n!r}")
        self.n = n = int(n)
        if plant_options is None:
            plant_options = {}
        if not isinstance(plant_options, dict):
            raise ValueError(f"plant_options must be a dict of PoseFollowing-v0 keywords, got {plant_options!r}")
        clash = sorted(set(plant_options) & set(OWN_KEYWORDS))
        if clash:
            raise ValueError(f"plant_options: give {clash} as Residual-v0 keywords, not in plant_options")
        if disturbances is None:
            disturbances = default_disturbances()
        # the task as first defined: no arrival judgement unless plant_options sets one (as ThetaPolicy-v0; a suite
        # task's options set theirs)
        plant_options = {"arrival_radius": None, **plant_options}
        self.inner = PoseFollowingEnv(
            reference=reference, dt=dt, disturbances=disturbances, max_time=max_time, mass=mass, inertia=inertia, **plant_options
        )
        self.cfg = self.inner.config
        self.plant = plant_of(self.inner)
        self.reference = self.inner.reference
        self.dt = self.inner.dt
        self.max_time = self.cfg.max_time
        self.decision_period = positive_number(decision_period, "decision_period")
        self.k = decision_steps(self.decision_period, self.dt)
        if not isinstance(random_start, (bool, dict)):
            raise ValueError(f"random_start must be True, False or a dict of random_start settings, got {random_start!r}")
        self.random_start = default_random_start(self.reference) if random_start is True else random_start
        high = np.asarray(self.inner.action_space.high, dtype=np.float64)
        self.bounds = correction_bounds(force_bound, torque_bound, theta_ddot_bound, high)
        if progress_weight is None:
            progress_weight = 1.0 / V_REF
        try:
            progress_weight = finite_number(progress_weight, "progress_weight")
        except ValueError:
            progress_weight = -1.0
        if not progress_weight >= 0:
            raise ValueError(f"progress_weight must be a non-negative number, got {progress_weight!r}")
        self.progress_weight = progress_weight
        self.episode_seeds = seed_range(episode_seeds)
        if base_params is not None and not isinstance(base_params, dict):
            raise ValueError(f"base_params must be a dict of the base controller's parameters, got {base_params!r}")
        self.base_spec, self.base_params = base, dict(base_params or {})
        self.base = make_base(base, self.inner, self.base_params)
        self.maps = Tables(self.plant)
        self.features = ThetaFeatures(self.plant, high, V_REF)
        self.action_dim = 7 if self.bounds[2] > 0 else 6
        self.action_space = spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32)
        self.observation_space = spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, (OBS_DIM,), np.float32)
        self.batch = Batch(self.cfg, n)
        self.features.reset(self.batch.obs)
        self.rngs: list = [None] * n
        self.samplers: list = [None] * n
        self.episode_seed = np.full(n, -1, dtype=np.int64)
        self._spare = np.random.default_rng(0)  # absorbs the noise draws of the rows that already ended
        self._rows = np.arange(n, dtype=np.int64)
        self.dev = np.zeros(n)
        self.last = np.zeros(n)
        self.base_u = np.zeros((n, NU))
        self.corr = np.zeros((n, NU))
        self.u = np.zeros((n, NU))
        self.base_state = None
        self._es = np.ones(n, dtype=bool)

    def policy_config(self) -> dict:
        """What a controller needs to reproduce this env's decisions (stored with trained models)."""
        spec = self.base_spec if isinstance(self.base_spec, str) else None
        return {
            "decision_period": self.decision_period,
            "force_bound": float(self.bounds[0]),
            "torque_bound": float(self.bounds[1]),
            "theta_ddot_bound": float(self.bounds[2]),
            "base": {"spec": spec, "params": jsonable(self.base_params)},
            "obs_dim": OBS_DIM,
            "action_dim": self.action_dim,
        }

    # -- the base controller ------------------------------------------------------------------------
    def _predict_base(self) -> None:
        """The base actions at the current observations (one ``predict`` of all rows; ``episode_start`` marks the new ones)."""
        u, self.base_state = self.base.predict(
            self.batch.obs, state=self.base_state, episode_start=self._es.copy(), deterministic=True
        )
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.n, NU) or not np.all(np.isfinite(u)):
            raise ValueError(
                f"the base controller {self.base!r} returned {u.shape} actions (finite: {bool(np.all(np.isfinite(u)))}), expected finite {(self.n, NU)}"
            )
        self.base_u[:] = u
        self._es[:] = False

    def _observe(self, rows) -> np.ndarray:
        obs = self.batch.obs
        out = np.empty((rows.shape[0], OBS_DIM), dtype=np.float32)
        out[:, :O_BASE] = self.features(obs, rows)
        out[:, O_BASE:] = self.maps.base_observation(obs, self.base_u, rows)
        return out

    # -- episodes -----------------------------------------------------------------------------------
    def seed_of(self, i: int, seed):
        """The generator of row ``i``'s next episode (see :class:`ResidualEnv`, Starting State); records its seed."""
        if self.episode_seeds is None:
            if seed is not None or self.rngs[i] is None:
                self.rngs[i] = seeding.np_random(seed)[0]
                self.episode_seed[i] = -1 if seed is None else int(seed)
            else:
                self.episode_seed[i] = -1  # the row's generator continued: no seed of its own
            return self.rngs[i]
        if seed is not None or self.samplers[i] is None:
            self.samplers[i] = np.random.default_rng(seed)
        first, count = self.episode_seeds
        s = first + int(self.samplers[i].integers(count))
        self.episode_seed[i] = s
        self.rngs[i] = seeding.np_random(s)[0]
        return self.rngs[i]

    def reset_rows(self, rows, seeds, options=None) -> np.ndarray:
        """Start episodes in ``rows`` (each with its seed, see :meth:`seed_of`, and reset options); their observations."""
        rows = np.asarray(rows, dtype=np.int64)
        default = {"random_start": self.random_start} if self.random_start else None
        opts = [default] * rows.size if options is None else [default if o is None else o for o in options]
        gens = [self.seed_of(int(i), s) for i, s in zip(rows, seeds)]
        b = self.batch
        b.reset_rows(rows, gens, opts)
        self.dev[rows] = 0.0
        self.last[rows] = b.aux[rows, K.A_DPERP]
        self.corr[rows] = 0.0
        self.features.reset(b.obs, rows)
        self._es[rows] = True
        self._predict_base()
        return self._observe(rows)

    def step(self, actions):
        """One decision of every row (class docstring); rows that end within it are not stepped further."""
        b = self.batch
        a = np.asarray(actions, dtype=np.float64).reshape(self.n, -1)
        if a.shape[1] != self.action_dim:
            raise ValueError(f"actions must have {self.action_dim} entries per row, got shape {np.shape(actions)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"actions must be finite, got {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)
        self.maps.correction(a, b.obs, self._rows, self.bounds, self.corr)
        t0, th0, int0 = b.aux[:, K.A_T].copy(), b.aux[:, K.A_THETA].copy(), self.dev.copy()
        running = ~(b.terminated | b.truncated)  # a row that ended and was not reset stays as it is
        active = running.copy()
        half = 0.5 * self.dt
        for j in range(self.k):
            if j:
                self._predict_base()
            np.add(self.base_u, self.corr, out=self.u)
            every = bool(active.all())
            self.features.record(b.obs, self.u, None if every else np.flatnonzero(active))
            rngs = self.rngs if every else [g if on else self._spare for g, on in zip(self.rngs, active)]
            if b.any_wrench_noise or b.any_obs_noise:
                b.draw_noise(rngs)
            if b.user_disturbances:
                b.add_user_wrench(rngs)
            bad = step_active(b.bodies, self.u, active, b._table_data, b.step_cfg)
            if bad >= 0:
                raise ValueError(f"base action + correction is not finite in row {bad}: {self.u[bad].tolist()}")
            d = b.aux[:, K.A_DPERP]
            self.dev[active] += half * (self.last[active] + d[active])
            self.last[active] = d[active]
            active &= ~(b.terminated | b.truncated)
            if not active.any():
                break
        self._predict_base()
        term, trunc = b.terminated & running, b.truncated & running
        done = term | trunc
        failed = done & ((b.aux[:, K.A_FAIL] > 0) | (trunc & ~term))
        t = b.aux[:, K.A_T]
        t_end = np.where(failed, self.max_time, t)
        reward = (
            self.progress_weight * (b.aux[:, K.A_THETA] - th0)
            - (t_end - t0)
            - W_DEVIATION * (self.dev - int0)
            - FAILURE_PENALTY * failed
        ) / self.decision_period
        reward[~running] = 0.0
        ends = {}
        for i in np.flatnonzero(done):
            ends[int(i)] = {
                "int_transverse_distance": float(self.dev[i]),
                "episode_seed": int(self.episode_seed[i]),
                **episode_score(float(t[i]), float(self.dev[i]), bool(failed[i]), self.max_time),
            }
        return self._observe(self._rows), reward, term, trunc, ends

    def close(self):
        self.inner.close()
