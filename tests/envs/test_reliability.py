"""Faults that used to give unrelated exceptions, silent NaNs, lost bookkeeping or endless episodes.

Each test's docstring says what happened before (on the code this module was
written against) and asserts what happens now: a ``ValueError`` naming the
input before any work, a finite observation, an untouched env, or
``ResetNeeded``.
"""

from __future__ import annotations

import tracemalloc

import gymnasium as gym
import numba as nb
import numpy as np
import pytest

import baselines
import pf_gym  # noqa: F401
from pf_gym.envs import kernel as K
from pf_gym.envs import simulator
from pf_gym.envs.config import MAX_EPISODE_STEPS, TaskConfig, observation_bounds
from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.envs.simulator import Batch, estimated_bytes
from pf_gym.envs.vector import PoseFollowingVectorEnv
from pf_gym.model.dynamics import MAX_SUBSTEPS, THETA, X_P, X_V, X_W, P, integrate

ENV_ID = "pf_gym/PoseFollowing-v0"
LINE = dict(reference="line", table_nodes=65)


def _raises(fn, *words):
    with pytest.raises(ValueError) as e:
        fn()
    for w in words:
        assert w in str(e.value), f"{w!r} not in: {e.value}"
    return str(e.value)


# --- max_time / dt overflow; substeps ----------------------------------------------------------
@pytest.mark.parametrize(
    "kw, words",
    [
        (dict(dt=5e-324), ["dt", "1e-09"]),  # subnormal dt: max_time/dt = inf
        (dict(max_time=1e308), ["max_time", "1e+09"]),
        (dict(dt=1e-9, max_time=120.0), ["max_time / dt", "1e+08"]),  # 1.2e11 periods
        (dict(timing_law=5e-324), ["timing_law"]),  # θ̇ = 1/T = inf
        (dict(theta_ddot_limit=1e308), ["theta_ddot_limit"]),  # observation bounds ∝ θ̈_max·max_time² = inf
        (dict(max_speed=1e308), ["max_speed"]),
        (dict(substeps=2**63), ["substeps", "1000000"]),  # the state silently stopped moving
        (dict(substeps=2**64), ["substeps"]),  # a numba typing error at reset
    ],
)
def test_time_step_and_limit_overflows_are_refused_naming_the_input(kw, words):
    """``max_time / dt`` used to raise ``OverflowError: cannot convert float infinity to integer``
    (subnormal ``dt``, ``max_time = 1e308``); 2**63 substeps let the state silently stand still,
    2**64 a numba typing error at reset; a huge ``theta_ddot_limit`` gave infinite observation bounds."""
    _raises(lambda: PoseFollowingEnv(**LINE, **kw), *words)


def test_episode_step_bound_is_inclusive_and_the_clock_is_exact_up_to_it():
    """``MAX_EPISODE_STEPS`` periods are accepted, one more is not; and up to that many periods
    the accumulated clock ``t += dt`` stays within half a period of ``N·dt``, the slack of
    ``t_truncate``, so truncation happens after exactly ``⌈max_time/dt⌉`` steps (at 10× the bound
    the rounding reaches several periods)."""
    dt = 1e-6
    env = PoseFollowingEnv(**LINE, dt=dt, max_time=MAX_EPISODE_STEPS * dt)
    assert round(env.config.max_time / dt) == MAX_EPISODE_STEPS
    _raises(lambda: PoseFollowingEnv(**LINE, dt=dt, max_time=1.01 * MAX_EPISODE_STEPS * dt), "max_time / dt")

    @nb.njit(cache=False)
    def clock(dt, n):
        t = 0.0
        for _ in range(n):
            t += dt
        return t

    for dt in (1e-3, 3e-3, 0.1, 7e-5):
        err = abs(clock(dt, MAX_EPISODE_STEPS) - MAX_EPISODE_STEPS * dt) / dt
        assert err < 0.5, (dt, err)


