"""The residual controller checks ``episode_start`` as the learned θ-policy does: a wrong length is a ValueError."""

from types import SimpleNamespace

import numpy as np
import pytest

from pf_gym.envs import PoseFollowingEnv
from pf_gym.rl.controllers import ResidualController
from pf_gym.rl.residual_maps import OBS_DIM as RESIDUAL_OBS_DIM


class ZeroPolicy:
    observation_space = SimpleNamespace(shape=(RESIDUAL_OBS_DIM,))
    action_space = SimpleNamespace(shape=(7,))

    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 7), dtype=np.float32), None


def test_a_wrong_length_episode_start_is_a_value_error_and_changes_nothing():
    env = PoseFollowingEnv(reference="sine", dt=0.01, max_time=0.1, table_nodes=257)
    config = dict(obs_dim=RESIDUAL_OBS_DIM, action_dim=7, base={"spec": "pose-following"}, decision_period=0.02)
    config.update(force_bound=1.0, torque_bound=0.1, theta_ddot_bound=0.1)
    ctrl = ResidualController(ZeroPolicy(), env, config)
    obs, _ = env.reset(seed=0)
    o = np.stack([obs, obs])
    a, state = ctrl.predict(o, episode_start=np.ones(2, dtype=bool))
    assert a.shape == (2, 7) and np.all(np.isfinite(a))
    count = ctrl._count.copy()
    for bad in (np.ones(3, dtype=bool), np.ones(1, dtype=bool), np.array(["yes", "no"])):
        with pytest.raises(ValueError, match="episode_start must be None or 2 booleans"):
            ctrl.predict(o, episode_start=bad)
        np.testing.assert_array_equal(ctrl._count, count)  # refused before any state changed
    b, _ = ctrl.predict(o, episode_start=np.zeros(2, dtype=bool))
    np.testing.assert_array_equal(b[0], b[1])  # two identical rows stay identical
