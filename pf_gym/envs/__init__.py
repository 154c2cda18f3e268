"""Environments: the pose-following task, single and natively vectorized.

* :class:`PoseFollowingEnv` -- ``pf_gym/PoseFollowing-v0``;
* :class:`PoseFollowingVectorEnv` -- its native vector env
  (``gym.make_vec(..., vectorization_mode="vector_entry_point")``);
* :func:`plant_of` -- the typed plant (:class:`~pf_gym.model.plant.Plant`) of an
  env, through wrappers and vector envs alike: what controllers read.

The θ-policy env ``pf_gym/ThetaPolicy-v0`` is a learning-layer env: :mod:`pf_gym.rl.theta_policy`.
"""

from __future__ import annotations

from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.envs.vector import PoseFollowingVectorEnv
from pf_gym.model.plant import Plant

__all__ = ["PoseFollowingEnv", "PoseFollowingVectorEnv", "plant_of"]


def plant_of(env) -> Plant:
    """The :class:`~pf_gym.model.plant.Plant` of a ``PoseFollowing-v0`` env, wrapper or vector env.

    Accepts the plant itself, a (wrapped) ``PoseFollowingEnv``, the native
    vector env, a ``SyncVectorEnv`` of them (its first sub-env) or an
    ``AsyncVectorEnv`` (asked for its first sub-env's ``plant``). Any other
    object is a ``ValueError``.
    """
    if isinstance(env, Plant):
        return env
    for candidate in (env, getattr(env, "unwrapped", None)):
        plant = getattr(candidate, "plant", None) if candidate is not None else None
        if isinstance(plant, Plant):
            return plant
    subs = getattr(env, "envs", None)
    if subs:
        return plant_of(subs[0])
    if callable(getattr(env, "get_attr", None)):  # e.g. AsyncVectorEnv: ask the first sub-env
        try:
            plant = env.get_attr("plant")[0]
        except Exception:
            plant = None
        if isinstance(plant, Plant):
            return plant
    raise ValueError(f"env must be a pf_gym PoseFollowing env (or a wrapper or vector env of them), got {env!r}")