def test_the_most_substeps_still_integrate_exactly():
    """At the bound the state moves as it must: a constant force gives ``p = f dt² / (2m)``
    exactly under RK4 (before: at 2**63 substeps the state did not move at all)."""
    env = PoseFollowingEnv(reference="line", substeps=MAX_SUBSTEPS, dt=1e-3, mass=2.0, max_time=1.0)
    env.reset(seed=0)
    p0 = env.state[P]
    env.step(np.array([4.0, 0, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(env.state[P] - p0, [0.5 * 2.0 * 1e-6, 0, 0], rtol=1e-6, atol=1e-15)
    _raises(lambda: integrate(np.zeros(15), np.zeros(7), 0.1, substeps=2**64), "substeps")
    _raises(lambda: integrate(np.zeros(15), np.zeros(7), 0.1, substeps=1.5), "substeps")  # was truncated to 1


def test_theta_policy_decision_period_is_bounded():
    """A ``decision_period`` of 1e308 raised ``OverflowError`` (``decision_period / dt``);
    the string ``"0.03"`` was accepted."""
    _raises(lambda: gym.make("pf_gym/ThetaPolicy-v0", disturbances=(), decision_period=1e308), "decision_period", "1e+08")
    _raises(lambda: gym.make("pf_gym/ThetaPolicy-v0", disturbances=(), decision_period="0.03"), "decision_period")


# --- vector env: rejected resets and autoreset options ----------------------------------------
def _snapshot(venv):
    return (
        venv.state,
        venv.time,
        venv._steps.copy(),
        [g.bit_generator.state for g in venv.np_random],
        venv.np_random_seed,
    )


def _same(a, b):
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])
    assert a[3] == b[3] and a[4] == b[4]


@pytest.mark.parametrize("masked", [False, True])
def test_a_rejected_vector_reset_leaves_every_body_untouched(masked):
    """A reset rejected for body k used to have reseeded the generators (a ``seed`` given) and
    drawn from those of bodies 0…k−1; now states, clocks, step counts, generators and seeds are
    as before, and the env continues exactly like a twin that never saw the bad call."""
    kw = dict(LINE, disturbances=[{"type": "wrench_noise", "force_std": 0.1}], max_time=1.0)
    a, b = PoseFollowingVectorEnv(4, **kw), PoseFollowingVectorEnv(4, **kw)
    for v in (a, b):
        v.reset(seed=3, options={"random_start": {"radius": 0.2}})
        for _ in range(5):
            v.step(np.zeros((4, 7)))
    before = _snapshot(a)
    bad = [{"random_start": True}, {"random_start": True}, {"theta": 7.0}, None]
    options = {"reset_mask": np.array([True, True, True, False])} if masked else None
    if masked:
        bad = {"theta": np.array([0.1, 0.2, 7.0, 0.3]), "reset_mask": options["reset_mask"]}
    _raises(lambda: a.reset(seed=99, options=bad), "theta")
    _same(_snapshot(a), before)
    for _ in range(5):
        oa, ra, *_ = a.step(np.ones((4, 7)))
        ob, rb, *_ = b.step(np.ones((4, 7)))
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(a.reset()[0], b.reset()[0])  # the generators' streams continue alike


def test_a_rejected_single_env_reset_keeps_its_generator():
    """``reset(seed=5, options=bad)`` used to leave the env reseeded with 5 (and the draws made);
    now the next unseeded reset starts where it would have without the bad call."""
    a, b = PoseFollowingEnv(**LINE), PoseFollowingEnv(**LINE)
    for e in (a, b):
        e.reset(seed=1, options={"random_start": {"radius": 0.3}})
    _raises(lambda: a.reset(seed=5, options={"random_start": {"radius": 0.3}, "theta": 3.0}), "theta")
    oa, _ = a.reset(options={"random_start": {"radius": 0.3}})
    ob, _ = b.reset(options={"random_start": {"radius": 0.3}})
    np.testing.assert_array_equal(oa, ob)


@pytest.mark.parametrize(
    "options, words",
    [
        ({"theta": 2.0}, ["autoreset_options", "theta"]),
        ([None, None, {"v": (1e4, 0, 0)}, None], ["autoreset_options (body 2)", "'v'"]),
        ({"random_start": {"radius": 5.0}}, ["autoreset_options", "radius", "max_position_error"]),
        ({"random_start": {"radiu": 1.0}}, ["autoreset_options", "radiu"]),
        ({"p": "origin"}, ["autoreset_options", "'p'"]),
        ({"random_start": {"radius": 1.9, "theta": (0.0, 0.1)}, "theta": 1.0}, ["autoreset_options", "'p'", "limit"]),
    ],
)
def test_invalid_autoreset_options_are_refused_at_construction(options, words):
    """Invalid ``autoreset_options`` used to be accepted; at the first autoreset every ``step()``
    raised, for ever, while the other bodies kept advancing."""
    _raises(lambda: PoseFollowingVectorEnv(4, **LINE, max_position_error=2.0, autoreset_options=options), *words)


def test_random_autoresets_never_fail_within_the_bounded_radius():
    """A random start's radius up to ``max_position_error`` (and ``tube_radius``, less the table's
    tolerance) always gives a valid start: twenty autoresets per body with the largest radius
    accepted never raise (before, a radius above the limits was accepted and draws failed at random)."""
    kw = dict(LINE, dt=1e-2, max_time=0.05, max_position_error=0.5, tube_radius=0.5)
    radius = 0.5 - 2 * TaskConfig(**kw).table.position_tolerance
    _raises(lambda: PoseFollowingVectorEnv(8, **kw, autoreset_options={"random_start": {"radius": 0.5}}), "radius")
    venv = PoseFollowingVectorEnv(8, **kw, autoreset_options={"random_start": {"radius": radius}})
    venv.reset(seed=0, options={"random_start": {"radius": radius}})
    ends = 0
    for _ in range(120):
        _, _, term, trunc, _ = venv.step(np.zeros((8, 7)))
        ends += int(np.sum(term | trunc))
    assert ends >= 8 * 19
    _raises(lambda: PoseFollowingEnv(**LINE, tube_radius=0.1).reset(options={"random_start": {"radius": 0.2}}), "tube_radius")


def test_an_autoreset_that_fails_anyway_stops_the_env_instead_of_stepping_on():
    """Should an automatic reset fail after all (options swapped after construction here), the
    step raises ``ResetNeeded`` and later steps do not advance the other bodies (before, every
    step raised while the bodies kept advancing)."""
    venv = PoseFollowingVectorEnv(2, **LINE, dt=1e-2, max_time=0.02)
    venv.reset(seed=0, options={"theta": np.array([0.1, 0.2])})
    venv._autoreset_options = [{"theta": 5.0}, {"theta": 5.0}]
    venv.step(np.zeros((2, 7)))
    venv.step(np.zeros((2, 7)))  # truncated: the next step autoresets
    with pytest.raises(gym.error.ResetNeeded, match="automatic reset"):
        venv.step(np.zeros((2, 7)))
    state = venv.state
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((2, 7)))
    np.testing.assert_array_equal(venv.state, state)


