"""The residual training's starting point and reward normalisation, and the seed statistics of the residual study."""

from __future__ import annotations

import numpy as np
import pytest
from _experiments import load_script


def _env_kwargs():
    return {"decision_period": 0.03, "max_time": 0.3, "random_start": False, "force_bound": 1.0, "torque_bound": 0.01}


@pytest.mark.slow  # imports SB3 and torch (seconds under load)
def test_zero_initialised_policy_is_the_base_controller_and_a_random_one_is_not():
    """zero_last_layer: the untrained deterministic policy scores exactly as the zero correction (the base law);
    the same policy without it does not (the check can fail)."""
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    from pf_gym.rl.residual import ResidualBatch, evaluate_residual
    from pf_gym.rl.vec_env import sb3_vec_env

    torch.set_num_threads(1)
    train = load_script("train_residual")
    seeds = load_script("residual_seeds")
    kw = _env_kwargs()
    venv = sb3_vec_env(1, 0, kw, core=ResidualBatch)
    base = evaluate_residual(seeds.ZeroCorrection(6), kw, [0, 1])["scores"]
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]})
    with torch.no_grad():  # a policy far from zero, so that the check below can fail
        model.policy.action_net.bias.fill_(0.8)
    assert evaluate_residual(model, kw, [0, 1])["scores"] != base
    train.zero_last_layer(model)
    obs = np.random.default_rng(0).uniform(-3, 3, (5, venv.observation_space.shape[0])).astype(np.float32)
    assert np.all(model.predict(obs, deterministic=True)[0] == 0.0)
    assert evaluate_residual(model, kw, [0, 1])["scores"] == base
    venv.close()


@pytest.mark.slow  # imports SB3 and torch (seconds under load)
def test_normalisation_is_reward_only():
    pytest.importorskip("stable_baselines3")
    from pf_gym.rl.residual import ResidualBatch
    from pf_gym.rl.vec_env import sb3_vec_env

    train = load_script("train_residual")
    venv = sb3_vec_env(2, 0, _env_kwargs(), core=ResidualBatch)
    assert train.normalized(venv, None, 0.98) is venv
    for bad in (True, {"norm_reward": True}, {"norm_obs": True}):
        with pytest.raises(ValueError, match="norm_obs"):
            train.normalized(venv, bad, 0.98)
    wrapped = train.normalized(venv, {"norm_obs": False, "norm_reward": True}, 0.98)
    obs = wrapped.reset()
    raw = wrapped.get_original_obs()
    assert np.array_equal(obs, raw)  # the policy sees the raw features, as the harness controller gives them
    wrapped.step_async(np.zeros((2, 6)))
    _, r, _, _ = wrapped.step_wait()
    assert np.all(np.isfinite(r)) and wrapped.gamma == 0.98
    assert not np.allclose(r, wrapped.get_original_reward())  # the reward is scaled by the running return std
    wrapped.close()


def _synthetic_runs(tmp_path, score_lists, final: float, config: dict | None = None) -> list:
    """Run folders whose ``evaluation.json`` holds the periodic scores of ``score_lists`` (one run each, every
    100 steps) and a final evaluation scoring ``final`` (never on the curve); with ``config`` a ``config.json``."""
    import json

    runs = []
    for k, scores in enumerate(score_lists):
        d = tmp_path / f"run{k}"
        d.mkdir()
        hist = [{"timesteps": 100 * (i + 1), "mean_score": s} for i, s in enumerate(scores)]
        hist.append({"timesteps": 100 * len(scores) + 1, "final": True, "mean_score": final})
        (d / "evaluation.json").write_text(json.dumps({"eval_seeds": [900, 915], "history": hist}))
        if config is not None:
            (d / "config.json").write_text(json.dumps(config))
        runs.append(str(d))
    return runs


def test_seed_bootstrap_interval_brackets_the_mean_and_lies_within_the_seeds():
    seeds = load_script("residual_seeds")
    v = [1.0, 2.0, 4.0]
    s = seeds.seed_bootstrap(v)
    assert s["mean"] == pytest.approx(7 / 3) and s["n"] == 3
    assert min(v) <= s["ci95_low"] < s["mean"] < s["ci95_high"] <= max(v)
    assert seeds.seed_bootstrap([2.0, 2.0]) == {"mean": 2.0, "ci95_low": 2.0, "ci95_high": 2.0, "n": 2}
    with pytest.raises(ValueError, match="values"):
        seeds.seed_bootstrap([])


@pytest.mark.slow  # imports matplotlib (seconds under load)
def test_learning_curves_read_the_periodic_evaluations_and_plot(tmp_path):

    seeds = load_script("residual_seeds")
    runs = _synthetic_runs(tmp_path, ([20.0, 18.0, 17.0], [21.0, 19.0, 16.0]), final=99.0)
    cs = seeds.curves(runs)
    assert [t.tolist() for t, _ in cs] == [[100, 200, 300]] * 2
    assert cs[1][1].tolist() == [21.0, 19.0, 16.0]
    png = tmp_path / "c.png"
    seeds.plot_curves(runs, 20.5, str(png), "test")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow  # imports matplotlib and runs two short episodes
def test_full_action_seeds_keep_each_runs_best_periodic_evaluation_and_draw_the_law(tmp_path):
    import json

    script = load_script("full_action_seeds")
    cfg = {"args": {"eval_seed": 500, "eval_episodes": 1}, "eval_env_kwargs": {"reference": "sine", "max_time": 0.6}}
    runs = _synthetic_runs(tmp_path, ([140.0, 120.0, 150.0], [160.0, 155.0, 130.0]), final=1.0, config=cfg)
    png, out = tmp_path / "curves.png", tmp_path / "seeds.json"
    res = script.main(["--runs", *runs, "--png", str(png), "--json", str(out)])
    assert [(r["best_timesteps"], r["best_selection_score"]) for r in res["per_seed"]] == [(200, 120.0), (300, 130.0)]
    assert [r["final_score"] for r in res["per_seed"]] == [1.0, 1.0]
    assert 120.0 <= res["over_seeds"]["ci95_low"] <= res["over_seeds"]["mean"] == 125.0 <= res["over_seeds"]["ci95_high"] <= 130.0
    assert 0.6 <= res["law_selection_score"] < 1e3  # the law's score on the run's own selection episode (0.6 s long)
    assert json.loads(out.read_text()) == res and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
