"""The default ``PoseFollowing-v0`` judges arrival: racing θ to θf is a failure, an honest arrival is not."""

import gymnasium as gym
import numpy as np
import pytest

import pf_gym  # noqa: F401  (registers the env)
from pf_gym.bench.run.runner import run_scenario
from pf_gym.bench.run.scenario import load_scenario
from pf_gym.envs.config import DEFAULT_ARRIVAL_RADIUS


def _race(env, force):
    """Drive θ̈ at its limit (and the body with ``force``) until the episode ends; the last step's outputs."""
    env.reset(seed=0)
    a = np.zeros(7)
    a[:3] = force
    a[6] = env.action_space.high[6]
    while True:
        obs, reward, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return terminated, truncated, info


@pytest.mark.parametrize("force", [0.0, 20.0])
def test_racing_theta_fails_by_default(force):
    # force 0: the body stays at its start, and the default path is closed (p_d(θf) = p_d(θ0), 0.07 m apart here),
    # so only the closest-point condition catches it; force 20 N: the body is pushed metres off, as the PPO did
    env = gym.make("pf_gym/PoseFollowing-v0")
    assert env.unwrapped.config.arrival_radius == DEFAULT_ARRIVAL_RADIUS
    terminated, truncated, info = _race(env, force)
    assert terminated and not truncated
    assert info["failure"] == "finished off the path", info
    # the check is the arrival radius: turned off, the same race "arrives"
    off = gym.make("pf_gym/PoseFollowing-v0", arrival_radius=None)
    terminated, _, info = _race(off, force)
    assert terminated and info["failure"] == ""


def test_paper_starts_far_off_a_closed_path_arrive():
    # study 2: a closed path, starts 1.7-2.7 m off it; start a's closest point first swings backwards across the
    # seam (the lap count of θ* must be re-taken from θ), and every episode arrives within 1e-3 m
    sc = load_scenario("stability")
    sc = sc.replace(variants=[sc.variant("fast")])
    res = run_scenario(sc, progress=False)
    rows = res.rows
    assert [r["start"] for r in rows] == ["a", "b", "c", "d"]
    for r in rows:
        assert r["status"] == "completed" and r["failure"] == "" and r["arrived"], r
        assert r["final_cartesian_error"] < 1e-3 < DEFAULT_ARRIVAL_RADIUS


def test_time_aware_observation_works_on_the_stock_env():
    env = gym.make("pf_gym/PoseFollowing-v0", max_time=0.005)
    assert env.spec.max_episode_steps == 5
    wrapped = gym.wrappers.TimeAwareObservation(env)
    obs, _ = wrapped.reset(seed=0)
    assert obs.shape == (32,)
    steps = 0
    truncated = False
    while not truncated:
        obs, _, terminated, truncated, _ = wrapped.step(np.zeros(7))
        steps += 1
        assert not terminated
    assert steps == 5 and obs[-1] == 5  # the wrapper's time feature counts the env's own horizon


def test_a_scenario_file_turns_the_check_off_with_false(tmp_path):
    from pf_gym.bench.run.scenario import from_dict

    assert gym.make("pf_gym/PoseFollowing-v0", arrival_radius=False).unwrapped.config.arrival_radius is None
    data = {"name": "off", "env": {"reference": "line", "arrival_radius": False}, "starts": [{"name": "s", "theta": 0.0}]}
    data["variants"] = [{"name": "pf", "controller": "pose-following"}]
    sc = from_dict(data)
    assert sc.make_env(sc.variants[0]).unwrapped.config.arrival_radius is None
    with pytest.raises(ValueError, match="arrival_radius"):
        gym.make("pf_gym/PoseFollowing-v0", arrival_radius=True)
