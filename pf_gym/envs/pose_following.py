"""``pf_gym/PoseFollowing-v0``: a rigid body steered along a reference pose."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from pf_gym._validate import float_array, shown
from pf_gym.envs import kernel as K
from pf_gym.envs.config import DEFAULT_ARRIVAL_RADIUS, PlantShortcuts, TaskConfig, action_high_f32, env_spec, observation_bounds
from pf_gym.envs.info import InfoExtras, info_from_aux
from pf_gym.envs.rendering import Trail
from pf_gym.envs.simulator import Batch
from pf_gym.model.dynamics import NU, P

#: the env's keywords besides ``render_mode``: the fields of :class:`~pf_gym.envs.config.TaskConfig`
CONFIG_KEYWORDS = TaskConfig.keywords()


class PoseFollowingEnv(PlantShortcuts, gym.Env):
    r"""
    ## Description

    A free rigid body (no gravity) has to follow a *geometric reference*: a path
    ``p_d(θ)`` with a moving frame ``q_d(θ)`` (paper eq. 3), where the pose
    parameter ``θ`` is itself a state whose acceleration ``θ̈`` is an input (the
    augmented dynamics, eq. 4). This is the setting of Arrizabalaga & Ryll,
    *Pose-Following with Dual Quaternions* (CDC 2023). The body obeys
    ``m p̈ = f`` and ``J ω̇ = τ − ω × Jω``; the control period ``dt`` is split into
    ``substeps`` RK4 steps with the action held constant.

    Plant options, all off by default (then the plant is the paper's exactly):

    * ``gravity``: ``m p̈ = f + m g + f_dist`` (world ``g``; ``m`` the episode's
      true mass). ``plant.gravity`` tells controllers; the built-in ones cancel
      it by feedforward (``−m g``, with the nominal mass).
    * ``action_delay = k``: the plant applies the wrench ``(f, τ)`` chosen ``k``
      control periods earlier (a ring buffer per body; at reset it holds the
      hover wrench ``plant.hover_action`` -- ``−m g`` with the nominal mass, or
      zeros). ``θ̈`` is the controller's own virtual input and acts at once.
    * ``force_norm_limit``, ``torque_norm_limit``: after the per-axis box,
      ``f`` is scaled down to ``‖f‖ ≤ F`` and ``τ`` to ``‖τ‖ ≤ T`` (direction kept).
    * ``tube_radius``: see Episode End. (``arrival_radius``, on by default at
      1 m, only judges the end of an episode, never the plant: see Episode End.)
    * Model mismatch is a disturbance (``model_mismatch``, ``mass_randomization``):
      the simulated body's mass and inertia differ from ``plant``, which is all
      a controller is given.

    With ``timing_law=T`` the same env becomes a **pose-tracking** task:
    ``θ(t) = θ_start + t/T`` is driven by the clock (``θ̇ = 1/T`` from the
    start) and the action's ``θ̈`` is ignored, so that tracking and following
    controllers meet the identical plant, reference and disturbances.

    ## Action Space

    ``Box(-high, high, (7,), float32)`` in physical units (float64 actions are
    accepted and used at full precision; the float32 bounds are rounded towards
    zero so that they lie inside the clip limits). Out-of-bound actions are
    clipped to ``±limit`` (then to the norm limits, if set) and
    ``info["action_clipped"]`` is then ``True`` (with a delay: the action applied
    in the period, chosen ``action_delay`` periods earlier); a
    non-finite action or a wrong shape is a ``ValueError``. For RL, wrap the env
    in ``gymnasium.wrappers.RescaleAction(env, -1, 1)``.

    | Index | Action                 | Frame | Unit   | Bound (default)      |
    |-------|------------------------|-------|--------|----------------------|
    | 0–2   | force ``f``            | world | N      | ±``force_limit`` (100); ``‖f‖ ≤ force_norm_limit`` |
    | 3–5   | torque ``τ``           | body  | N·m    | ±``torque_limit`` (10); ``‖τ‖ ≤ torque_norm_limit`` |
    | 6     | ``θ̈`` (pose-parameter) | –     | 1/s²   | ±``theta_ddot_limit`` (10) |

    ## Observation Space

    ``Box(low, high, (31,), float64)`` with finite bounds implied by the
    divergence limits (``pf_gym.envs.config.observation_bounds``; e.g. ``|ṗ_i| ≤
    max_speed``, ``|ω_i| ≤ max_angular_speed``, ``|q_i| ≤ 1``). A state that has
    not diverged always lies inside them; the observation is clipped to them,
    which only acts on the step where the state diverges (an entry that is NaN
    there, from ``inf − inf``, becomes its upper bound), so it is always finite.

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

    ``env.unwrapped.plant`` is the nominal model (:class:`~pf_gym.model.plant.Plant`:
    mass, 3×3 inertia, ``dt``, substeps, reference and its table, action bounds,
    timing law), the one object model-based controllers read
    (:func:`pf_gym.envs.plant_of` finds it through wrappers and vector envs);
    ``reference``, ``mass``, ``inertia``, ``dt`` and ``timing_law`` are
    shortcuts to it. ``episode_mass`` and ``episode_inertia`` are those of the
    current episode (after ``mass_randomization`` and ``model_mismatch``) and ``state`` is the true state.

    ## Rewards

    Per step, with ``Δθ`` the progress during the step, ``‖p_e‖`` and ``φ_e``
    the position and attitude errors after it and ``u`` the clipped force/torque:

    ``r = w_progress·clip(Δθ / (0.075·dt), −1, 1) − w_position·min(‖p_e‖/1 m, 1)
    − w_attitude·φ_e/π − w_effort·min(‖(f, τ)‖² / 10², 1)``

    so ``r ∈ [−(w_progress + w_position + w_attitude + w_effort), w_progress]``.
    Defaults ``reward_weights = {"progress": 1, "position": 1, "attitude": 0.5,
    "effort": 0.01}``; 0.075 is the paper's fast velocity profile.

    It rewards θ progress up to the paper's pace, less the pose error (capped at
    1 m) and a little effort. The reward does not judge arrival; the episode end
    does: with the default ``arrival_radius = 1`` m a policy that races θ to θf
    and leaves the body behind ends ``terminated`` with ``info["failure"] =
    "finished off the path"`` (and ``bench`` counts it as failed), while an
    episode that reaches θf on the path ends with ``failure = ""``. The reward of
    that last step is the same either way: penalise a failure in a wrapper if
    the learner should see it (``info["failure"] != ""``).
    ``arrival_radius=None`` (or ``False``; ``arrival_radius = false`` in a
    scenario file) turns the check off (racing θ then "arrives").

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
    * With ``tube_radius``: ``terminated`` with ``info["failure"] = "left the
      tube"`` once the contour error -- the distance from ``p`` to the path, its
      closest point followed continuously from the start (warm-started search
      around the last one, across the seam of a closed path,
      ``pf_gym.model.references.closest.closest_point_wrapped``) --
      exceeds it. A start outside the tube is a ``ValueError``.
    * With ``arrival_radius`` ``r`` (default 1 m; ``None`` turns it off): reaching ``θ ≥ θf − theta_tolerance`` with the
      Cartesian error ``‖p − p_d(θ)‖`` above ``r`` is a failure, ``"finished off
      the path"``; so is reaching it while the body's own closest path point
      (followed continuously from the start, as for the tube) is more than
      ``2 r`` of arc length before the end -- on a closed path ``p_d(θf) =
      p_d(θ0)``, and a body parked at its start while θ raced would otherwise
      arrive. The episode *arrives* only when neither holds.
    * ``truncated`` when ``t ≥ max_time`` (s), i.e. after ``⌈max_time/dt⌉``
      steps, whatever ``dt``. No ``TimeLimit`` is registered: ``max_time`` is the
      limit, and ``env.spec.max_episode_steps`` is its step count (also without
      ``gym.make``), so ``gymnasium.wrappers.TimeAwareObservation`` works as it
      is. ``gym.make(..., max_episode_steps=k)`` adds a ``TimeLimit`` of ``k`` steps.
    * After ``terminated`` or ``truncated``, ``step()`` raises
      ``gymnasium.error.ResetNeeded`` until ``reset()`` (the vector env's
      autoreset modes define what happens there instead).

    ## Info

    At reset and every step (the same keys): ``t``, ``theta``, ``theta_dot``,
    ``position_error`` (‖p_e‖, m), ``attitude_error`` (rotation angle of
    ``q̂_e``, rad, closer of ``±Î``), ``attitude_distance`` (``min(‖r_e − 1‖,
    ‖r_e + 1‖)``), ``transverse_distance`` (``d⊥``: the part of ``p − p_d(θ)``
    orthogonal to the tangent), ``int_position_error`` and
    ``int_attitude_error`` (trapezoidal running integrals of ``position_error``
    and ``attitude_distance`` over the episode -- the metrics of the paper's
    authors), ``disturbance`` (the wrench ``[f_world, τ_body]`` applied during
    the last step; zeros at reset), ``action_clipped``, ``failure``. Options
    add keys (present at reset and every step alike): with ``tube_radius``,
    ``contour_error`` (m); with ``action_delay`` or a norm limit,
    ``applied_action`` (the 7 entries the plant applied over the last period,
    after delay and clipping; zeros at reset); with ``mass_randomization`` or
    ``model_mismatch``, ``episode_mass`` and ``episode_inertia`` (3×3) -- the
    true values, for analysis only (controllers see neither info nor them).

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
    an orange arrow while it is non-zero; ``t`` and ``θ`` in the title. For
    videos that play in real time use ``pf_gym.envs.video.RecordVideo`` (it records
    every ``frame_skip``-th period; ``pip install 'pf_gym[video]'`` for ``.mp4``).
    ``render_mode="human"`` shows the same frames in a pyplot window about every
    ``1/(render_fps·dt)`` steps (near real time), if the pyplot backend is
    interactive; otherwise it warns once and shows nothing.

    ## Arguments

    ``gym.make("pf_gym/PoseFollowing-v0", **keywords)`` or ``PoseFollowingEnv(**keywords)``;
    every keyword is optional (the defaults are the paper's plant):

    | Keyword              | Default              | Meaning |
    |----------------------|----------------------|---------|
    | `reference`          | `"spatial"`          | `"spatial"` (study 2), `"sine"` (study 1), `"helix"`, `"line"` or a `pf_gym.model.references.Reference` |
    | `mass`               | `1.0`                | kg |
    | `inertia`            | `(0.01, 0.01, 0.01)` | kg·m²: 3 diagonal values or a symmetric positive-definite 3×3 matrix |
    | `dt`                 | `0.001`              | control period (s); the action is held over it |
    | `substeps`           | `1`                  | RK4 steps per control period |
    | `disturbances`       | `()`                 | specs of `pf_gym.model.disturbances` (or dicts with a `"type"` key) |
    | `timing_law`         | `None`               | `T` (s): θ = θ_start + t/T by the clock (pose-tracking, see Description) |
    | `max_time`           | `120.0`              | episode time limit (s): truncation |
    | `reward_weights`     | `None`               | dict with some of `progress`, `position`, `attitude`, `effort` (non-negative) |
    | `force_limit`        | `100.0`              | action bound on each force component (N) |
    | `torque_limit`       | `10.0`               | action bound on each torque component (N·m) |
    | `theta_ddot_limit`   | `10.0`               | action bound on θ̈ (1/s²) |
    | `theta_tolerance`    | `0.001`              | the episode ends at θ ≥ θf − theta_tolerance |
    | `max_position_error` | `1000.0`             | divergence limit on ‖p − p_d(θ)‖ (m) |
    | `max_speed`          | `1000.0`             | divergence limit on ‖ṗ‖ (m/s) |
    | `max_angular_speed`  | `10000.0`            | divergence limit on ‖ω‖ (rad/s) |
    | `table_nodes`        | `None`               | nodes of the reference's interpolation table (`None`: 4097) |
    | `gravity`            | `None`               | `None` (free body), `g` ≥ 0 (m/s², along −z) or a world 3-vector: `m p̈ = f + m g + f_dist` |
    | `action_delay`       | `0`                  | control periods between choosing a wrench `(f, τ)` and the plant applying it |
    | `force_norm_limit`   | `None`               | `‖f‖ ≤ F` (N) on top of the box (`None`: box only) |
    | `torque_norm_limit`  | `None`               | `‖τ‖ ≤ T` (N·m) on top of the box (`None`: box only) |
    | `arrival_radius`     | `1.0`                | reaching θf counts as arriving only with `‖p − p_d(θ)‖` ≤ it (m); else failure (`None` or `False`: off) |
    | `tube_radius`        | `None`               | a contour error (distance to the path) above it is a failure (m) |
    | `pace`               | `None`               | the task's progress pace θ_vd: a profile preset name or a number (1/s); a setting every controller reads alike (`rules_of(env).pace`), the plant ignores it |
    | `render_mode`        | `None`               | `"rgb_array"`, `"human"` or `None` |

    An unknown keyword is a ``TypeError`` naming it and listing the accepted
    ones; a bad value is a ``ValueError`` naming it. Numbers are real numbers
    (not strings, booleans or complex) within ``pf_gym.envs.config``'s bounds:
    ``dt ≥ 1e-9`` s, ``max_time ≤ 1e9`` s and ``max_time/dt ≤ 1e8`` periods,
    ``substeps ≤ 1e6``, every limit ``≤ 1e12``, ``timing_law ≥ 1e-9`` s.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 30}
    _spec: EnvSpec | None = None

    def __init__(
        self,
        *,
        reference="spatial",
        mass: float = 1.0,
        inertia=(0.01, 0.01, 0.01),
        dt: float = 1e-3,
        substeps: int = 1,
        disturbances=(),
        timing_law: float | None = None,
        max_time: float = 120.0,
        reward_weights: dict | None = None,
        force_limit: float = 100.0,
        torque_limit: float = 10.0,
        theta_ddot_limit: float = 10.0,
        theta_tolerance: float = 1e-3,
        max_position_error: float = 1e3,
        max_speed: float = 1e3,
        max_angular_speed: float = 1e4,
        table_nodes: int | None = None,
        gravity=None,
        action_delay: int = 0,
        force_norm_limit: float | None = None,
        torque_norm_limit: float | None = None,
        arrival_radius: float | None = DEFAULT_ARRIVAL_RADIUS,
        tube_radius: float | None = None,
        pace=None,
        render_mode: str | None = None,
        **unknown_keywords,
    ):
        if unknown_keywords:
            raise TypeError(
                f"PoseFollowing-v0: unknown keyword argument(s) {sorted(unknown_keywords)}; "
                f"accepted: {[*CONFIG_KEYWORDS, 'render_mode']}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        given = {k: v for k, v in locals().items() if k in CONFIG_KEYWORDS}  # the keywords as given
        self.config = cfg = TaskConfig(**given)
        self.render_mode = render_mode
        self._keywords = dict(given, render_mode=render_mode)
        high = action_high_f32(cfg)
        self.action_space = spaces.Box(-high, high, (NU,), np.float32)
        low, high = observation_bounds(cfg)
        self.observation_space = spaces.Box(low, high, (K.OBS_DIM,), np.float64)
        self._batch = Batch(cfg, 1)
        self._extras = InfoExtras(cfg)
        self._u = np.zeros((1, NU))
        self._bind_views()
        self._started = False
        self._live = False  # reset and not ended since: step() is allowed
        self._renderer = None
        self._trail = Trail(every=max(1, round(1.0 / (self.metadata["render_fps"] * cfg.dt))))

    def _bind_views(self) -> None:
        """Row-0 views of the batch arrays (cached: they are used on every step)."""
        b = self._batch
        self._u0, self._obs0, self._aux0, self._x0 = self._u[0], b.obs[0], b.aux[0], b.x[0]
        b.bind_actions(self._u)  # every step passes self._u: the compiled step is called without dispatch

    @property
    def spec(self) -> EnvSpec:
        """The env's spec with ``max_episode_steps`` = ``⌈max_time/dt⌉`` (:func:`pf_gym.envs.config.env_spec`)."""
        return env_spec(self._spec, self.config, self._keywords)

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self._spec = value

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
        """The mass of this episode: ``mass`` times the draws of ``mass_randomization`` and ``model_mismatch``, if any."""
        return float(self._batch.mass[0])

    @property
    def episode_inertia(self) -> np.ndarray:
        """The inertia matrix of this episode: ``inertia`` after the draws of ``mass_randomization`` and ``model_mismatch``."""
        return self._batch.J[0].copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        before = (self._np_random, self._np_random_seed)
        super().reset(seed=seed)
        try:
            self._batch.reset_rows([0], [self.np_random], [options])
        except BaseException:  # a rejected reset leaves the env as it was, its generator included
            self._np_random, self._np_random_seed = before
            raise
        self._started = True
        self._live = True
        self._trail.clear()
        self._push_trail()
        if self.render_mode == "human":
            self.render()
        return self._obs0.copy(), self._info()

    def step(self, action):
        if not self._live:
            raise gym.error.ResetNeeded(
                "the episode has ended (terminated or truncated): call reset() before step()"
                if self._started
                else "call reset() before step()"
            )
        if type(action) is not np.ndarray or action.dtype.kind not in "fiu":  # no strings, booleans, complex, objects
            a = float_array(action)
            if a is None:
                raise ValueError(f"action must be {NU} real numbers [f(3), tau(3), theta_ddot], got {shown(action)}")
            action = a
        if action.shape != (NU,):
            raise ValueError(f"action must have shape ({NU},) = [f(3), tau(3), theta_ddot], got shape {action.shape}")
        self._u0[:] = action
        b = self._batch
        b.step(self._u)
        info = self._info()
        terminated = bool(b.terminated[0])
        truncated = bool(b.truncated[0])
        self._live = not (terminated or truncated)
        if self.render_mode is not None:
            self._push_trail()
            if self.render_mode == "human" and self._trail.due():  # about real time at render_fps
                self.render()
        return self._obs0.copy(), float(b.reward[0]), terminated, truncated, info

    def _info(self) -> dict:
        info = info_from_aux(self._aux0)
        return self._extras.add(info, self._batch, 0) if self._extras.any else info

    def _push_trail(self) -> None:
        if self.render_mode is not None:
            self._trail.push(self._x0[P])

    def render(self):
        """The current frame: ``(H, W, 3)`` uint8 for ``"rgb_array"``; ``None`` for ``"human"``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human' to gym.make")
            return None
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            from pf_gym.envs.rendering import Renderer

            self._renderer = Renderer(self.reference, human=self.render_mode == "human", fps=self.metadata["render_fps"])
        b = self._batch
        frame = self._renderer.draw(self._x0, self._trail.points, self._aux0[K.AUX_DIST], b.t[0])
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
