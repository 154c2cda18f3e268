"""``pf_gym/ThetaPolicy-v0``: learn how fast to progress along the path (the θ-policy).

The paper leaves ``θ̈`` to hand-designed velocity profiles (Theorem 2, eq. 11).
Here a policy chooses it, and everything else stays the paper's: inside the
env, the dual-quaternion pose-following law of :mod:`baselines.pose_following`
(eqs. 8–10 with the λ switch) supplies the force and torque at every control
period, on the unchanged ``PoseFollowing-v0`` plant.

Three pieces are shared with the harness controller
(:class:`pf_gym.rl.LearnedThetaController`), so that a policy behaves
identically in this env and on ``PoseFollowing-v0``:

* :func:`theta_command` -- the documented action mapping ``a ↦ θ̇`` command;
* :class:`InnerLoop` -- ``(obs, command) ↦ [f, τ, θ̈]`` through the compiled law;
* :class:`ThetaFeatures` -- the policy's observation, computed from
  ``PoseFollowing-v0`` observations and the applied actions only.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pf_gym._validate import finite_number, positive_number
from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.model.score import FAILURE_PENALTY, W_DEVIATION, DeviationIntegral, episode_failed, episode_score
from pf_gym.rl.theta_features import FEATURE_CLIP, ThetaFeatures, default_disturbances, default_random_start
from pf_gym.rl.theta_loop import InnerLoop, check_v_range, decision_steps, theta_command

#: keywords of ThetaPolicy-v0 that go to the inner env (not allowed again in ``plant_options``)
_OWN_KEYWORDS = ("reference", "dt", "disturbances", "max_time", "mass", "inertia", "timing_law", "render_mode")


class ThetaPolicyEnv(gym.Env):
    r"""
    ## Description

    The pose-parameter input of ``PoseFollowing-v0`` (Arrizabalaga & Ryll, CDC
    2023) as the only decision: every ``decision_period`` the policy sets a θ̇
    command ``v``; for the next ``k = decision_period/dt`` control periods the
    inner loop applies ``θ̈ = −kθ (θ̇ − v)`` (eq. 11 with a learned ``θ_vd``) and
    the force and torque of the dual-quaternion pose-following law (eqs. 8–10,
    with the λ switch and this ``θ̈`` in the feedforward (9)), on the unchanged
    ``PoseFollowing-v0`` plant (an inner :class:`PoseFollowingEnv`).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, mapped by :func:`theta_command` to
    ``v = v_min + (a + 1)/2 · (v_max − v_min)`` (1/s); out-of-range actions are
    clipped. The default ``v_range = (0.01, 0.075)`` is exactly the range of the
    paper's distance profiles (``θ_vd`` from 0.01 far from the path to 0.075
    near it), so the policy competes with them on *when* to slow down, not on a
    higher top speed.

    ## Observation Space

    ``Box(-10, 10, (29,), float32)``: the features of :class:`ThetaFeatures`
    (progress, θ̇, pose and twist errors in the path frame, ``d⊥`` and its rate,
    the estimated disturbance, the path speed and the curvature ahead). With
    ``preview=True``, ``(39,)``: then also the time-optimal speed ``θ̇*`` over the
    next stretch of the path and the actuators' clip state
    (:mod:`pf_gym.rl.theta_preview`).

    ## Rewards

    The negative of the composite score (:mod:`pf_gym.model.score`,
    ``T + 10·∫d⊥dt + 100·failed``), spread over the decisions, plus a progress
    term: per decision of duration ``Δt`` (``decision_period``, shorter at the end)

    ``r = (c·Δθ − Δt − 10·∫_Δt d⊥ dt − 100·failed) / decision_period``

    with ``∫ d⊥ dt`` by the trapezoidal rule over the control periods and
    ``failed = 1`` on the last decision of a diverged or timed-out episode, which
    is also charged the time left to ``max_time`` (a failed episode's completion
    time is the time limit, as in the score). The return is
    ``(c·(θ_end − θ_start) − score)/decision_period``: for completed episodes
    ``θ_end − θ_start`` does not depend on the policy, so maximizing the return
    minimizes the score. ``c`` (``progress_weight``, s per unit θ, default
    ``1/v_max``: what ``Δθ`` takes at top speed) pays for progress at the
    decision where it is made, which a discounted learner needs; ``c = 0``
    gives the bare negative score.

    ## Decision period (action repeat)

    The policy decides every ``decision_period`` (default 0.03 s = 10 control
    periods at ``dt = 3e-3``, a few hundred decisions per episode) and its
    command is held in between; ``f``, ``τ`` and ``θ̈`` are recomputed at every
    control period from the current state.

    ## Starting State

    ``reset(seed, options)`` resets the inner env with the same ``seed`` (so
    ``PoseFollowing-v0`` reset with that seed draws the same disturbances and
    start). ``options`` are the inner env's (``p``, ``v``, ``q``, ``w``, ``theta``,
    ``theta_dot``, ``random_start``); without options, ``random_start`` (constructor)
    is used: ``True`` → :func:`default_random_start` (off the path by ≤ 0.3 m and
    ≤ 0.5 rad, θ anchored in the first 60 %), a dict → those ``random_start``
    settings, ``False`` → on the reference at ``θ0``, at rest (study 1's start).

    ## Episode End

    ``terminated`` when the inner env terminates (``θ ≥ θf − 1e-3``, or divergence);
    ``truncated`` when ``t ≥ max_time`` (s), counted as failure in the score.
    ``step()`` after either raises ``gymnasium.error.ResetNeeded`` (as ``PoseFollowing-v0``).

    ## Info

    The inner env's last ``info`` plus ``theta_command`` (v), ``int_transverse_distance``
    (``∫d⊥dt`` so far, m·s) and, at the episode end, ``completion_time``, ``failed``
    and ``score``.

    ## Arguments

    ``gym.make("pf_gym/ThetaPolicy-v0", reference="sine", dt=3e-3,
    decision_period=0.03, disturbances=None, random_start=True,
    v_range=(0.01, 0.075), k_theta=1.0, kp=3.0, kv=3.0, lambda_switch=True,
    progress_weight=None, max_time=60.0, mass=1.0, inertia=(0.01, 0.01, 0.01))``

    * ``disturbances``: ``None`` → :func:`default_disturbances` (randomized);
      ``()`` for none, or any list of :mod:`pf_gym.model.disturbances` specs.
    * ``kp``, ``kv``, ``k_theta``, ``lambda_switch``: the inner law's gains
      (the paper's 3, 3, 1) and λ switch.
    * ``preview``: append the preview features (above); default ``False`` (the
      29 features of earlier models).
    * ``plant_options``: more ``PoseFollowing-v0`` keywords for the inner env
      (``force_limit``, ``torque_limit``, ``tube_radius``, ``arrival_radius``,
      ``gravity``, ``substeps``, ``theta_tolerance``, ...): a suite task's plant,
      e.g. ``experiments/train_theta_policy.py --task saturated-track``. Leaving
      the tube or arriving off the path ends the episode as a failure (the
      inner env's rules), charged as in the score. Unlike ``PoseFollowing-v0``
      (default 1 m), the inner env judges arrival only when ``plant_options``
      sets ``arrival_radius``: this task's episodes and its trained models are
      those of its first version.

    Unknown keywords raise ``TypeError``; bad values ``ValueError``.

    ## Version History

    * v0: initial version; ``preview`` and ``plant_options`` added later (opt-in,
      their defaults leave the env unchanged; the disturbance estimate now
      subtracts the nominal gravity, which changes nothing for ``g = 0``).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        *,
        reference="sine",
        dt: float = 3e-3,
        decision_period: float = 0.03,
        disturbances=None,
        random_start=True,
        v_range=(0.01, 0.075),
        k_theta: float = 1.0,
        kp=3.0,
        kv=3.0,
        lambda_switch: bool = True,
        progress_weight: float | None = None,
        max_time: float = 60.0,
        mass: float = 1.0,
        inertia=(0.01, 0.01, 0.01),
        preview: bool = False,
        plant_options: dict | None = None,
    ):
        if disturbances is None:
            disturbances = default_disturbances()
        if plant_options is None:
            plant_options = {}
        if not isinstance(plant_options, dict):
            raise ValueError(f"plant_options must be a dict of PoseFollowing-v0 keywords, got {plant_options!r}")
        clash = sorted(set(plant_options) & set(_OWN_KEYWORDS))
        if clash:
            raise ValueError(f"plant_options: give {clash} as ThetaPolicy-v0 keywords, not in plant_options")
        plant_options = {"arrival_radius": None, **plant_options}  # the task as first defined (docstring)
        self.inner = PoseFollowingEnv(
            reference=reference, dt=dt, disturbances=disturbances, max_time=max_time, mass=mass, inertia=inertia, **plant_options
        )
        if not isinstance(preview, (bool, np.bool_)):
            raise ValueError(f"preview must be True or False, got {preview!r}")
        self.preview = bool(preview)
        self.reference = self.inner.reference
        self.dt = self.inner.dt
        self.max_time = self.inner.config.max_time
        self.decision_period = positive_number(decision_period, "decision_period")
        self.k = decision_steps(self.decision_period, self.dt)
        self.v_range = check_v_range(v_range)
        if not isinstance(random_start, (bool, dict)):
            raise ValueError(f"random_start must be True, False or a dict of random_start settings, got {random_start!r}")
        self.random_start = default_random_start(self.reference) if random_start is True else random_start
        if progress_weight is None:
            progress_weight = 1.0 / self.v_range[1]
        try:
            progress_weight = finite_number(progress_weight, "progress_weight")
        except ValueError:
            raise ValueError(f"progress_weight must be a non-negative number, got {progress_weight!r}") from None
        if not progress_weight >= 0:
            raise ValueError(f"progress_weight must be a non-negative number, got {progress_weight!r}")
        self.progress_weight = progress_weight
        if not isinstance(lambda_switch, (bool, np.bool_)):
            raise ValueError(f"lambda_switch must be True or False, got {lambda_switch!r}")
        self.loop = InnerLoop(self.inner, kp=kp, kv=kv, k_theta=k_theta, lambda_switch=lambda_switch)
        self.features = ThetaFeatures(self.loop.plant, self.inner.action_space.high, self.v_range[1], preview=self.preview)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, (self.features.dim,), np.float32)
        self._obs = None
        self._done = False
        self._info: dict = {}
        self._deviation = DeviationIntegral(self.dt)

    def policy_config(self) -> dict:
        """What a controller needs to reproduce this env's decisions (stored with trained models)."""
        return {
            "decision_period": self.decision_period,
            "v_range": list(self.v_range),
            "k_theta": self.loop.k_theta,
            "kp": self.loop.kp.tolist(),
            "kv": self.loop.kv.tolist(),
            "lambda_switch": self.loop.lambda_switch,
            "feature_dim": self.features.dim,
            "preview": self.preview,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is None:
            options = {"random_start": self.random_start} if self.random_start else None
        obs, info = self.inner.reset(seed=seed, options=options)
        self._obs = obs[None]
        self._done = False
        self._deviation.reset(info["transverse_distance"])
        self.features.reset(self._obs)
        info = dict(info, theta_command=float("nan"), int_transverse_distance=0.0)
        self._info = info
        return self.features(self._obs)[0], info

    def step(self, action):
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._done:
            raise gym.error.ResetNeeded("the episode has ended (terminated or truncated): call reset() before step()")
        v = theta_command(action, self.v_range)
        if v.shape != (1,):
            raise ValueError(f"action must have shape (1,), got {np.shape(action)}")
        info = self._info
        t0, th0 = info["t"], info["theta"]
        int0 = self._deviation.value
        terminated = truncated = False
        for _ in range(self.k):
            a = self.loop(self._obs, v)
            self.features.record(self._obs, a)
            obs, _, terminated, truncated, info = self.inner.step(a[0])
            self._obs = obs[None]
            self._deviation.update(info["transverse_distance"])
            if terminated or truncated:
                break
        done = terminated or truncated
        self._done = done
        integral = self._deviation.value
        failed = done and episode_failed(terminated, truncated, info["failure"])
        # a failed episode is charged the time limit as its completion time (pf_gym.model.score)
        t_end = self.max_time if failed else info["t"]
        reward = (
            self.progress_weight * (info["theta"] - th0)
            - (t_end - t0)
            - W_DEVIATION * (integral - int0)
            - FAILURE_PENALTY * failed
        ) / self.decision_period
        info = dict(info, theta_command=float(v[0]), int_transverse_distance=integral)
        if done:
            info.update(episode_score(info["t"], integral, failed, self.max_time))
        self._info = info
        return self.features(self._obs)[0], float(reward), bool(terminated), bool(truncated), info

    def close(self):
        self.inner.close()
