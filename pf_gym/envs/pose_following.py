"""``pf_gym/PoseFollowing-v0``: a rigid body steered along a reference pose."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..dynamics import NU
from . import kernel as K
from .task import Batch, TaskConfig, action_high_f32, observation_bounds

#: constructor keywords besides ``render_mode`` (the fields of :class:`~pf_gym.envs.task.TaskConfig`)
CONFIG_KEYWORDS = tuple(f.name for f in dataclasses.fields(TaskConfig) if f.init)

FAILURES = K.FAILURES
INFO_SCALARS = (
    "t",
    "theta",
    "theta_dot",
    "position_error",
    "attitude_error",
    "attitude_distance",
    "transverse_distance",
    "int_position_error",
    "int_attitude_error",
)


def info_from_aux(aux: np.ndarray) -> dict:
    """The ``info`` dict of one body from its kernel ``aux`` row (keys: INFO_SCALARS, then
    ``disturbance``, ``action_clipped``, ``failure``)."""
    v = aux.tolist()
    return {
        "t": v[0],
        "theta": v[1],
        "theta_dot": v[2],
        "position_error": v[3],
        "attitude_error": v[4],
        "attitude_distance": v[5],
        "transverse_distance": v[6],
        "int_position_error": v[7],
        "int_attitude_error": v[8],
        "disturbance": aux[9:15].copy(),
        "action_clipped": v[15] > 0.0,
        "failure": FAILURES[int(v[16])],
    }


assert K.AUX_FIELDS[: len(INFO_SCALARS)] == INFO_SCALARS and (K.A_DIST, K.A_CLIP, K.A_FAIL) == (9, 15, 16)


class PoseFollowingEnv(gym.Env):
    r"""
    ## Description

    A free rigid body (no gravity) has to follow a *geometric reference*: a path
    ``p_d(θ)`` with a moving frame ``q_d(θ)`` (paper eq. 3), where the pose
    parameter ``θ`` is itself a state whose acceleration ``θ̈`` is an input (the
    augmented dynamics, eq. 4). This is the setting of Arrizabalaga & Ryll,
    *Pose-Following with Dual Quaternions* (CDC 2023). The body obeys
    ``m p̈ = f`` and ``J ω̇ = τ − ω × Jω``; the control period ``dt`` is split into
    ``substeps`` RK4 steps with the action held constant.

    With ``timing_law=T`` the same env becomes a **pose-tracking** task:
    ``θ(t) = θ_start + t/T`` is driven by the clock (``θ̇ = 1/T`` from the
    start) and the action's ``θ̈`` is ignored, so that tracking and following
    controllers meet the identical plant, reference and disturbances.

    ## Action Space

    ``Box(-high, high, (7,), float32)`` in physical units (float64 actions are
    accepted and used at full precision; the float32 bounds are rounded towards
    zero so that they lie inside the clip limits). Out-of-bound actions are
    clipped to ``±limit`` and ``info["action_clipped"]`` is then ``True``; a
    non-finite action or a wrong shape is a ``ValueError``. For RL, wrap the env
    in ``gymnasium.wrappers.RescaleAction(env, -1, 1)``.

    | Index | Action                 | Frame | Unit   | Bound (default)      |
    |-------|------------------------|-------|--------|----------------------|
    | 0–2   | force ``f``            | world | N      | ±``force_limit`` (100) |
    | 3–5   | torque ``τ``           | body  | N·m    | ±``torque_limit`` (10) |
    | 6     | ``θ̈`` (pose-parameter) | –     | 1/s²   | ±``theta_ddot_limit`` (10) |

    ## Observation Space

    ``Box(low, high, (31,), float64)`` with finite bounds implied by the
    divergence limits (``pf_gym.envs.task.observation_bounds``; e.g. ``|ṗ_i| ≤
    max_speed``, ``|ω_i| ≤ max_angular_speed``, ``|q_i| ≤ 1``). A state that has
    not diverged always lies inside them; the observation is clipped to them,
    which only acts on the step where the state diverges.

    | Index | Observation                                   | Frame | Unit      |
    |-------|-----------------------------------------------|-------|-----------|
    | 0–2   | position ``p``                                | world | m         |
    | 3–5   | velocity ``ṗ``                                | world | m/s       |
    | 6–9   | attitude ``q`` (w, x, y, z), body → world     | –     | –         |
    | 10–12 | angular velocity ``ω``                        | body  | rad/s     |
    | 13    | pose parameter ``θ``                          | –     | –         |
    | 14    | ``θ̇``                                         | –     | 1/s       |
    | 15–22 | pose error ``q̂_e = q̂ ∘ q̂_d*(θ)`` (eq. 6)       | –     | –, m      |
    | 23–30 | twist error ``ω̂_e = ω̂ − θ̇ Ad_{q̂_e} ω̂_d`` (15b)  | world | rad/s, m/s |

    Indices 23 and 27 (the scalar slots of the dual vector) are always 0. With
    an ``observation_noise`` disturbance, entries 0–12 are the *noisy* state and
    15–30 are computed from it; ``info`` always reports the true errors.

    ``env.unwrapped.reference`` is the reference object; ``mass``,
    ``inertia`` (3×3), ``dt`` and ``timing_law`` are attributes (the nominal
    values), so model-based controllers can read them; ``episode_mass`` and
    ``episode_inertia`` are those of the current episode (after
    ``mass_randomization``) and ``state`` is the true state.

    ## Rewards

    Per step, with ``Δθ`` the progress during the step, ``‖p_e‖`` and ``φ_e``
    the position and attitude errors after it and ``u`` the clipped force/torque:

    ``r = w_progress·clip(Δθ / (0.075·dt), −1, 1) − w_position·min(‖p_e‖/1 m, 1)
    − w_attitude·φ_e/π − w_effort·min(‖(f, τ)‖² / 10², 1)``

    so ``r ∈ [−(w_progress + w_position + w_attitude + w_effort), w_progress]``.
    Defaults ``reward_weights = {"progress": 1, "position": 1, "attitude": 0.5,
    "effort": 0.01}``; 0.075 is the paper's fast velocity profile.

    ## Starting State

    ``reset(options=...)``: options ``p``, ``v``, ``q``, ``w``, ``theta``,
    ``theta_dot`` set the state explicitly; missing ones default to the
    reference pose at ``θ`` (default ``θ0``) at rest. ``options={"random_start":
    True}`` or a dict with ``radius`` (m, default 3), ``max_angle`` (rad, default
    π) and ``theta`` (interval, default the first 10 % of the domain) samples:
    an anchor ``θ_a ~ U(theta)``; a position uniform in the ball of ``radius``
    around ``p_d(θ_a)``; with ``max_angle = π`` a uniformly random attitude
    (Haar measure), otherwise ``q_d(θ_a)`` turned about a uniform axis by an
    angle ``~ U(0, max_angle)``; at rest; ``θ̇ = 0``. Explicit options override
    sampled parts (the draws are made all the same, so the random stream does not
    depend on them); then, unless ``theta`` is given, ``θ`` = the parameter of the
    path point closest to the start position within ``θ_a ± 25 %`` of the domain.
    With a timing law, ``θ̇ = 1/T`` (the ``theta_dot`` option is ignored) and
    ``θ_start`` = the start θ. A start that already violates a divergence limit
    (below), or ``|theta_dot| > theta_ddot_limit·max_time``, or an unknown option
    or ``random_start`` key is a ``ValueError``. All randomness (start, random
    pulses, noise, mass randomization) comes from ``self.np_random``.

    ## Episode End

    * ``terminated`` when ``θ ≥ θf − theta_tolerance`` (default 1e-3; also with a
      timing law), or when the state diverges: non-finite (the last finite state
      is kept), ``‖p − p_d(θ)‖`` above ``max_position_error``, ``‖ṗ‖`` above
      ``max_speed`` or ``‖ω‖`` above ``max_angular_speed``. ``info["failure"]``
      names the reason (``""`` if none). Observations are never NaN.
    * ``truncated`` when ``t ≥ max_time`` (s), i.e. after ``⌈max_time/dt⌉``
      steps. ``gym.make`` also adds a ``TimeLimit`` of 120 000 steps, which is
      ``max_time/dt`` of the defaults; with a smaller ``dt`` or a longer
      ``max_time`` pass ``max_episode_steps=⌈max_time/dt⌉`` to ``gym.make``.

    ## Info

    At reset and every step (the same keys): ``t``, ``theta``, ``theta_dot``,
    ``position_error`` (‖p_e‖, m), ``attitude_error`` (rotation angle of
    ``q̂_e``, rad, closer of ``±Î``), ``attitude_distance`` (``min(‖r_e − 1‖,
    ‖r_e + 1‖)``), ``transverse_distance`` (``d⊥``: the part of ``p − p_d(θ)``
    orthogonal to the tangent), ``int_position_error`` and
    ``int_attitude_error`` (trapezoidal running integrals of ``position_error``
    and ``attitude_distance`` over the episode -- the metrics of the paper's
    authors), ``disturbance`` (the wrench ``[f_world, τ_body]`` applied during
    the last step; zeros at reset), ``action_clipped``, ``failure``.

    ``θ`` itself is not bounded: it may fall below ``θ0`` (negative ``θ̇``);
    the reference is then evaluated at the nearest end of its domain.

    Disturbance pulses are evaluated at the start of each control period (from
    θ and t then) and held over it like the action; a ``theta_window`` pulse is
    on while ``lo < θ < hi``, a ``time_window`` pulse while ``lo ≤ t < hi``.

    ## Rendering

    ``render_mode="rgb_array"``: ``render()`` returns a ``(480, 640, 3)`` uint8
    frame drawn with matplotlib's Agg canvas (headless): the path with its moving
    frame (``e1, e2, e3`` in red, green, blue) at a few θ and, dashed, at the
    current θ; the body and its axes; the trail so far; the disturbance force as
    an orange arrow while it is non-zero; ``t`` and ``θ`` in the title. Works
    with ``gymnasium.wrappers.RecordVideo`` (needs ``moviepy``).
    ``render_mode="human"`` shows the same frames in a pyplot window about every
    ``1/(render_fps·dt)`` steps (near real time), if the pyplot backend is
    interactive; otherwise it warns once and shows nothing.

    ## Arguments

    ``gym.make("pf_gym/PoseFollowing-v0", reference="spatial", mass=1.0,
    inertia=(0.01, 0.01, 0.01), dt=1e-3, substeps=1, disturbances=(),
    timing_law=None, max_time=120.0, reward_weights=None, render_mode=None,
    force_limit=100, torque_limit=10, theta_ddot_limit=10, theta_tolerance=1e-3,
    max_position_error=1e3, max_speed=1e3, max_angular_speed=1e4, table_nodes=None)``

    * ``reference``: ``"spatial"`` (study 2), ``"sine"`` (study 1), ``"helix"``,
      ``"line"`` or a :class:`pf_gym.references.Reference`.
    * ``inertia``: 3 diagonal values or a symmetric positive-definite 3×3 matrix.
    * ``disturbances``: a list of specs from :mod:`pf_gym.disturbances` (or
      dicts with a ``"type"`` key); unknown types or fields are ``ValueError``.
    * ``timing_law``: ``T`` (s) turns the env into pose-tracking (see Description).
    * ``reward_weights``: a dict with some of the keys ``progress``, ``position``,
      ``attitude``, ``effort`` (non-negative).
    * ``force_limit``, ``torque_limit``, ``theta_ddot_limit``: the action bounds.
    * ``max_position_error``, ``max_speed``, ``max_angular_speed``: divergence limits.
    * ``table_nodes``: nodes of the reference's interpolation table (default 4097).

    Unknown keywords raise ``TypeError``; bad values raise ``ValueError`` naming them.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 30}

    def __init__(self, *, render_mode: str | None = None, **kwargs):
        unknown = sorted(set(kwargs) - set(CONFIG_KEYWORDS))
        if unknown:
            raise TypeError(
                f"PoseFollowing-v0: unknown keyword argument(s) {unknown}; accepted: {['render_mode', *CONFIG_KEYWORDS]}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = cfg = TaskConfig(**kwargs)
        self.render_mode = render_mode
        self.reference = cfg.ref
        self.mass = cfg.mass
        self.inertia = cfg.J.copy()
        self.dt = cfg.dt
        self.timing_law = cfg.timing_law
        self.action_space = spaces.Box(-action_high_f32(cfg), action_high_f32(cfg), (NU,), np.float32)
        low, high = observation_bounds(cfg)
        self.observation_space = spaces.Box(low, high, (K.OBS_DIM,), np.float64)
        self._batch = Batch(cfg, 1)
        self._u = np.zeros((1, NU))
        self._bind_views()
        self._noise = False
        self._rngs = None
        self._started = False
        self._renderer = None
        self._trail = np.zeros((1024, 3))
        self._trail_n = 0
        # human mode draws every `_human_every` steps: about real time at render_fps
        self._human_every = max(1, round(1.0 / (self.metadata["render_fps"] * cfg.dt)))

    def _bind_views(self) -> None:
        """Row-0 views of the batch arrays (cached: they are used on every step)."""
        b = self._batch
        self._u0, self._obs0, self._aux0, self._x0 = self._u[0], b.obs[0], b.aux[0], b.x[0]

    @property
    def state(self) -> np.ndarray:
        """The true state ``[p, ṗ, q, ω, θ, θ̇]`` (a copy)."""
        return self._x0.copy()

    @property
    def time(self) -> float:
        """Simulated time ``t`` (s) since the last reset."""
        return float(self._batch.t[0])

    @property
    def episode_mass(self) -> float:
        """The mass of this episode (``mass`` times the draw of ``mass_randomization``, if any)."""
        return float(self._batch.mass[0])

    @property
    def episode_inertia(self) -> np.ndarray:
        """The inertia matrix of this episode (``inertia`` times the draw of ``mass_randomization``)."""
        return self._batch.J[0].copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        b = self._batch
        b.reset_rows([0], [self.np_random], [options])
        self._noise = b.any_wrench_noise or b.any_obs_noise
        self._rngs = [self.np_random]
        self._started = True
        self._trail_n = 0
        self._push_trail()
        if self.render_mode == "human":
            self.render()
        return self._obs0.copy(), info_from_aux(self._aux0)

    def step(self, action):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        if np.shape(action) != (NU,):
            raise ValueError(f"action must have shape ({NU},) = [f(3), tau(3), theta_ddot], got shape {np.shape(action)}")
        try:
            self._u0[:] = action
        except (TypeError, ValueError):
            raise ValueError(f"action must be {NU} real numbers, got {action!r}") from None
        b = self._batch
        if self._noise:
            b.draw_noise(self._rngs)
        b.step(self._u)
        aux = self._aux0
        info = info_from_aux(aux)
        terminated = bool(aux[K.A_TERM] > 0.0)
        truncated = bool(b.t[0] >= b.t_truncate)
        if self.render_mode is not None:
            self._push_trail()
            if self.render_mode == "human" and (self._trail_n - 1) % self._human_every == 0:
                self.render()
        return self._obs0.copy(), float(b.reward[0]), terminated, truncated, info

    def _push_trail(self) -> None:
        if self.render_mode is None:
            return
        if self._trail_n == len(self._trail):
            self._trail = np.concatenate([self._trail, np.zeros_like(self._trail)])
        self._trail[self._trail_n] = self._x0[:3]
        self._trail_n += 1

    def render(self):
        """The current frame: ``(H, W, 3)`` uint8 for ``"rgb_array"``; ``None`` for ``"human"``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human' to gym.make")
            return None
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.reference, human=self.render_mode == "human", fps=self.metadata["render_fps"])
        b = self._batch
        frame = self._renderer.draw(self._x0, self._trail[: self._trail_n], self._aux0[K.A_DIST : K.A_DIST + 6], b.t[0])
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None  # matplotlib figures are not pickled; redrawn on demand
        for k in ("_u0", "_obs0", "_aux0", "_x0"):  # views would unpickle as copies
            del state[k]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind_views()
