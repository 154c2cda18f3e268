"""A reward for full-action policies on ``PoseFollowing-v0`` that rushing θ cannot game.

``PoseFollowing-v0``'s own reward pays ``clip(Δθ/(0.075 dt), −1, 1)`` per step
whatever the body does, and a policy drives θ itself (``θ̈`` is its seventh
action): it can race θ to θf while the body stays far behind, collect the whole
progress reward and end the episode "completed". :class:`TubeReward` closes
that gap. With ``e = ‖p − p_d(θ)‖`` (the Cartesian error: the lag along the path
counts as well as the contour error) after each step and a tube radius ``R``:

* progress is paid only for *new* ground inside the tube:
  ``r_prog = w_p · min(1, (θ_max,k − θ_max,k−1)/(v_ref dt))`` with ``θ_max`` the
  running maximum of θ (moving θ back and forth earns nothing twice), and only
  while ``e ≤ R``;
* bounded costs as the env's: ``− w_pos min(e/R, 1) − w_att φ/π − w_eff min(‖(f, τ)‖²/10², 1)``;
* ``e > R`` ends the episode (``terminated``, ``info["failure"] = "left the
  reward tube"``); so does the env's own failure (divergence, its tube,
  arriving with ``‖p − p_d(θf)‖`` above its ``arrival_radius``: "finished off the
  path") and arriving with ``e > arrival_radius`` (default ``R``), and the time
  limit. A failed episode is charged ``P = w_p (θf − θ0)/(v_ref dt)`` once.

Why it cannot be gamed: ``Σ r_prog ≤ w_p Σ Δθ_max/(v_ref dt) ≤ P`` for every
episode, so a failed episode's return is at most ``−(its costs) ≤ 0``, whatever
progress it claimed; an episode that stays in the tube and arrives keeps its
progress reward (``P`` when θ never moves faster than ``v_ref``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from pf_gym._validate import positive_number
from pf_gym.model.dynamics import THETA, X_P

#: the progress scale (1/s): the paper's fast profile, as in PoseFollowing-v0's reward
V_REF = 0.075
#: default weights (PoseFollowing-v0's defaults)
WEIGHTS = {"progress": 1.0, "position": 1.0, "attitude": 0.5, "effort": 0.01}
EFFORT_SCALE = 10.0
LEFT_TUBE = "left the reward tube"
OFF_PATH = "finished off the path"


class TubeReward(gym.Wrapper):
    """:mod:`pf_gym.rl.full_action`'s reward around a ``PoseFollowing-v0`` env (module docstring).

    ``tube_radius`` ``R`` (m), ``arrival_radius`` (m, default ``R``), ``weights``
    (some of ``progress``, ``position``, ``attitude``, ``effort``). Adds
    ``info["reward_failure"]`` (``""`` or why the episode failed) and
    ``info["cartesian_error"]``.
    """

    def __init__(self, env, tube_radius: float, arrival_radius: float | None = None, weights: dict | None = None):
        super().__init__(env)
        self.radius = positive_number(tube_radius, "tube_radius")
        self.arrival = self.radius if arrival_radius is None else positive_number(arrival_radius, "arrival_radius")
        w = dict(WEIGHTS)
        for k, v in (weights or {}).items():
            if k not in WEIGHTS:
                raise ValueError(f"weights: unknown key {k!r}; expected some of {sorted(WEIGHTS)}")
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"weights[{k!r}] must be a non-negative number, got {v!r}")
            w[k] = float(v)
        self.weights = w
        u = env.unwrapped
        self.reference = u.reference
        self.dt = float(u.dt)
        self.high = np.asarray(u.action_space.high, dtype=np.float64)
        span = float(self.reference.thetaf - self.reference.theta0)
        self.failure_penalty = w["progress"] * span / (V_REF * self.dt)
        self._theta_max = None

    def error(self, obs) -> float:
        """``‖p − p_d(θ)‖`` of a ``PoseFollowing-v0`` observation (θ outside the domain: the nearer end's ``p_d``)."""
        o = np.asarray(obs, dtype=np.float64)
        ref = self.reference
        th = min(max(float(o[THETA]), ref.theta0), ref.thetaf)
        return float(np.linalg.norm(o[X_P : X_P + 3] - ref.position(th)))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._theta_max = float(obs[THETA])
        return obs, dict(info, reward_failure="", cartesian_error=self.error(obs))

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        w = self.weights
        e = self.error(obs)
        th = float(obs[THETA])
        gain = max(0.0, th - self._theta_max)
        self._theta_max = max(self._theta_max, th)
        inside = e <= self.radius
        u = np.clip(np.asarray(action, dtype=np.float64), -self.high, self.high)
        reward = (
            (w["progress"] * min(1.0, gain / (V_REF * self.dt)) if inside else 0.0)
            - w["position"] * min(e / self.radius, 1.0)
            - w["attitude"] * float(info["attitude_error"]) / np.pi
            - w["effort"] * min(float(u[:6] @ u[:6]) / EFFORT_SCALE**2, 1.0)
        )
        failure = ""
        if not inside:
            failure = LEFT_TUBE
        elif info.get("failure"):
            failure = str(info["failure"])
        elif terminated and e > self.arrival:
            failure = OFF_PATH
        elif truncated and not terminated:
            failure = "time limit"
        if failure:
            reward -= self.failure_penalty
            terminated = terminated or failure in (LEFT_TUBE, OFF_PATH)
        return obs, float(reward), bool(terminated), bool(truncated), dict(info, reward_failure=failure, cartesian_error=e)
