"""``Residual-v0`` and its controller: a zero correction is the base controller, period for period; the correction
stays within its bound; training is reproducible from its seed; the loaded controller applies base + policy
correction and reproduces the env's episode; training episodes come from the task's training seeds only."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from _experiments import load_script

import baselines
import pf_gym  # noqa: F401  (registers the env ids)
from pf_gym.bench.suite.theta import theta_env_kwargs
from pf_gym.model.dynamics import THETA
from pf_gym.rl.residual import OBS_DIM, ResidualBatch, ResidualEnv

ENV_ID = "pf_gym/Residual-v0"


def _task_kwargs(max_time: float = 1.0) -> dict:
    kw = theta_env_kwargs("model-mismatch")  # the hidden ±30 % mass and inertia, the track, the tube
    kw["max_time"] = max_time
    return kw


def _plain_env(kw):
    """``PoseFollowing-v0`` with the same plant and disturbances as ``Residual-v0(**kw)``."""
    pkw = {k: v for k, v in kw.items() if k in ("reference", "dt", "max_time", "disturbances", "mass", "inertia")}
    return gym.make("pf_gym/PoseFollowing-v0", **pkw, **kw.get("plant_options", {})).unwrapped


@pytest.mark.parametrize("decision_period", [0.002, 0.02])
def test_zero_correction_is_the_base_controller_bit_for_bit(decision_period):
    kw = _task_kwargs(max_time=1.5)
    env = ResidualEnv(**kw, decision_period=decision_period)
    plain = _plain_env(kw)
    ctrl = baselines.make("pose-following", plain)
    obs, info = env.reset(seed=1_000_003)
    o, _ = plain.reset(seed=1_000_003)
    assert info["episode_seed"] == 1_000_003 and np.array_equal(o, env.pose_observation)
    periods = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(6))
        for _ in range(env.k):
            a, _ = ctrl.predict(o)
            o, _, pt, ptr, _ = plain.step(a)
            periods += 1
            if pt or ptr:
                break
        assert np.array_equal(o, env.pose_observation), periods
        high = plain.action_space.high  # no delay, box limits only: the plant applied the clipped action
        assert np.array_equal(info["applied_action"], np.clip(a, -high, high))
        if term or trunc:
            break
    assert (term, trunc) == (pt, ptr) and periods == round(1.5 / 0.002)


def test_bad_keywords_are_named():
    with pytest.raises(TypeError, match="force_bnd"):
        ResidualEnv(force_bnd=1.0)
    with pytest.raises(ValueError, match="force_bound"):
        ResidualEnv(force_bound=-1.0)
    with pytest.raises(ValueError, match="torque_bound"):
        ResidualEnv(torque_bound=50.0)  # above the 10 N·m actuator limit
    with pytest.raises(ValueError, match="episode_seeds"):
        ResidualEnv(episode_seeds=(0, 10))
    with pytest.raises(ValueError, match="base"):
        ResidualEnv(base="no-such-controller")
    env = ResidualEnv(max_time=0.1)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(6))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(6, np.nan))


def test_env_checker_passes():
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make(ENV_ID, **_task_kwargs(0.2)).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("theta_ddot_bound", [0.0, 0.5])
def test_correction_respects_its_bound_and_is_applied_in_the_path_frame(theta_ddot_bound):
    """With one control period per decision, applied − base (an independent base controller) is the correction."""
    F, Tq = 1.5, 0.02
    kw = _task_kwargs(0.3)
    env = ResidualEnv(**kw, decision_period=0.002, force_bound=F, torque_bound=Tq, theta_ddot_bound=theta_ddot_bound)
    dim = env.action_space.shape[0]
    assert dim == (7 if theta_ddot_bound else 6)
    plant = env.core.plant
    ctrl = baselines.make("pose-following", _plain_env(kw))
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    for step in range(60):
        a = rng.uniform(-3, 3, dim) if step % 2 else rng.uniform(-1, 1, dim)  # also far outside [-1, 1]
        o = env.pose_observation
        base, _ = ctrl.predict(o)
        _, _, term, trunc, info = env.step(a)
        delta = info["applied_action"] - base  # the 100 N / 10 N·m limits never clip here
        assert np.linalg.norm(delta[:3]) <= F * (1 + 1e-12)
        assert np.all(np.abs(delta[3:6]) <= Tq * (1 + 1e-12))
        assert abs(delta[6]) <= theta_ddot_bound * (1 + 1e-12)
        # the force part is the clipped action, scaled to the ball of radius F, along the path frame at θ
        ac = np.clip(a, -1, 1)
        R = plant.reference.frame(np.clip(o[THETA], plant.reference.theta0, plant.reference.thetaf))
        expect = R @ (F * ac[:3] / max(1.0, np.linalg.norm(ac[:3])))
        np.testing.assert_allclose(delta[:3], expect, atol=1e-5 * F)  # the env's frame is the table's interpolant
        np.testing.assert_allclose(delta[3:6], Tq * ac[3:6], atol=1e-12)
        if term or trunc:
            break


def test_batch_equals_single_envs_and_draws_training_seeds_only():
    kw = dict(_task_kwargs(0.4), episode_seeds={"first": 0, "count": 1000})
    n = 3
    core = ResidualBatch(n, **kw)
    singles = [ResidualEnv(**kw) for _ in range(n)]
    f = core.reset_rows(np.arange(n), [7 + i for i in range(n)])
    assert np.array_equal(f, np.stack([e.reset(seed=7 + i)[0] for i, e in enumerate(singles)]))
    assert f.shape == (n, OBS_DIM)
    seen = set(int(s) for s in core.episode_seed)
    rng = np.random.default_rng(1)
    for _ in range(45):
        a = rng.uniform(-1, 1, (n, 6))
        f, rew, term, trunc, ends = core.step(a)
        for i, e in enumerate(singles):
            o, r, t, u, inf = e.step(a[i])
            assert np.array_equal(f[i], o) and rew[i] == r and (term[i], trunc[i]) == (t, u)
            if t or u:
                assert ends[i]["score"] == inf["score"] and ends[i]["episode_seed"] == inf["episode_seed"]
                assert np.array_equal(core.reset_rows([i], [None])[0], e.reset()[0])
                seen.add(int(core.episode_seed[i]))
    assert len(seen) > n and all(0 <= s < 1000 for s in seen)  # the task's training seeds 0..999, never a test seed


# ----------------------------------------------------------------------------- training and the controller


TINY = ["--timesteps", "128", "--n-envs", "2", "--eval-freq", "100000", "--eval-episodes", "1", "--no-progress"]
TINY_ENV = ["--env-kwargs", "max_time=0.5"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    tmp = tmp_path_factory.mktemp("runs")
    hyper = tmp / "hp.yml"
    hyper.write_text(
        "pf_gym/Residual-v0:\n  n_timesteps: 128\n  n_envs: 2\n  n_steps: 64\n  batch_size: 64\n  n_epochs: 2\n"
        "  policy_kwargs: {net_arch: [16, 16]}\n  env_kwargs: {decision_period: 0.02}\n"
    )
    train = load_script("train_residual")
    argv = TINY + TINY_ENV + ["--hyperparams", str(hyper), "--run-dir", str(tmp)]
    outs = [train.main(argv + ["--name", f"r{k}", "--seed", "3"]) for k in range(2)]
    other = train.main(argv + ["--name", "s4", "--seed", "4"])
    return outs, other


@pytest.mark.slow  # three tiny training runs (the module's fixture)
def test_training_twice_with_one_seed_gives_the_same_weights(trained):
    import torch

    from pf_gym.rl import load_model

    outs, other = trained
    params = [load_model(os.path.join(o, "model.zip"))[0].policy.state_dict() for o in outs + [other]]
    assert params[0].keys() == params[1].keys()
    assert all(torch.equal(params[0][k], params[1][k]) for k in params[0])
    assert not all(torch.equal(params[0][k], params[2][k]) for k in params[0])  # the seed matters
    meta = load_model(os.path.join(outs[0], "model.zip"))[1]
    assert meta["kind"] == "residual" and meta["policy_config"]["base"] == {"spec": "pose-following", "params": {}}
    assert meta["env_kwargs"]["episode_seeds"] == {"first": 0, "count": 1000}


@pytest.mark.slow  # three tiny training runs (the module's fixture)
def test_provenance_records_machine_seeds_and_selection(trained):
    import json

    from pf_gym.rl.models import file_sha256

    out = trained[0][0]
    cfg = json.loads(open(os.path.join(out, "config.json")).read())
    assert cfg["machine"]["cpu"] and "llvm_cpu" in cfg["machine"] and cfg["versions"]["torch"]
    assert cfg["selection_on"] == "training seeds only" and cfg["seeds"]["train_seeds"] == [0, 999]
    lo, hi = cfg["selection"]["seeds"]
    assert 0 <= lo <= hi <= 999
    assert cfg["files"]["best_model.zip"]["sha256"] == file_sha256(os.path.join(out, "best_model.zip"))


@pytest.mark.slow  # three tiny training runs (the module's fixture)
def test_controller_action_is_base_plus_policy_correction_and_reproduces_the_env(trained):
    from pf_gym import rl

    path = os.path.join(trained[0][0], "model.zip")
    model, meta = rl.load_model(path)
    kw = {k: v for k, v in meta["env_kwargs"].items() if k != "episode_seeds"}
    env = ResidualEnv(**kw)
    plain = _plain_env(kw)
    ctrl = rl.load_controller("residual", path, plain)
    assert ctrl.provenance["sha256"] == rl.models.file_sha256(path)
    base = baselines.make("pose-following", plain)
    fobs, _ = env.reset(seed=1_000_001)
    o, _ = plain.reset(seed=1_000_001)
    ctrl.reset()
    plant = env.core.plant
    F, Tq = meta["policy_config"]["force_bound"], meta["policy_config"]["torque_bound"]
    for d in range(15):
        a_env, _ = model.predict(fobs, deterministic=True)
        fobs, _, term, trunc, info = env.step(a_env)
        ac = np.clip(np.asarray(a_env, dtype=np.float64), -1, 1)
        for j in range(env.k):
            u, state = ctrl.predict(o)
            ub, _ = base.predict(o)
            if j == 0:  # the decision: the correction of the policy's action, in the path frame at θ
                R = plant.reference.frame(o[THETA])
                df = R @ (F * ac[:3] / max(1.0, np.linalg.norm(ac[:3])))
                np.testing.assert_allclose(u[:3] - ub[:3], df, atol=1e-5 * F)
                np.testing.assert_allclose(u[3:6] - ub[3:6], Tq * ac[3:6], atol=1e-12)
                held = ctrl._corr[0].copy()  # the correction the controller holds until the next decision
            np.testing.assert_array_equal(u, ub + held)  # held over the decision, added to the base
            assert state[0] == 1 + j + d * env.k  # control periods since the episode start
            o, _, pt, ptr, _ = plain.step(u)
            if pt or ptr:
                break
        np.testing.assert_array_equal(env.pose_observation, o)
        assert (term, trunc) == (pt, ptr)
        if term or trunc:
            break


@pytest.mark.slow  # three tiny training runs (the module's fixture)
def test_load_controller_errors(trained):
    from pf_gym import rl

    path = os.path.join(trained[0][0], "model.zip")
    plain = _plain_env(_task_kwargs())
    with pytest.raises(ValueError, match="residual"):
        rl.load_controller("learned-theta", path, plain)
    with pytest.raises(ValueError, match="path"):
        rl.load_controller("residual", None, plain)
    with pytest.raises(FileNotFoundError):
        rl.load_controller("residual", path + ".missing", plain)
    seen = []

    def resolve(spec, env, **params):  # a harness resolver builds the recorded base
        seen.append((spec, params))
        return baselines.make(spec, env, **params)

    rl.load_controller("residual", path, plain, resolve=resolve)
    assert seen == [("pose-following", {})]
