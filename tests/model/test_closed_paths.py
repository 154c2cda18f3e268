"""Tube and arrival on closed paths, where ``p_d(θf) = p_d(θ0)``: the closest point across the seam, laps, and
no arrival for a body that stays at its start while θ races.

Expected distances come from dense sampling of the reference itself (not the table's compiled search).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import pf_gym  # noqa: F401
from pf_gym.envs import kernel as K
from pf_gym.envs import plant_of
from pf_gym.model.references import make_reference
from pf_gym.model.references.closest import closest

ENV_ID = "pf_gym/PoseFollowing-v0"
TRACK = make_reference("track")
SPATIAL = make_reference("spatial")


def make(**kw):
    return gym.make(ENV_ID, **kw).unwrapped


def dense_distance(ref, p, n=400001):
    pts = ref.position(np.linspace(ref.theta0, ref.thetaf, n))
    d = np.linalg.norm(pts - np.asarray(p), axis=-1)
    k = int(np.argmin(d))
    return float(d[k]), float(np.linspace(ref.theta0, ref.thetaf, n)[k])


def run(env, act, seed=0, options=None, limit=100000):
    obs, info = env.reset(seed=seed, options=options)
    for _ in range(limit):
        obs, _, term, trunc, info = env.step(act(obs))
        if term or trunc:
            return info
    raise AssertionError("the episode did not end")


def test_a_body_that_stays_at_the_start_of_a_closed_path_while_theta_races_does_not_arrive():
    """θ̈ at its limit with the body held at rest at p_d(θ0) = p_d(θf): within the arrival radius of p_d(θf) at the
    end, and in the tube all along (it never leaves the path) -- but it has not gone round: a failure."""
    env = make(reference=TRACK, tube_radius=0.3, arrival_radius=0.1, dt=1e-2)
    hold = np.array([0, 0, 0, 0, 0, 0, env.plant.theta_ddot_limit])
    info = run(env, lambda obs: hold)
    assert info["failure"] == "finished off the path"
    assert info["theta"] >= 1 - 1e-3 and info["t"] < 1.0 and np.linalg.norm(env.state[:3] - TRACK.position(1.0)) < 1e-9
    # the same task driven round by the paper's law arrives (θ* followed all the way, through the seam)
    ctrl = baselines.make("pose-following", env, profile=0.1)
    info = run(env, lambda obs: ctrl.predict(obs)[0])
    assert info["failure"] == "" and info["theta"] >= 1 - 1e-3 and info["t"] > 10.0
    assert env._batch.aux[0, K.A_THETA_STAR] > 0.99


@pytest.mark.slow  # a dense brute-force search
def test_the_contour_error_across_the_seam_is_the_distance_to_the_path_and_theta_star_is_unwrapped():
    env = make(reference=TRACK, tube_radius=0.5, dt=5e-3)
    p = TRACK.position(0.985) + np.array([0.0, 0.05, 0.1])  # just behind the start, across the seam
    _, info = env.reset(options={"p": p, "theta": 0.0})
    d, th = dense_distance(TRACK, p)
    assert abs(info["contour_error"] - d) < 1e-6
    ts = env._batch.aux[0, K.A_THETA_STAR]
    assert ts < 0 and abs((ts + 1.0) - th) < 1e-4  # θ* is −0.015…, the same point as 0.985
    # the search of the table wraps the same way, and without ``closed`` it cannot see across the seam
    t_w, d_w = closest(plant_of(env).table, p, 0.0, half_window=0.1, closed=True)
    t_o, d_o = closest(plant_of(env).table, p, 0.0, half_window=0.1)
    assert abs(float(d_w) - d) < 1e-6 and float(t_w) < 0 and float(d_o) > d + 0.05 and float(t_o) == 0.0


def test_theta_star_counts_laps_when_followed_round_a_closed_path():
    table = TRACK.table()
    th = np.linspace(0.0, 2.5, 5001)  # 2.5 laps, 1/2000 of a lap per step
    offset = np.array([0.0, 0.0, 0.02])
    ts = 0.0
    for t in th:
        p = TRACK.position(t - math.floor(t)) + offset
        ts_new, d = closest(table, p, ts, half_window=0.02, n_coarse=8, closed=True)
        ts = float(ts_new)
        assert abs(ts - t) < 2e-3 and float(d) < 0.021
    assert abs(ts - 2.5) < 1e-3


def test_a_far_start_behind_the_seam_arrives_once_its_body_is_on_the_path():
    """Study 2's closed curve, a random start 2.1 m off whose closest point lies behind θ0 across the seam and whose
    body passes within 0.1 m of another pass of the curve on its way: θ* is undefined (the contour error is the
    distance to the whole path) until the body is on the path near its own θ, and the episode arrives."""
    env = make(reference=SPATIAL, tube_radius=5.0, arrival_radius=0.1, dt=1e-3, max_time=60.0)
    ctrl = baselines.make("pose-following", env, profile="fast")
    obs, info = env.reset(seed=1000014, options={"random_start": {"radius": 3.0}})
    d, th = dense_distance(SPATIAL, env.state[:3])
    assert abs(info["contour_error"] - d) < 1e-6 and th > 0.9
    assert math.isnan(env._batch.aux[0, K.A_THETA_STAR])
    defined_at = None
    for k in range(100000):
        obs, _, term, trunc, info = env.step(ctrl.predict(obs)[0])
        ts = env._batch.aux[0, K.A_THETA_STAR]
        if defined_at is None and not math.isnan(ts):
            defined_at = k
            assert info["contour_error"] <= 0.1 and abs(ts - env.state[13]) < 0.05
        if term or trunc:
            break
    assert defined_at is not None and defined_at > 100
    assert info["failure"] == "" and info["theta"] >= 1 - 1e-3