# --- num_envs ------------------------------------------------------------------------------------
def test_enormous_num_envs_is_refused_up_front_naming_it():
    """``num_envs = 10**12`` used to be an empty ``MemoryError`` (or an OOM kill); now a
    ``ValueError`` naming ``num_envs`` and how many bodies fit, before any allocation."""
    msg = _raises(lambda: PoseFollowingVectorEnv(10**12, **LINE), "num_envs = 1000000000000", "bodies fit")
    assert "GiB" in msg


def test_num_envs_limit_follows_the_available_memory(monkeypatch):
    """With 4 MB available, a thousand bodies (~3.6 kB each) fit and two thousand do not."""
    monkeypatch.setattr(simulator, "available_memory", lambda: 4_000_000)
    PoseFollowingVectorEnv(1000, **LINE)
    _raises(lambda: PoseFollowingVectorEnv(2000, **LINE), "num_envs = 2000")


def test_memory_estimate_matches_what_a_stepping_vector_env_allocates():
    """The estimate per body is within 25 % of the traced peak allocation per body (slope between
    two sizes, so the shared table and compiled code cancel)."""
    cfg = TaskConfig(**LINE)
    PoseFollowingVectorEnv(8, **LINE).reset(seed=0)  # compile outside the measurement
    peaks = {}
    for n in (500, 1500):
        tracemalloc.start()
        venv = PoseFollowingVectorEnv(n, **LINE)
        venv.reset(seed=0)
        for _ in range(3):
            venv.step(np.zeros((n, 7)))
        peaks[n] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        del venv
    measured = (peaks[1500] - peaks[500]) / 1000
    assert 0.75 < estimated_bytes(cfg, 1) / measured < 1.25, (estimated_bytes(cfg, 1), measured)


