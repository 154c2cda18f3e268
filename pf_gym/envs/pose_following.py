"""``pf_gym/PoseFollowing-v0``: a rigid body steered along a reference pose."""

from __future__ import annotations

import numpy as np
import gymnasium as gym
from gymnasium import spaces

from ..dynamics import NU
from . import kernel as K
from .task import Batch, TaskConfig

INFO_SCALARS = ("t", "theta", "theta_dot", "position_error", "attitude_error", "attitude_distance",
                "transverse_distance", "int_position_error", "int_attitude_error")  # fmt: skip


def info_from_aux(aux: np.ndarray) -> dict:
    """The ``info`` dict of one body from its kernel ``aux`` row."""
    vals = aux.tolist()
    info = dict(zip(INFO_SCALARS, vals[:9]))
    info["disturbance"] = aux[K.A_DIST : K.A_DIST + 6].copy()
    info["action_clipped"] = vals[K.A_CLIP] > 0.0
    info["failure"] = K.FAILURES[int(vals[K.A_FAIL])]
    return info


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

    ``Box(-high, high, (7,), float64)`` in physical units; out-of-bound actions
    are clipped and ``info["action_clipped"]`` is then ``True``. For RL, wrap the
    env in ``gymnasium.wrappers.RescaleAction(env, -1, 1)``.

    | Index | Action                 | Frame | Unit   | Bound (default)      |
    |-------|------------------------|-------|--------|----------------------|
    | 0–2   | force ``f``            | world | N      | ±``force_limit`` (100) |
    | 3–5   | torque ``τ``           | body  | N·m    | ±``torque_limit`` (10) |
    | 6     | ``θ̈`` (pose-parameter) | –     | 1/s²   | ±``theta_ddot_limit`` (10) |

    ## Observation Space

    ``Box(-inf, inf, (31,), float64)``:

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

    ``env.unwrapped.reference`` is the reference object; ``mass``,
    ``inertia`` (3×3), ``dt`` and ``timing_law`` are attributes, so model-based
    controllers can read them.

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
    angle ``~ U(0, max_angle)``; at rest; ``θ`` = the parameter of the closest
    path point within ``θ_a ± 25 %`` of the domain; ``θ̇ = 0``. Explicit options
    override sampled parts. With a timing law, ``θ̇ = 1/T``.

    ## Episode End

    * ``terminated`` when ``θ ≥ θf − theta_tolerance`` (default 1e-3), or when the
      state diverges: non-finite (the last finite state is kept), position error
      above ``max_position_error``, speed above ``max_speed`` or angular speed above
      ``max_angular_speed``. ``info["failure"]`` names the reason (``""`` if none).
    * ``truncated`` when ``t ≥ max_time`` (s). ``gym.make`` also adds a
      ``TimeLimit`` of ``max_time/dt`` steps for the *default* ``dt``.

    ## Info

    At reset and every step: ``t``, ``theta``, ``theta_dot``,
    ``position_error`` (‖p_e‖, m), ``attitude_error`` (rotation angle of
    ``q̂_e``, rad, closer of ``±Î``), ``attitude_distance`` (``min(‖r_e − 1‖,
    ‖r_e + 1‖)``), ``transverse_distance`` (``d⊥``: the part of ``p − p_d(θ)``
    orthogonal to the tangent), ``int_position_error`` and
    ``int_attitude_error`` (trapezoidal running integrals of ``position_error``
    and ``attitude_distance`` -- the metrics of the paper's authors),
    ``disturbance`` (applied ``[f_world, τ_body]``), ``action_clipped``,
    ``failure``.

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
      dicts with a ``"type"`` key).
    * ``table_nodes``: nodes of the reference's interpolation table (default 4097).

    Unknown keywords raise ``TypeError``; bad values raise ``ValueError`` naming them.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 30}

    def __init__(self, *, render_mode: str | None = None, **kwargs):
        try:
            self.config = TaskConfig(**kwargs)
        except TypeError as e:
            raise TypeError(f"PoseFollowing-v0: {e}") from None
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        cfg = self.config
        self.reference = cfg.ref
        self.mass = cfg.mass
        self.inertia = cfg.J.copy()
        self.dt = cfg.dt
        self.timing_law = cfg.timing_law
        high = cfg.action_high
        self.action_space = spaces.Box(-high, high, (NU,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (K.OBS_DIM,), np.float64)
        self._batch = Batch(cfg, 1)
        self._u = np.zeros((1, NU))
        self._renderer = None
        self._trail = []

    @property
    def state(self) -> np.ndarray:
        """The true state ``[p, ṗ, q, ω, θ, θ̇]`` (a copy)."""
        return self._batch.x[0].copy()

    @property
    def time(self) -> float:
        return float(self._batch.t[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._batch.reset_rows([0], [self.np_random], [options])
        self._trail = [self._batch.x[0, :3].copy()]
        if self.render_mode == "human":
            self.render()
        return self._batch.obs[0].copy(), info_from_aux(self._batch.aux[0])

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (NU,):
            raise ValueError(f"action must have shape ({NU},) = [f(3), tau(3), theta_ddot], got shape {a.shape}")
        b = self._batch
        self._u[0] = a
        if b.any_wrench_noise or b.any_obs_noise:
            b.draw_noise([self.np_random])
        b.step(self._u)
        aux = b.aux[0]
        info = info_from_aux(aux)
        terminated = bool(aux[K.A_TERM])
        truncated = (not terminated) and aux[K.A_T] >= self.config.max_time - 1e-9
        if self.render_mode is not None:
            self._trail.append(b.x[0, :3].copy())
            if self.render_mode == "human":
                self.render()
        return b.obs[0].copy(), float(b.reward[0]), terminated, bool(truncated), info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human' to gym.make")
            return None
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.reference, human=self.render_mode == "human", fps=self.metadata["render_fps"])
        b = self._batch
        frame = self._renderer.draw(b.x[0], np.asarray(self._trail), b.aux[0, K.A_DIST : K.A_DIST + 6], b.t[0])
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
