"""A task's pace is a setting of the env (``pace``) that every controller reads alike.

The built-ins that drive θ run at it when they are given no ``profile``; a user's controller reads the same
value from ``env.unwrapped.config.settings()``; the plant ignores it (the paper's plant stays the default).
"""

from __future__ import annotations

import numpy as np
import pytest

import baselines
from baselines.profiles import DEFAULT_PACE, PRESETS, make_profile, task_pace
from pf_gym.bench.suite.compare import prepare
from pf_gym.bench.suite.leaderboard import settings_text
from pf_gym.envs.config import PACE_PRESETS, SETTING_KEYS, TaskConfig
from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.envs.vector import PoseFollowingVectorEnv


def test_the_pace_names_are_the_profile_presets():
    assert sorted(PACE_PRESETS) == sorted(PRESETS)


@pytest.mark.parametrize("bad", [0.0, -0.05, float("nan"), "quick", True, [0.05]])
def test_a_bad_pace_is_a_value_error_naming_it(bad):
    with pytest.raises(ValueError, match="pace"):
        TaskConfig(reference="line", pace=bad)


def test_settings_hold_every_setting_and_the_default_is_unset():
    cfg = TaskConfig(reference="line")
    s = cfg.settings()
    assert list(s) == list(SETTING_KEYS)
    assert s["pace"] is None and s["force_limit"] == 100.0 and s["torque_limit"] == 10.0
    s = TaskConfig(reference="line", pace=0.05, force_limit=12.0, gravity=9.81).settings()
    assert s["pace"] == 0.05 and s["force_limit"] == 12.0 and s["gravity"] == [0.0, 0.0, -9.81]


@pytest.mark.parametrize("name", ["pose-following", "pose-following-local", "decoupled-pd"])
@pytest.mark.parametrize("pace", [0.05, "slow", "progressive"])
def test_a_builtin_without_profile_runs_at_the_env_pace(name, pace):
    env = PoseFollowingEnv(reference="line", pace=pace)
    at_pace = baselines.make(name, env)
    explicit = baselines.make(name, PoseFollowingEnv(reference="line"), profile=pace)
    np.testing.assert_array_equal(at_pace._law, explicit._law)
    np.testing.assert_array_equal(at_pace._law, make_profile(pace).kernel_row())
    # a profile given explicitly wins over the task's pace
    np.testing.assert_array_equal(baselines.make(name, env, profile="fast")._law, make_profile("fast").kernel_row())
    # without a pace in the env: the preset "fast", as before
    np.testing.assert_array_equal(
        baselines.make(name, PoseFollowingEnv(reference="line"))._law, make_profile(DEFAULT_PACE).kernel_row()
    )


def test_the_pace_is_read_through_wrappers_and_vector_envs():
    import gymnasium as gym

    wrapped = gym.wrappers.RecordEpisodeStatistics(PoseFollowingEnv(reference="line", pace=0.05))
    assert task_pace(wrapped) == 0.05
    assert task_pace(PoseFollowingVectorEnv(2, reference="line", pace="slow")) == "slow"
    assert task_pace(PoseFollowingEnv(reference="line").unwrapped.plant) == DEFAULT_PACE  # a bare plant has no pace


@pytest.mark.slow
def test_the_pace_changes_nothing_in_the_episode():
    a, b = PoseFollowingEnv(reference="line", dt=3e-3), PoseFollowingEnv(reference="line", dt=3e-3, pace=0.05)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        act = rng.uniform(-1, 1, 7).astype(np.float32)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb


@pytest.mark.slow
def test_a_user_controller_reads_the_task_pace_in_the_suite():
    seen = []

    class Mine:
        def __init__(self, env):
            seen.append(env.unwrapped.config.settings()["pace"])

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(7, dtype=np.float32), state

    prepare(["saturated-track", "gravity-climb"], [("mine", Mine)], seeds=1)
    assert seen and set(seen) == {0.05, "fast"}


def test_the_row_says_which_pace_it_ran_with():
    task = {"pace": 0.05}
    assert "profile=0.05 (task pace)" in settings_text({"spec": "pose-following", "params": {}}, task)
    assert "task pace" not in settings_text({"spec": "pose-following", "params": {"profile": "slow"}}, task)
    assert "task pace" not in settings_text({"spec": "pose-tracking", "params": {}, "env": {"timing_law": 20.0}}, task)
    assert "task pace" not in settings_text({"spec": "my_law.py:MyLaw", "params": {}}, task)


def test_the_leaderboard_records_each_tasks_settings_with_defaults_filled_in():
    from importlib import resources

    import tomllib

    from pf_gym.bench.suite.compare import task_settings
    from pf_gym.bench.suite.leaderboard import task_settings_text

    def env_of(name):  # the task file's [env] table, read without building the task
        return tomllib.loads((resources.files("pf_gym.bench.suite") / "tasks" / f"{name}.toml").read_text(encoding="utf-8"))[
            "env"
        ]

    sat = task_settings(env_of("saturated-track"))
    assert sat["pace"] == 0.05 and sat["force_limit"] == 1.5 and sat["torque_limit"] == 0.08
    sine = task_settings(env_of("paper-sine"))
    assert sine["pace"] == "progressive" and sine["force_limit"] == 100.0 and sine["gravity"] is None  # the paper's plant
    assert task_settings_text(sat) == "pace 0.05, ±1.5 N / ±0.08 N·m"