# --- no NaN observation -------------------------------------------------------------------------
def test_random_start_radius_beyond_the_limits_is_refused():
    """A ``random_start`` radius of 1e308 used to give an infinite or NaN start that the
    start-limit check let through (``NaN > limit`` is false), hence NaN observations (on "sine"
    with seeds 0, 4, 6)."""
    env = PoseFollowingEnv(reference="sine")
    for seed in range(7):
        _raises(lambda s=seed: env.reset(seed=s, options={"random_start": {"radius": 1e308}}), "random_start['radius']")


def test_enormous_observation_noise_is_refused_and_the_largest_accepted_stays_finite():
    """Observation noise with std 1e200 used to make every observation NaN; now std is at most
    ``MAX_STD`` (1e6), and with every noise at that bound the observations stay finite and inside
    the observation space."""
    _raises(lambda: PoseFollowingEnv(**LINE, disturbances=[{"type": "observation_noise", "position_std": 1e200}]), "position_std")
    big = {"type": "observation_noise", **{f"{k}_std": 1e6 for k in ("position", "velocity", "attitude", "angular_velocity")}}
    env = PoseFollowingEnv(**LINE, disturbances=[big, {"type": "wrench_noise", "force_std": 1e6, "torque_std": 1e6}])
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        obs, _, term, trunc, _ = env.step(np.zeros(7))
        if term or trunc:
            obs, _ = env.reset()


def _extreme_state(x):
    """A finite state whose twist error is ``inf − inf`` = NaN: ``p × ω_w`` with all entries 1e300."""
    x = x.copy()
    x[X_P : X_P + 3] = 1e300
    x[X_V : X_V + 3] = 1e300
    x[X_W : X_W + 3] = 1e300
    return x


def test_kernel_clip_maps_nan_to_the_upper_bound_at_reset_and_step():
    """The clip compared a NaN with both bounds, found neither true and let it through; now a
    NaN entry becomes ``obs_high`` and ±inf the nearer bound (checked against numpy's clip of
    the raw, unclipped observation)."""
    cfg = TaskConfig(**LINE)
    low, high = observation_bounds(cfg)
    b = Batch(cfg, 1)
    b.reset_rows([0], [np.random.default_rng(0)], [None])
    b.x[0] = _extreme_state(b.x[0])
    raw = np.zeros(K.OBS_DIM)
    r = cfg.table.evaluate(float(b.x[0, THETA]))
    K.observe_row(b.x[0], 0.0, r, raw, np.zeros(K.NAUX), np.zeros(12))
    assert np.isnan(raw).any()  # the case the clip must handle
    want = np.where(np.isnan(raw), high, np.clip(raw, low, high))
    K.reset_batch(b.bodies, np.array([0]), cfg.table.data, b.step_cfg)
    np.testing.assert_array_equal(b.obs[0], want)
    b.x[0] = _extreme_state(b.x[0])
    b.step(np.zeros((1, 7)))  # diverges: the last finite (extreme) state is kept and observed
    assert np.all(np.isfinite(b.obs[0])) and np.all((low <= b.obs[0]) & (b.obs[0] <= high))
    assert K.FAILURES[int(b.aux[0, K.A_FAIL])] != ""


