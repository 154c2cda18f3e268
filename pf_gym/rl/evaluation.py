"""Scoring learned and hand-designed controllers episode by episode (the composite score)."""

from __future__ import annotations

import math

from pf_gym.model.score import DeviationIntegral, episode_failed, episode_score
from pf_gym.rl.models import THETA_ENV_ID
from pf_gym.stats import summarize


def run_episode(env, controller, seed=None, options=None) -> dict:
    """One ``PoseFollowing-v0`` episode under ``controller``: the composite score and its parts.

    ``int_transverse_distance`` is the trapezoidal ``∫ d⊥ dt`` over the control
    periods; ``failed`` is a divergence or not reaching ``θf`` before the time
    limit, and then ``completion_time`` is the time limit (:func:`pf_gym.model.score.episode_score`).
    """
    obs, info = env.reset(seed=seed, options=options)
    controller.reset()
    deviation = DeviationIntegral(env.unwrapped.dt)
    deviation.reset(info["transverse_distance"])
    while True:
        action, _ = controller.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        deviation.update(info["transverse_distance"])
        if terminated or truncated:
            break
    failed = episode_failed(terminated, truncated, info["failure"])
    return episode_score(info["t"], deviation.value, failed, env.unwrapped.rules.max_time)


def mean_ci(values) -> tuple:
    """``(mean, half-width)`` of the 95 % Student-t confidence interval of the mean (:func:`pf_gym.stats.summarize`)."""
    s = summarize(values)
    if s["mean"] is None:
        return math.nan, math.nan
    if s["ci95_high"] is None:
        return s["mean"], math.nan
    return s["mean"], s["ci95_high"] - s["mean"]


def evaluate_theta_model(model, env_kwargs: dict, seeds, options=None) -> dict:
    """Score a θ-policy on ``ThetaPolicy-v0(**env_kwargs)`` episodes with the given reset ``seeds``."""
    import gymnasium as gym

    env = gym.make(THETA_ENV_ID, **env_kwargs)
    scores = []
    for s in seeds:
        obs, _ = env.reset(seed=int(s), options=options)
        while True:
            a, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(a)
            if terminated or truncated:
                break
        scores.append(info["score"])
    env.close()
    mean, half = mean_ci(scores)
    return {"mean_score": mean, "ci95": half, "scores": [float(s) for s in scores]}


# training helpers, re-exported for the scripts in experiments/
