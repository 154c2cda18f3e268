"""Training is reproducible from its seed; the task comparison's JSON has the documented schema and its paired
differences are the per-seed differences of the scores (checked against scipy's t quantile); the full-action
reward cannot be gamed by racing θ."""

from __future__ import annotations

import json
import os

import gymnasium as gym
import numpy as np
import pytest
from _experiments import load_script

import baselines
from baselines.profiles import PRESETS
from pf_gym.model.dynamics import THETA, THETA_DOT
from pf_gym.rl.full_action import LEFT_TUBE, TubeReward


@pytest.mark.slow  # two tiny PPO trainings
def test_training_twice_with_one_seed_gives_the_same_model(tmp_path):
    pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    from pf_gym.rl import load_model

    train = load_script("train_theta_policy")
    argv = ["--timesteps", "1024", "--n-envs", "4", "--eval-freq", "100000", "--eval-episodes", "1", "--no-progress"]
    outs = [train.main(argv + ["--run-dir", str(tmp_path), "--name", f"r{k}", "--seed", "3"]) for k in range(2)]
    other = train.main(argv + ["--run-dir", str(tmp_path), "--name", "s4", "--seed", "4"])
    params = [load_model(os.path.join(o, "model.zip"))[0].policy.state_dict() for o in outs + [other]]
    assert params[0].keys() == params[1].keys()
    assert all(torch.equal(params[0][k], params[1][k]) for k in params[0])
    assert not all(torch.equal(params[0][k], params[2][k]) for k in params[0])  # the seed matters
    meta = load_model(os.path.join(outs[0], "model.zip"))[1]
    assert meta["policy_config"]["preview"] is True and meta["env_kwargs"]["reference"] == "track"


@pytest.mark.slow  # sweeps and runs of saturated-track
def test_eval_json_schema_and_paired_differences(tmp_path):
    pytest.importorskip("stable_baselines3")
    stats = pytest.importorskip("scipy.stats")
    from pf_gym import rl

    ev = load_script("eval_theta_policy")
    out = tmp_path / "cmp.json"
    ev.main(["--task", "saturated-track", "--episodes", "3", "--train-episodes", "1", "--sweep-points", "3", "--json", str(out)])
    res = json.loads(out.read_text())
    assert set(res) == {"controllers", "paired_vs_learned"}
    names = {"learned-theta", "best-constant", "curvature-aware", "time-optimal-bound"} | set(PRESETS)
    assert set(res["controllers"]) == names and set(res["paired_vs_learned"]) == names - {"learned-theta"}
    for c in res["controllers"].values():
        assert {"mean", "ci95_low", "ci95_high"} <= set(c["score"]) and c["episodes"] == 3
    details = json.loads((tmp_path / "cmp.details.json").read_text())
    assert details["model"] == rl.shipped_model_path("saturated-track")
    for sweep in (
        details["sweeps"]["best-constant"],
        details["sweeps"]["curvature-aware"],
    ):  # the coarse sweep, then the one fine value unless it is a coarse one
        assert 3 <= len(sweep["values"]) <= 3 + 1 and sweep["best"] in sweep["values"]
    learned = np.asarray(details["scores"]["learned-theta"])
    for name, p in res["paired_vs_learned"].items():
        d = np.asarray(details["scores"][name]) - learned
        half = stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)
        assert set(p) == {"mean", "ci95_low", "ci95_high"}
        assert p["mean"] == pytest.approx(d.mean(), abs=1e-9)
        assert p["ci95_low"] == pytest.approx(d.mean() - half, rel=1e-4, abs=1e-9)
        assert p["ci95_high"] == pytest.approx(d.mean() + half, rel=1e-4, abs=1e-9)
        assert res["controllers"][name]["score"]["mean"] == pytest.approx(np.mean(details["scores"][name]))
    # the time-optimal bound has no deviation: no controller scores below it on any seed
    bound = np.asarray(details["scores"]["time-optimal-bound"])
    assert np.all(bound <= learned) and np.all(bound < np.asarray(details["scores"]["curvature-aware"]))


PAPER_SINE = dict(
    reference="sine",
    dt=3e-3,
    max_time=40.0,
    tube_radius=1.0,
    arrival_radius=0.1,
    disturbances=[
        {"type": "pulse", "force": [2.83, 2.83, 0.0], "force_frame": "path", "torque": [0, 0, 0.01], "theta_window": [0.38, 0.43]}
    ],
)


def _rollout(env, policy, seed=0):
    obs, info = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        total += r
        if term or trunc:
            return total, info


@pytest.mark.parametrize("rate", ["max", "v_ref"])
def test_rushing_theta_off_the_path_earns_less_than_the_pose_following_law(rate):
    base = gym.make("pf_gym/PoseFollowing-v0", **PAPER_SINE)
    env = TubeReward(base, 1.0)
    pf = baselines.make("pose-following", base, profile="progressive")
    law_return, law_info = _rollout(env, lambda o: pf.predict(o)[0])
    assert law_info["reward_failure"] == "" and law_return > 0

    hi = base.unwrapped.action_space.high

    def rush(o):  # no force or torque: the body stays where it is while θ runs away
        a = np.zeros(7)
        a[6] = hi[6] if rate == "max" else -(o[THETA_DOT] - 0.075)  # θ̈ (U_θ): flat out, or θ̇ → 0.075
        return a

    rush_return, rush_info = _rollout(env, rush)
    assert rush_info["reward_failure"] == LEFT_TUBE and rush_info["theta"] > 0.1
    assert rush_return < 0 < law_return
    # without the failure charge the rush would keep the progress it claimed: the charge is what bounds it
    env.failure_penalty = 0.0
    free_return, _ = _rollout(env, rush)
    assert free_return > rush_return + 0.9 * TubeReward(base, 1.0).failure_penalty
    base.close()


def test_tube_reward_pays_progress_once_and_only_inside_the_tube():
    base = gym.make("pf_gym/PoseFollowing-v0", **PAPER_SINE)
    env = TubeReward(base, 1.0, weights={"position": 0.0, "attitude": 0.0, "effort": 0.0})
    obs, _ = env.reset(seed=0)
    pf = baselines.make("pose-following", base, profile="fast")
    rewards, thetas = [], [obs[THETA]]
    for k in range(400):  # forward, then θ driven back and forward again: no second payment for the same ground
        a = pf.predict(obs)[0]
        if 150 <= k < 250:
            a[6] = -0.5 if k < 200 else 0.5
        obs, r, term, trunc, info = env.step(a)
        rewards.append(r)
        thetas.append(obs[THETA])
        assert not (term or trunc)
    th = np.asarray(thetas)
    new_ground = np.maximum.accumulate(th)
    expected = np.minimum(1.0, np.diff(new_ground) / (0.075 * base.unwrapped.dt))
    np.testing.assert_allclose(rewards, expected, atol=1e-12)
    assert th[250] < new_ground[250]  # it did go back
    base.close()
