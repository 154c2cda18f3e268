"""θ-policies on suite tasks: the preview features against independent computations, the gravity-aware
disturbance estimate, the curvature-aware hand law, the batched env with preview, the YAML's task keywords."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pf_gym.bench.suite.theta import TimeOptimalFraction, paired_summary, task_plant, theta_env_kwargs
from pf_gym.model.time_optimal import time_optimal
from pf_gym.rl import theta_features as TF
from pf_gym.rl import theta_preview as TP
from pf_gym.rl.theta_policy import ThetaPolicyEnv
from pf_gym.rl.vec_env import ThetaPolicyBatch

HERE = os.path.dirname(os.path.abspath(__file__))
SAT = dict(theta_env_kwargs("saturated-track"), preview=True, v_range=(0.01, 0.15), decision_period=0.1)


@pytest.fixture(scope="module")
def sat_env():
    env = ThetaPolicyEnv(**SAT)
    yield env
    env.close()


def test_yaml_entry_is_the_saturated_track_task():
    yaml = pytest.importorskip("yaml")
    with open(os.path.join(HERE, "..", "..", "experiments", "hyperparams.yml")) as fh:
        kw = yaml.safe_load(fh)["pf_gym/ThetaPolicy-v0"]["env_kwargs"]
    own = {k: kw.pop(k) for k in ("preview", "v_range", "decision_period")}
    assert kw == theta_env_kwargs("saturated-track")
    assert own == {"preview": True, "v_range": [0.01, 0.15], "decision_period": 0.1}


def test_preview_features_match_an_independent_interpolation_of_the_time_optimal_profile(sat_env):
    prof = time_optimal(task_plant("saturated-track"))
    env = sat_env
    v_max = env.v_range[1]
    obs, _ = env.reset(seed=3)
    assert obs.shape == (TF.FEATURE_DIM + TP.PREVIEW_DIM,) == env.observation_space.shape
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(60):
        obs, _, term, trunc, info = env.step(rng.uniform(-1, 0.3, 1))
        th = info["theta"]
        pre = obs[TF.FEATURE_DIM :]
        ahead = th + np.asarray(TP.PREVIEW)
        np.testing.assert_allclose(pre[: len(TP.PREVIEW)], np.interp(ahead, prof.theta, prof.theta_dot) / v_max, atol=1e-6)
        dense = np.linspace(th, th + TP.PREVIEW_WINDOW, 4001)
        assert pre[TP.P_STAR_MIN] == pytest.approx(np.interp(dense, prof.theta, prof.theta_dot).min() / v_max, abs=2e-5)
        checked += 1
        if term or trunc:
            break
    assert checked > 20


def test_clip_features_count_the_clipped_periods():
    plant = task_plant("saturated-track")
    high = plant.action_high
    f = TF.ThetaFeatures(plant, high, 0.15, preview=True)
    obs = np.zeros((2, 31))
    obs[:, 9] = 1.0  # unit attitude quaternion (w first)
    f.reset(obs)
    acts = np.zeros((10, 2, 7))
    acts[:3, 0, 1] = 2.0 * high[1]  # row 0: force clipped in 3 of 10 periods, ratio 2
    acts[:, 1, 4] = 0.5 * high[4]  # row 1: never clipped, torque ratio 0.5
    acts[7, 1, 5] = -1.25 * high[5]  # ... except one period, ratio 1.25
    for a in acts:
        f.record(obs, a)
    out = f(obs)[:, TF.FEATURE_DIM + TP.P_CLIP :]
    np.testing.assert_allclose(out, [[0.3, 0.0, 2.0, 0.0], [0.0, 0.1, 0.0, 1.25]], atol=1e-7)
    again = f(obs)[:, TF.FEATURE_DIM + TP.P_CLIP :]  # a new decision period starts empty
    assert np.all(again == 0.0)


def test_curvature_features_match_finite_differences_of_the_path(sat_env):
    """‖κ‖ of the features (e2, e3 components at the current θ) against |d²p/ds²| from positions alone."""
    ref = sat_env.reference
    env = sat_env
    env.reset(seed=1)
    rng = np.random.default_rng(2)
    for _ in range(40):
        obs, _, term, trunc, info = env.step(rng.uniform(-0.5, 0.5, 1))
        th = info["theta"]
        k_feat = np.hypot(obs[TF.F_CURVATURE], obs[TF.F_CURVATURE + 1]) * TF.S_CURVATURE
        # arc-length parametrisation by finite differences of positions only
        h = 2e-4
        p = ref.position(np.array([th - h, th, th + h]))
        d1 = (p[2] - p[0]) / (2 * h)
        d2 = (p[2] - 2 * p[1] + p[0]) / h**2
        s2 = d1 @ d1
        kappa = np.linalg.norm(d2 - (d1 @ d2) / s2 * d1) / s2
        assert k_feat == pytest.approx(min(kappa, TF.FEATURE_CLIP * TF.S_CURVATURE), rel=2e-3, abs=1e-3)
        if term or trunc:
            break


def test_disturbance_estimate_does_not_read_gravity_as_a_disturbance():
    env = ThetaPolicyEnv(**dict(theta_env_kwargs("gravity-climb"), decision_period=0.03))
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.array([0.0]))
        assert np.abs(obs[TF.F_FORCE : TF.F_FORCE + 3]).max() * TF.S_FORCE < 1e-6  # N; m g would read 9.81
    env.close()


@pytest.mark.slow  # whole episodes, batched and one by one
def test_batch_with_preview_equals_single_envs_also_at_episode_ends_within_a_decision():
    n = 3
    kw = dict(SAT, max_time=3.0)
    core = ThetaPolicyBatch(n, **kw)
    singles = [ThetaPolicyEnv(**kw) for _ in range(n)]
    f = core.reset_rows(np.arange(n), [11 + i for i in range(n)])
    assert np.array_equal(f, np.stack([e.reset(seed=11 + i)[0] for i, e in enumerate(singles)]))
    rng = np.random.default_rng(4)
    within = 0  # episodes that ended between two decisions (failures: the tube left mid-decision)
    for _ in range(120):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        f, rew, term, trunc, _ = core.step(a)
        for i, e in enumerate(singles):
            o, r, t, u, inf = e.step(a[i])
            assert rew[i] == r and term[i] == t and trunc[i] == u
            assert np.array_equal(f[i], o)  # the terminal features too
            if t or u:
                within += bool(inf["failed"]) and not u
                assert np.array_equal(core.reset_rows([i], [None])[0], e.reset()[0])
                f[i] = core.features(core.batch.obs, np.array([i]))[0]
        if within >= 2:
            break
    assert within >= 2


def test_time_optimal_fraction_is_floored_and_its_derivative_matches_finite_differences():
    prof = time_optimal(task_plant("saturated-track"), n_grid=400)
    law = TimeOptimalFraction(prof, 0.8, v_floor=0.02)
    th = np.linspace(0.0, 0.99, 997) + 1e-4
    v = law.value(th)
    assert np.all(v >= 0.02)
    np.testing.assert_array_equal(law.value(prof.theta), np.maximum(0.02, 0.8 * prof.theta_dot))
    h = 1e-7
    fd = (law.value(th + h) - law.value(th - h)) / (2 * h)
    nodes = np.abs((th - prof.theta[0]) / (prof.theta[1] - prof.theta[0]) % 1.0 - 0.5) < 0.49  # away from kinks
    kink = np.abs(0.8 * np.interp(th, prof.theta, prof.theta_dot) - 0.02) < 1e-4
    sel = nodes & ~kink
    np.testing.assert_allclose(law.derivative(th)[sel], fd[sel], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="factor"):
        TimeOptimalFraction(prof, 0.0)


def test_paired_summary_is_the_paired_t_interval():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(5)
    a, b = rng.normal(3, 1, 12), rng.normal(2, 1, 12)
    d = a - b
    half = stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)
    s = paired_summary(a, b)
    assert s["mean"] == pytest.approx(d.mean()) and s["n"] == 12
    assert s["ci95_low"] == pytest.approx(d.mean() - half, rel=1e-4) and s["ci95_high"] == pytest.approx(
        d.mean() + half, rel=1e-4
    )
    with pytest.raises(ValueError, match="paired"):
        paired_summary(a, b[:-1])


@pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_hyperparameter_files_build_their_models_as_rl_zoo3_would(algo):
    """rl_zoo3 passes every key but its own (n_timesteps, n_envs, policy, env_kwargs, ...) to the algorithm."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import torch

    torch.set_num_threads(1)
    from pf_gym.rl.training import algo_class, hyperparams_path, load_hyperparams

    path = hyperparams_path(os.path.join(HERE, "..", "..", "experiments"), algo)
    for env_id in ("pf_gym/ThetaPolicy-v0", "pf_gym/PoseFollowing-v0"):
        hyper = load_hyperparams(path, algo, env_id)
        env = gym.make(env_id, **hyper.pop("env_kwargs"))
        kwargs = {k: v for k, v in hyper.items() if k not in ("n_timesteps", "n_envs", "policy")}
        model = algo_class(algo)(hyper["policy"], env, device="cpu", **kwargs)
        assert model.observation_space.shape == env.observation_space.shape
        env.close()


