"""Environments: the pose-following task, single and natively vectorized.

* :class:`PoseFollowingEnv` -- ``pf_gym/PoseFollowing-v0``;
* :class:`PoseFollowingVectorEnv` -- its native vector env
  (``gym.make_vec(..., vectorization_mode="vector_entry_point")``);
* :func:`plant_of` -- the typed plant (:class:`~pf_gym.model.plant.Plant`) of an
  env, through wrappers and vector envs alike: what controllers read;
* :func:`rules_of` -- what an episode of it asks (:class:`~pf_gym.envs.rules.EpisodeRules`):
  time limit, tolerances, arrival and tube radii, divergence bounds, reward weights.

The θ-policy env ``pf_gym/ThetaPolicy-v0`` is a learning-layer env: :mod:`pf_gym.rl.theta_policy`.
"""

from __future__ import annotations

from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.envs.rules import EpisodeRules
from pf_gym.envs.vector import PoseFollowingVectorEnv
from pf_gym.model.plant import Plant

__all__ = ["EpisodeRules", "PoseFollowingEnv", "PoseFollowingVectorEnv", "plant_of", "rules_of"]


def plant_of(env) -> Plant:
    """The :class:`~pf_gym.model.plant.Plant` of a ``PoseFollowing-v0`` env, wrapper or vector env.

    Accepts the plant itself, a (wrapped) ``PoseFollowingEnv``, the native
    vector env, a ``SyncVectorEnv`` of them (its first sub-env) or an
    ``AsyncVectorEnv`` (asked for its first sub-env's ``plant``). Any other
    object is a ``ValueError``.
    """
    return _published(env, "plant", Plant)


def rules_of(env) -> EpisodeRules:
    """The :class:`~pf_gym.envs.rules.EpisodeRules` of a ``PoseFollowing-v0`` env, wrapper or vector env.

    Accepts what :func:`plant_of` accepts (the rules themselves instead of the plant).
    """
    return _published(env, "rules", EpisodeRules)


def _published(env, name: str, cls):
    if isinstance(env, cls):
        return env
    for candidate in (env, getattr(env, "unwrapped", None)):
        value = getattr(candidate, name, None) if candidate is not None else None
        if isinstance(value, cls):
            return value
    subs = getattr(env, "envs", None)
    if subs:
        return _published(subs[0], name, cls)
    if callable(getattr(env, "get_attr", None)):  # e.g. AsyncVectorEnv: ask the first sub-env
        try:
            value = env.get_attr(name)[0]
        except Exception:
            value = None
        if isinstance(value, cls):
            return value
    raise ValueError(f"env must be a pf_gym PoseFollowing env (or a wrapper or vector env of them), got {env!r}")
