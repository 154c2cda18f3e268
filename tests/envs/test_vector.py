"""The native vector env against independent single envs.

The reference for every property is Gymnasium's own machinery around the
single env: ``SyncVectorEnv`` of ``gym.make`` envs (seeding ``seed + i``,
autoreset per mode, ``_key`` info masks, ``TimeLimit``), or single envs reset
one by one with the same seeds and options. Trajectories must agree to 1e-12
while episodes end by failure, by reaching θf and by truncation, with noise
and random disturbances drawn from each body's generator.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

import baselines
import pf_gym  # noqa: F401
from pf_gym.envs import plant_of, vector
from pf_gym.envs.vector import PoseFollowingVectorEnv, split_options
from pf_gym.model import disturbances as dist

ENV_ID = "pf_gym/PoseFollowing-v0"
ATOL = 1e-12
NOISY = [
    dist.WrenchNoise(force_std=0.3, torque_std=0.003),
    dist.ObservationNoise(position_std=1e-3, attitude_std=1e-3),
    dist.RandomPulse(start=(0.0, 0.05), duration=(0.01, 0.05), force_magnitude=(1.0, 5.0), window="time"),
    dist.MassRandomization(mass_range=(0.8, 1.2), inertia_range=(0.8, 1.2)),
    dist.study1_disturbance(),
]
# pose-following with failures (max_position_error) and truncation (max_time)
FOLLOW = dict(reference="sine", dt=5e-3, max_time=0.2, max_position_error=0.5, disturbances=NOISY, table_nodes=257)
# every plant option on at once: gravity, delay, norm limits, tube, arrival radius, model mismatch, random wind
OPTIONS = dict(
    FOLLOW,
    gravity=9.81,
    action_delay=2,
    force_norm_limit=40.0,
    torque_norm_limit=2.0,
    tube_radius=0.31,
    arrival_radius=0.05,
    disturbances=[*NOISY, dist.ModelMismatch(), dist.RandomWind(std=20.0, time_scale=0.05, harmonics=4)],
)
# pose-tracking on a fast clock: episodes end by reaching θf (T = 0.1 s)
TRACK = dict(
    reference="sine", dt=5e-3, timing_law=0.1, max_time=1.0, disturbances=NOISY[:2], table_nodes=257, arrival_radius=None
)


def same(a, b, path="") -> None:
    """Recursive equality; float arrays to ``ATOL``."""
    assert type(a) is type(b), f"{path}: {type(a)} vs {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{path}: keys {sorted(a)} vs {sorted(b)}"
        for k in a:
            same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), f"{path}: lengths {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.shape == b.shape and a.dtype == b.dtype, f"{path}: {a.shape} {a.dtype} vs {b.shape} {b.dtype}"
        if a.dtype == object:
            for i, (x, y) in enumerate(zip(a, b)):
                same(x, y, f"{path}[{i}]")
        elif a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=0, atol=ATOL, err_msg=path)
        else:
            np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, f"{path}: {a!r} vs {b!r}"


def make_pair(n, kwargs, mode, max_episode_steps=None):
    extra = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs, **extra)
    sync = SyncVectorEnv([lambda: gym.make(ENV_ID, **kwargs, **extra) for _ in range(n)], autoreset_mode=mode)
    return venv, sync


def actions_for(ctrl, obs, rng, scale):
    a, _ = ctrl.predict(obs)
    return a + rng.normal(0.0, scale, a.shape)


# --------------------------------------------------------------------------- construction
def test_make_vec_builds_the_native_env_with_the_single_env_spaces():
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", reference="sine")
    single = gym.make(ENV_ID, reference="sine")
    assert isinstance(venv.unwrapped, PoseFollowingVectorEnv) and venv.num_envs == 3
    assert venv.single_action_space == single.action_space
    assert venv.single_observation_space == single.observation_space
    assert venv.action_space == batch_space(single.action_space, 3)
    assert venv.observation_space == batch_space(single.observation_space, 3)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    # no extra step limit: the env's own max_time truncates; the single env's spec states that horizon (for wrappers
    # such as TimeAwareObservation), the vector env adds no limit of its own
    assert venv.max_episode_steps is None and single.spec.max_episode_steps == round(120.0 / 1e-3)
    plant = plant_of(venv)
    assert plant is venv.unwrapped.plant and plant.mass == single.unwrapped.mass and plant.table is venv.unwrapped.config.table


def test_bad_arguments_are_named():
    with pytest.raises(TypeError, match="bogus"):
        PoseFollowingVectorEnv(2, bogus=1)
    with pytest.raises(ValueError, match="num_envs"):
        PoseFollowingVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        PoseFollowingVectorEnv(2, autoreset_mode="sometimes")
    for name in ("same_step", "SameStep", AutoresetMode.SAME_STEP):
        assert PoseFollowingVectorEnv(1, autoreset_mode=name).metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="dt"):
        PoseFollowingVectorEnv(2, dt=-1.0)
    env = PoseFollowingVectorEnv(2, reference="sine", table_nodes=257)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros((2, 7)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([[0.0] * 7, [np.nan] + [0.0] * 6]))
    with pytest.raises(ValueError, match="theta"):
        env.reset(options={"theta": [0.1, 0.2, 0.3]})
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2, 3])
    with pytest.raises(TypeError, match="reset_mask"):
        env.reset(options={"reset_mask": [True, False]})


# --------------------------------------------------------------------------- equivalence with single envs
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
@pytest.mark.parametrize("task", ["follow", "track", "options"])
def test_trajectories_equal_sync_vector_env_of_single_envs(mode, task):
    n, steps = 5, 110
    kwargs, ctrl_name, limit = {
        "follow": (FOLLOW, "pose-following", None),
        "track": (TRACK, "pose-tracking", 15),
        "options": (OPTIONS, "pose-following", None),
    }[task]
    venv, sync = make_pair(n, kwargs, mode, max_episode_steps=limit)
    ctrl = baselines.make(ctrl_name, venv)
    rng = np.random.default_rng(1)
    # tracking: θ(0) ∈ (0, 0.5) reaches θf after 10–20 steps, so some bodies hit the 15-step limit first
    options = {"random_start": {"radius": 0.3, "max_angle": 1.0, **({"theta": (0.0, 0.5)} if task == "track" else {})}}
    out_v = venv.reset(seed=7, options=dict(options))
    out_s = sync.reset(seed=7, options=dict(options))
    same(out_v, out_s, "reset")
    obs = out_v[0]
    ends = {"failure": 0, "theta_end": 0, "truncated": 0}
    for k in range(steps):
        a = actions_for(ctrl, obs, rng, scale=8.0)
        out_v = venv.step(a)
        out_s = sync.step(a)
        same(out_v, out_s, f"step {k}")
        obs, _, term, trunc, info = out_v
        failed = np.array([f != "" for f in info.get("final_info", info)["failure"]])
        ends["failure"] += int(np.sum(term & failed))
        ends["theta_end"] += int(np.sum(term & ~failed))
        ends["truncated"] += int(np.sum(trunc))
        done = term | trunc
        if mode == AutoresetMode.DISABLED and done.any():
            out_v = venv.reset(options={"reset_mask": done.copy()})
            out_s = sync.reset(options={"reset_mask": done.copy()})
            same(out_v, out_s, f"masked reset {k}")
            obs = out_v[0]
    # the run must exercise the episode ends it is meant to test
    assert ends["truncated"] > 0
    assert ends["failure" if task != "track" else "theta_end"] > 0, ends


def test_next_step_autoreset_semantics():
    """After an episode ends, the next step ignores the action and returns the reset (reward 0, not done)."""
    kw = dict(reference="sine", dt=5e-3, max_time=0.05, table_nodes=257)  # 10 steps
    venv = PoseFollowingVectorEnv(2, **kw)
    single = gym.make(ENV_ID, **kw)
    venv.reset(seed=[3, 4])
    single.reset(seed=4)
    for _ in range(10):
        _, _, term, trunc, _ = venv.step(np.zeros((2, 7)))
        single.step(np.zeros(7, dtype=np.float32))
    assert trunc.all() and not term.any()
    a = np.array([[np.nan] * 7, [50.0] * 7])  # ignored: both bodies are being reset
    obs, rew, term, trunc, info = venv.step(a)
    reset_obs, reset_info = single.reset()  # continues body 1's generator, default start
    np.testing.assert_allclose(obs[1], reset_obs, rtol=0, atol=ATOL)
    assert info["t"][1] == reset_info["t"] == 0.0
    assert (rew == 0).all() and not term.any() and not trunc.any() and info["_t"].all()


def test_per_env_seeds_and_options_equal_single_envs():
    n, kw = 4, dict(FOLLOW, max_position_error=5.0)
    venv = PoseFollowingVectorEnv(n, **kw)
    seeds = [11, 3, 3, 40]
    rs = [False, True, {"radius": 0.5}, {"radius": 1.0, "max_angle": 0.3}]
    thetas = np.array([0.1, 0.2, 0.3, 0.4])
    options = {"random_start": rs, "theta": thetas, "w": np.arange(12.0).reshape(n, 3) * 0.1, "v": [0.1, 0.0, 0.0]}
    per_env = split_options(options, n)
    assert [o["random_start"] for o in per_env] == rs and all(o["v"] == [0.1, 0.0, 0.0] for o in per_env)
    obs, info = venv.reset(seed=seeds, options=options)
    singles = [gym.make(ENV_ID, **kw) for _ in range(n)]
    outs = [e.reset(seed=s, options=o) for e, s, o in zip(singles, seeds, per_env)]
    np.testing.assert_allclose(obs, np.stack([o for o, _ in outs]), rtol=0, atol=ATOL)
    np.testing.assert_allclose(info["theta"], thetas, rtol=0, atol=ATOL)
    # a list of dicts is the same as the dict with per-env entries
    obs2, _ = venv.reset(seed=seeds, options=per_env)
    np.testing.assert_array_equal(obs, obs2)
    rng = np.random.default_rng(0)
    for k in range(20):
        a = rng.normal(0.0, 2.0, (n, 7))
        obs, rew, term, trunc, info = venv.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr, inf = e.step(a[i])
            np.testing.assert_allclose(obs[i], o, rtol=0, atol=ATOL, err_msg=f"step {k} env {i}")
            assert rew[i] == pytest.approx(r, abs=ATOL) and term[i] == te and trunc[i] == tr
            np.testing.assert_allclose(info["disturbance"][i], inf["disturbance"], rtol=0, atol=ATOL)
            assert info["failure"][i] == inf["failure"]


def test_reset_mask_resets_only_masked_bodies():
    venv = PoseFollowingVectorEnv(3, **FOLLOW)
    venv.reset(seed=0, options={"random_start": {"radius": 0.3}})
    for _ in range(5):
        obs, *_ = venv.step(np.ones((3, 7)))
    mask = np.array([False, True, False])
    obs2, info = venv.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs2[~mask], obs[~mask])
    np.testing.assert_array_equal(info["_t"], mask)
    assert info["t"][1] == 0.0 and venv.time[0] > 0.0 and venv.time[1] == 0.0


@pytest.mark.parametrize("options", [False, True])
def test_threaded_step_equals_serial_step(monkeypatch, options):
    monkeypatch.setattr(vector, "MIN_ROWS_PER_THREAD", 32)  # thread even a small batch
    n = 100  # 3 threads: chunks of 33, 34, 33 bodies
    kw = dict(OPTIONS if options else FOLLOW, disturbances=NOISY[:4], max_position_error=5.0)  # incl. per-body mass and inertia
    serial, threaded = PoseFollowingVectorEnv(n, **kw), PoseFollowingVectorEnv(n, threads=3, **kw)
    assert [rows for _, rows in threaded._chunks] == [slice(0, 33), slice(33, 67), slice(67, 100)]
    ctrl = baselines.make("pose-following", serial)
    rng = np.random.default_rng(2)
    opts = {"random_start": {"radius": 0.2}}
    obs, _ = serial.reset(seed=5, options=opts)
    obs_t, _ = threaded.reset(seed=5, options=opts)
    for _ in range(8):
        a = actions_for(ctrl, obs, rng, scale=3.0)
        out, out_t = serial.step(a), threaded.step(a)
        for x, y in zip(out[:4], out_t[:4]):
            np.testing.assert_array_equal(x, y)
        obs = out[0]
    before = threaded.state
    bad = np.zeros((n, 7))
    bad[n - 1, 0] = np.inf  # in the last chunk: no chunk may advance
    with pytest.raises(ValueError, match=f"entry {n - 1}"):
        threaded.step(bad)
    np.testing.assert_array_equal(threaded.state, before)
    threaded.close()


# --------------------------------------------------------------------------- batched controllers
@pytest.mark.parametrize(
    "name, params, task",
    [
        ("pose-following", {}, "follow"),
        ("pose-following", {"lookahead": 0.5, "profile": "sinusoidal"}, "follow"),
        ("decoupled-pd", {}, "follow"),
        ("pose-tracking", {}, "track"),
    ],
)
def test_batched_controllers_equal_per_env_controllers(name, params, task):
    n = 6
    kw = FOLLOW if task == "follow" else TRACK
    venv = PoseFollowingVectorEnv(n, **kw)
    obs, _ = venv.reset(seed=0, options={"random_start": {"radius": 0.4}})
    obs, *_ = venv.step(np.random.default_rng(0).normal(0, 2.0, (n, 7)))
    batched = baselines.make(name, venv, **params)
    per_env = baselines.make(name, gym.make(ENV_ID, **kw), **params)  # an independent controller of a single env
    a_batch, _ = batched.predict(obs)
    assert a_batch.shape == (n, 7)
    for i in range(n):
        a_i, _ = per_env.predict(obs[i])
        np.testing.assert_allclose(a_batch[i], a_i, rtol=0, atol=ATOL)


# --------------------------------------------------------------------------- the checker's properties, for a vector env
def test_vector_env_contract():
    """What ``gymnasium.utils.env_checker.check_env`` checks of a single env, applied batch-wise."""
    n = 3
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **FOLLOW)
    obs, info = venv.reset(seed=123)
    assert obs in venv.observation_space and isinstance(info, dict)
    obs_again, info_again = venv.reset(seed=123)
    same((obs, info), (obs_again, info_again), "seed determinism")
    seeds = venv.np_random_seed
    assert seeds == (123, 124, 125)
    venv.action_space.seed(0)
    for _ in range(5):
        obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
        assert obs in venv.observation_space
        assert rew.shape == term.shape == trunc.shape == (n,)
        assert rew.dtype == np.float64 and term.dtype == trunc.dtype == np.bool_
        keys = set(gym.make(ENV_ID, **FOLLOW).reset(seed=0)[1])
        assert set(info) == keys | {"_" + k for k in keys}
    obs, _ = venv.reset(seed=None)  # keeps each body's generator running
    assert obs in venv.observation_space
    venv.close()


# --------------------------------------------------------------------------- the speed benchmark's entry point
def test_speed_benchmark_reports_every_row(tmp_path, capsys):
    """``pf_gym.bench.speed.throughput.main`` (= ``pf-gym speed``) times each case once; its ratios are rate / Pendulum's."""
    import json

    from pf_gym.bench.speed import throughput as speed

    out = tmp_path / "speed.json"
    argv = [
        "--sizes",
        "1,3",
        "--seconds",
        "0.02",
        "--repeats",
        "1",
        "--steps",
        "300",
        "--quick",
        "--reference",
        "sine",
        "--storage-rows",
        "0",
        "--json",
        str(out),
    ]
    assert speed.main(argv) == 0
    rows = json.loads(out.read_text())["rows"]
    cases = [(r["case"], r["n"]) for r in rows]
    assert cases == [
        ("Pendulum-v1, zero action", None),
        ("single, zero action", None),
        ("single + pose-following", None),
        ("vector, zero action", 1),
        ("vector + pose-following", 1),
        ("vector + pose-following, fused", 1),
        ("vector, zero action", 3),
        ("vector + pose-following", 3),
        ("vector + pose-following, fused", 3),
    ]
    for r in rows:
        assert r["rate"] > 0 and r["ratio"] == pytest.approx(r["rate"] / rows[0]["rate"])
    printed = capsys.readouterr().out
    assert printed.startswith("machine: ") and "env-steps/s" in printed and printed.count("\n") >= len(rows) + 3


def test_a_missed_speed_target_says_by_how_much():
    from pf_gym.bench.speed.throughput import shortfall

    assert shortfall(5_000_001.0, 5e6, "rate") == "ok" and shortfall(1.5, 1.5, "ratio") == "ok"
    assert shortfall(4_382_345.0, 5e6, "rate") == "MISSED by 617,655/s (88% of it)"
    assert shortfall(1.25, 1.5, "ratio") == "MISSED by 0.25× Pendulum (83% of it)"