def test_bad_task_keywords_are_named():
    with pytest.raises(ValueError, match="plant_options must be a dict"):
        ThetaPolicyEnv(plant_options=[("force_limit", 1.0)])
    with pytest.raises(ValueError, match=r"give \['dt'\] as ThetaPolicy-v0 keywords"):
        ThetaPolicyEnv(plant_options={"dt": 0.01})
    with pytest.raises(TypeError, match="no_such_keyword"):
        ThetaPolicyEnv(plant_options={"no_such_keyword": 1})
    with pytest.raises(ValueError, match="preview must be True or False"):
        ThetaPolicyEnv(preview="yes")
    with pytest.raises(ValueError, match="has 5 starts"):
        theta_env_kwargs("paper-spatial")
    from pf_gym.rl import shipped_model_path

    with pytest.raises(ValueError, match="no θ-policy is shipped for task 'gusty-figure8'"):
        shipped_model_path("gusty-figure8")
    assert os.path.isfile(shipped_model_path("saturated-track"))


@pytest.mark.parametrize("coarse, n_fine", [(5, 0), (3, 1), (4, 3)])
def test_refine_sweeps_only_new_values_and_keeps_the_lowest_score(monkeypatch, coarse, n_fine):
    """A convex score with its minimum at a coarse value: the fine values lie within one coarse step of it, none is
    swept twice, no sweep is of nothing (``n_fine = 0``, or a single fine value equal to the coarse best, used to
    run an empty scenario), and the best is the lowest score seen."""
    from pf_gym.bench.suite import theta

    calls = []

    def fake_sweep(task, make, values, seeds):
        vs = [float(v) for v in values]
        assert vs, "a sweep of no values"
        calls.append(vs)
        means = {v: (v - 0.5) ** 2 for v in vs}
        return min(vs, key=means.get), means

    monkeypatch.setattr(theta, "sweep", fake_sweep)
    best, means = theta.refine(None, None, 0.0, 1.0, coarse, n_fine, seeds=1)
    swept = [v for vs in calls for v in vs]
    assert len(swept) == len(set(swept)) == len(means) and list(means) == sorted(means)
    step = 1.0 / (coarse - 1)
    coarse_best = min(np.linspace(0.0, 1.0, coarse), key=lambda v: (v - 0.5) ** 2)
    assert all(abs(v - coarse_best) < step for v in swept[coarse:])
    assert len(swept) <= coarse + n_fine and best == min(means, key=means.get)
