"""The plant and the episode's rules are two values, each keyword stored in one of them only (dm_control's
Physics / Task split); both are found through wrappers and vector envs; the moved plant attributes still read,
with a warning."""

from __future__ import annotations

import dataclasses
import inspect
import pickle

import gymnasium as gym
import numpy as np
import pytest

from pf_gym.envs import EpisodeRules, PoseFollowingVectorEnv, plant_of, rules_of
from pf_gym.envs.config import TaskConfig
from pf_gym.model.plant import Plant
from pf_gym.model.time_optimal import time_optimal

PLANT_KEYWORDS = {
    "mass",
    "inertia",
    "dt",
    "substeps",
    "timing_law",
    "gravity",
    "action_delay",
    "force_norm_limit",
    "torque_norm_limit",
}
RULE_KEYWORDS = {
    "pace",
    "max_time",
    "theta_tolerance",
    "arrival_radius",
    "tube_radius",
    "max_position_error",
    "max_speed",
    "max_angular_speed",
}


def _fields(cls) -> set:
    return {f.name for f in dataclasses.fields(cls) if not f.name.startswith("_")}


def test_every_plant_or_episode_keyword_is_stored_in_exactly_one_of_the_two_values():
    plant, rules = _fields(Plant), _fields(EpisodeRules)
    assert not plant & rules
    assert PLANT_KEYWORDS <= plant and RULE_KEYWORDS | {"reward_weights"} == rules
    # every keyword of the env is the plant's, the rules', or one of the inputs they are built from
    built_from = {"reference", "disturbances", "table_nodes", "force_limit", "torque_limit", "theta_ddot_limit", "reward_weights"}
    assert set(TaskConfig.keywords()) == PLANT_KEYWORDS | RULE_KEYWORDS | built_from


def test_the_rules_hold_the_keywords_given_and_are_found_through_wrappers_and_vector_envs():
    kw = dict(max_time=7.5, theta_tolerance=0.02, tube_radius=0.3, arrival_radius=0.2, reward_weights={"effort": 0.5}, pace=0.05)
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("pf_gym/PoseFollowing-v0", **kw))
    vec = PoseFollowingVectorEnv(3, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("pf_gym/PoseFollowing-v0", **kw)] * 2)
    for e in (env, vec, sync):
        r = rules_of(e)
        assert (r.max_time, r.theta_tolerance, r.tube_radius, r.arrival_radius, r.pace) == (7.5, 0.02, 0.3, 0.2, 0.05)
        assert r.reward_weights["effort"] == 0.5 and r.reward_weights["progress"] == 1.0  # the others keep their defaults
        assert r.theta_end(plant_of(e).reference) == pytest.approx(plant_of(e).reference.thetaf - 0.02)
    with pytest.raises(TypeError):
        rules_of(env).reward_weights["effort"] = 1.0  # read-only
    with pytest.raises(ValueError, match="PoseFollowing env"):
        rules_of(object())
    again = pickle.loads(pickle.dumps(rules_of(env)))
    assert again.reward_weights == rules_of(env).reward_weights and again.tube_radius == 0.3
    # the env's episode horizon is judged by these rules: max_time / dt periods
    assert env.spec.max_episode_steps == int(np.ceil(7.5 / plant_of(env).dt))


def test_an_episode_ends_where_the_rules_say_theta_is_at_its_end():
    env = gym.make("pf_gym/PoseFollowing-v0", reference="sine", theta_tolerance=0.3, timing_law=2.0, max_time=5.0)
    env.reset(seed=0)
    end = rules_of(env).theta_end(plant_of(env).reference)
    theta = []
    while True:
        obs, _, term, trunc, info = env.step(np.zeros(7, dtype=np.float32))
        theta.append(float(obs[13]))
        if term or trunc:
            break
    assert term and theta[-1] >= end and all(t < end for t in theta[:-1])


def test_the_moved_plant_attributes_read_from_the_rules_with_a_warning():
    env = gym.make("pf_gym/PoseFollowing-v0", max_time=9.0, tube_radius=0.4)
    plant = plant_of(env)
    for name, value in (("max_time", 9.0), ("tube_radius", 0.4), ("theta_tolerance", 1e-3), ("arrival_radius", 1.0)):
        with pytest.warns(DeprecationWarning, match=f"rules_of\\(env\\).{name}"):
            assert getattr(plant, name) == value
    assert "max_time" not in repr(plant)


def test_the_defaults_agree_where_a_lower_layer_needs_one():
    """The env's default rules, the keywords' defaults and the time-optimal bound's default end are one value."""
    keyword = {p.name: p.default for p in TaskConfig.parameters()}
    rules = EpisodeRules()
    for name in RULE_KEYWORDS:
        assert getattr(rules, name) == keyword[name], name
    assert inspect.signature(time_optimal).parameters["theta_tolerance"].default == rules.theta_tolerance
