"""A controller written outside pf_gym, compared with the paper's through ``pf-gym bench``.

This file is the worked example of the README section "Compare your own
controller": a hand-written position / attitude PD in plain numpy, one
observation per call, that reads the nominal model from the env's plant
(``pf_gym.envs.plant_of``) and nothing else. Run it beside the built-ins::

    pf-gym bench --scenario tracking-vs-following \
        --controllers progressive,decoupled-pd,stiff=experiments/stiff_pd.py:StiffPD --param stiff.kp=9

The law, with ``p_d, p_d′, p_d″, q_d, ω_d`` the reference table at θ (world
frame, per unit θ), ``e_p = p − p_d``, ``e_v = ṗ − θ̇ p_d′``, the rotation
vector ``e_R`` of ``q ∘ q_d*`` (shortest way) and ``e_ω = ω_w − θ̇ ω_d``::

    θ̈ = −kθ (θ̇ − speed)                                 (constant-speed progress)
    f = m (θ̈ p_d′ + θ̇² p_d″ − kp e_p − kv e_v)            (world frame)
    τ = J Rᵀ (−kp e_R − kv e_ω) + ω × J ω                (body frame; no attitude feedforward)

With an env made with ``timing_law=T`` (pose-tracking scenarios) θ is driven
by the clock, θ̇ = 1/T and θ̈ is ignored.
"""

from __future__ import annotations

import numpy as np

from pf_gym.algebra import quat
from pf_gym.envs import plant_of
from pf_gym.model.dynamics import THETA, THETA_DOT, P, Q, V, W
from pf_gym.model.references.table import DDP, DP
from pf_gym.model.references.table import P as PD
from pf_gym.model.references.table import Q as QD
from pf_gym.model.references.table import W as WD


class StiffPD:
    """Position / attitude PD on the path, one observation per call (module docstring)."""

    #: ``predict`` takes one observation (31,) at a time; the harness gives each episode its own instance
    batched = False
    #: what ``pf-gym tune`` may search
    tunable = {"kp": (0.5, 100.0, "log"), "kv": (0.5, 100.0, "log"), "speed": (0.01, 0.1, "linear")}

    def __init__(self, env, kp: float = 6.0, kv: float = 5.0, speed: float = 0.075, k_theta: float = 1.0):
        for name, value in (("kp", kp), ("kv", kv), ("speed", speed), ("k_theta", k_theta)):
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        self.plant = plant_of(env)
        self.kp, self.kv, self.speed, self.k_theta = float(kp), float(kv), float(speed), float(k_theta)

    def reset(self) -> None:
        """Memoryless: nothing to forget between episodes."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        x = np.asarray(observation, dtype=np.float64)
        if x.ndim != 1:
            raise ValueError(f"StiffPD takes one observation at a time, got shape {x.shape}")
        plant = self.plant
        p, v, q, w_body, th, thd = x[P], x[V], x[Q], x[W], x[THETA], x[THETA_DOT]
        r = plant.table.evaluate(th)
        thdd = 0.0 if plant.timing_law is not None else -self.k_theta * (thd - self.speed)
        e_p = p - r[PD : PD + 3]
        e_v = v - thd * r[DP : DP + 3]
        f = plant.mass * (thdd * r[DP : DP + 3] + thd**2 * r[DDP : DDP + 3] - self.kp * e_p - self.kv * e_v)
        e_r = quat.to_rotvec(quat.mul(q, quat.conj(r[QD : QD + 4])))
        e_w = quat.rotate(q, w_body) - thd * r[WD : WD + 3]
        alpha = -self.kp * e_r - self.kv * e_w
        tau = plant.inertia @ quat.rotate(quat.conj(q), alpha) + np.cross(w_body, plant.inertia @ w_body)
        return np.concatenate([f, tau, [thdd]]), state