# --- controllers never return non-finite actions ------------------------------------------------
@pytest.fixture(scope="module")
def line_env():
    env = PoseFollowingEnv(**LINE)
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("name", ["pose-following", "decoupled-pd"])
@pytest.mark.parametrize("index, value", [(14, 1e200), (0, 1e308), (3, 1e308)])
def test_controllers_raise_instead_of_returning_non_finite_actions(line_env, name, index, value):
    """An observation with θ̇ = 1e200 (or ‖p‖, ‖ṗ‖ near the float range) used to give NaN or
    infinite forces and torques silently."""
    obs = line_env.reset(seed=0)[0]
    obs[index] = value
    ctrl = baselines.make(name, line_env)
    _raises(lambda: ctrl.predict(obs), "non-finite action", type(ctrl).__name__, "row 0")
    _raises(lambda: ctrl.predict(np.stack([line_env.reset(seed=0)[0], obs])), "row 1")  # a batch names the row


@pytest.mark.parametrize(
    "params, words",
    [
        (dict(theta_law=lambda x: float("nan")), ["theta_law", "non-finite"]),
        (dict(theta_law=lambda x: "fast"), ["theta_law", "'fast'"]),
        (dict(profile=baselines.CallableProfile(np.sin, derivative=lambda th: th * np.nan)), ["profile", "non-finite"]),
        (dict(kp=1e308), ["non-finite action"]),
    ],
)
def test_a_law_or_gain_giving_nan_is_named(line_env, params, words):
    """A θ-law returning NaN used to give a NaN θ̈ (and NaN forces) silently; a θ-law returning a
    string raised numpy's 'could not convert string to float'."""
    obs = line_env.reset(seed=0, options={"p": (0.0, 0.1, 0.0)})[0]
    _raises(lambda: baselines.make("pose-following", line_env, **params).predict(obs), *words)


# --- stepping after the episode end --------------------------------------------------------------
def _run_to_end(env, action):
    for _ in range(1000):
        *_, term, trunc, _ = env.step(action)
        if term or trunc:
            return term, trunc
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("how", ["terminated", "truncated"])
def test_stepping_after_the_episode_end_raises_reset_needed(how):
    """Stepping after termination or truncation used to go on silently (θ ran to 5·10⁶ on a
    [0, 1] path); now ``ResetNeeded`` until ``reset()``, also through ``gym.make``'s wrappers."""
    env = gym.make(ENV_ID, **LINE, dt=1e-2, max_time=0.05)
    options = {"theta": 1.0 - 1e-4} if how == "terminated" else None
    env.reset(seed=0, options=options)
    term, trunc = _run_to_end(env, np.zeros(7))
    assert (term, trunc) == ((True, False) if how == "terminated" else (False, True))
    with pytest.raises(gym.error.ResetNeeded, match="ended"):
        env.step(np.zeros(7))
    env.reset(seed=0)
    env.step(np.zeros(7))  # usable again


def test_theta_policy_raises_reset_needed_after_the_episode_end():
    """ThetaPolicy-v0 used to keep stepping its inner env after the end."""
    env = gym.make("pf_gym/ThetaPolicy-v0", disturbances=(), reference="line", max_time=0.3, random_start=False)
    env.reset(seed=0)
    _run_to_end(env, np.zeros(1, dtype=np.float32))
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(1, dtype=np.float32))
