"""The compiled step and laws called through their specialisation (no numba dispatch) are the dispatcher's calls.

:func:`pf_gym.algebra.compiled.specialisation` skips numba's typing of the arguments at every call; these tests
check that it changes no number, that it is found again whenever its arguments are replaced (compaction,
pickling, another parameter record), and that an array it cannot take is refused before any step.
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import baselines
import pf_gym  # noqa: F401


def _run(env, ctrl, steps, seed=4):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(ctrl.predict(obs)[0])
        out.append(np.r_[obs, r, info["theta"]])
        if term or trunc:
            obs, _ = env.reset()
    return np.array(out[1:])


@pytest.mark.parametrize("law", ["pose-following", "pose-following-local", "decoupled-pd"])
def test_the_specialised_calls_give_the_dispatchers_numbers_bit_for_bit(law, monkeypatch):
    fast = gym.make("pf_gym/PoseFollowing-v0", reference="helix")
    a = _run(fast, baselines.make(law, fast), 300)
    assert fast.unwrapped._batch._direct[2] is not None  # the step went through its specialisation
    slow = gym.make("pf_gym/PoseFollowing-v0", reference="helix")
    slow.unwrapped._batch._direct = None  # every step through numba's dispatcher
    ctrl = baselines.make(law, slow)
    monkeypatch.setattr(ctrl, "_compiled", lambda kernel, *args: kernel(*args))
    b = _run(slow, ctrl, 300)
    assert a.tobytes() == b.tobytes()


def test_a_pickled_env_and_controller_find_their_specialisations_again():
    env = gym.make("pf_gym/PoseFollowing-v0")
    ctrl = baselines.make("pose-following", env)
    obs, _ = env.reset(seed=1)
    for _ in range(5):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    env2, ctrl2 = pickle.loads(pickle.dumps(env.unwrapped)), pickle.loads(pickle.dumps(ctrl))
    for _ in range(20):
        r1, r2 = env.step(ctrl.predict(obs)[0]), env2.step(ctrl2.predict(obs)[0])
        assert r1[0].tobytes() == r2[0].tobytes() and r1[1] == r2[1]
        obs = r1[0]
    assert env2._batch._direct[0] is env2._u and env2._batch._direct[2] is not None
    assert ctrl2._entry is not None and ctrl2._entry[2] is ctrl2._prm


def test_compaction_replaces_the_bodies_and_the_specialisation_follows():
    venv = gym.make_vec("pf_gym/PoseFollowing-v0", num_envs=6, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    b = venv._batch
    u = np.random.default_rng(0).normal(size=(6, 7))
    b.bind_actions(u)
    b.step(u)
    first = b._direct[1]
    b.compact(np.array([True, False, True, True, False, True]))
    u4 = np.ascontiguousarray(u[[0, 2, 3, 5]])
    b.bind_actions(u4)
    ref = pickle.loads(pickle.dumps(b))  # the same four bodies, stepped through numba's dispatcher
    assert ref._direct is None
    x0 = b.x.copy()
    for _ in range(3):
        b.step(u4)
        ref.step(u4)
    assert b._direct[1] is not first and b._direct[1] is b.bodies
    assert b.x.tobytes() == ref.x.tobytes() and b.aux.tobytes() == ref.aux.tobytes()
    assert not np.array_equal(b.x, x0)  # the actions moved the bodies


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((2, 7), dtype=np.float32),
        np.asfortranarray(np.zeros((2, 7))),
        np.zeros((3, 7)),
        np.zeros(14),
        [[0.0] * 7] * 2,
    ],
)
def test_an_array_the_specialised_step_cannot_take_is_refused(bad):
    venv = gym.make_vec("pf_gym/PoseFollowing-v0", num_envs=2, vectorization_mode="vector_entry_point")
    b = venv._batch
    with pytest.raises(ValueError, match=r"C-contiguous float64 array of shape \(2, 7\)"):
        b.bind_actions(bad)
    assert b._direct[0] is venv._u  # the env's own binding is kept
