"""The MPC controllers (baselines.mpcc): the OCP's model against the env's integrator, a closed-loop episode,
the actuator limits, the failure fallback, determinism and the missing-extra message."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import baselines
import pf_gym  # noqa: F401  (registers the env)
from pf_gym.model.dynamics import NU, NX, integrate, make_state

#: saturated-track's plant (1.5 N / 0.08 N·m boxes) with a force norm limit that binds on the diagonals
ENV = dict(reference="track", dt=2e-3, substeps=1, max_time=90.0, force_limit=1.5, torque_limit=0.08, force_norm_limit=2.0)
ENV |= dict(tube_radius=0.3, arrival_radius=0.1)


def _need_extra():
    pytest.importorskip("casadi", reason='the optional extra "mpc" is not installed (pip install -e ".[mpc]")')
    pytest.importorskip("acados", reason='the optional extra "mpc" is not installed (pip install -e ".[mpc]")')


@pytest.fixture(scope="module")
def env():
    e = gym.make("pf_gym/PoseFollowing-v0", **ENV)
    yield e
    e.close()


@pytest.fixture(scope="module")
def episode(env):
    """1.5 s of mpcc from the seed's start: actions, observations, infos."""
    _need_extra()
    ctrl = baselines.make("mpcc", env, verbose=False)
    obs, _ = env.reset(seed=3)
    acts, obss, infos = [], [obs], []
    for _ in range(750):
        a, _ = ctrl.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        acts.append(a)
        obss.append(obs)
        infos.append(info)
        assert not (term or trunc)
    return ctrl, np.array(acts), np.array(obss), infos


def _random_state_input(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    x = make_state(
        rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), q, rng.normal(size=(n, 3)), rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    )
    return x, rng.normal(size=(n, NU))


def test_prediction_equals_the_env_rk4_step():
    """The OCP's integrator (CasADi) against pf_gym's compiled RK4 (eq. 4), with a non-diagonal inertia and gravity."""
    _need_extra()
    from baselines.mpcc import ocp

    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 3))
    J = 0.01 * np.eye(3) + 0.002 * (a @ a.T)
    mass, g = 1.3, np.array([0.0, 0.0, -9.81])
    par = np.zeros(ocp.NPAR)
    par[ocp.PAR_MASS], par[ocp.PAR_J : ocp.PAR_J + 9], par[ocp.PAR_JINV : ocp.PAR_JINV + 9] = (
        mass,
        J.ravel(),
        np.linalg.inv(J).ravel(),
    )
    par[ocp.PAR_G : ocp.PAR_G + 3] = g
    s = ocp.OcpStructure(N=20, horizon=1.0, rk_substeps=1, error_kind="cartesian")
    x, u = _random_state_input(rng, 8)
    # one env step (Δt = 2 ms): the same scheme, so equal to rounding
    step = ocp.step_function(s, 2e-3, 1)
    for xi, ui in zip(x, u):
        ours = np.array(step(xi, ui, par)).ravel()
        env_step = integrate(xi, ui, 2e-3, mass=mass, inertia=J, gravity=g)
        np.testing.assert_allclose(ours, env_step, rtol=0, atol=1e-12)
    # one shooting interval (50 ms, one RK4 step) against the env's 25 steps of 2 ms: RK4's O(h⁴) error
    xs, us, ps = (__import__("casadi").SX.sym(n, k) for n, k in (("x", ocp.NXA), ("u", NU), ("p", ocp.NPAR)))
    F = __import__("casadi").Function("F", [xs, us, ps], [ocp.discrete_dynamics(xs, us, ps, s)])
    for xi, ui in zip(x, 0.1 * u):
        xa = np.r_[xi, rng.normal(size=6)]
        ours = np.array(F(xa, ui, par)).ravel()
        fine = integrate(xi, ui, 0.05, mass=mass, inertia=J, gravity=g, substeps=25)
        np.testing.assert_allclose(ours[:NX], fine, atol=2e-5)
        np.testing.assert_array_equal(ours[NX:], ui[:6])  # u_prev⁺ = [f, τ]


def test_dq_log_translation_inverts_the_se3_left_jacobian():
    """``V(φ)⁻¹`` of the DQ errors times the closed form ``V(φ) = I + (1−cos t)/t² K + (t − sin t)/t³ K²`` is I."""
    _need_extra()
    import casadi as ca

    from baselines.mpcc import ocp

    rng = np.random.default_rng(1)
    phi = ca.SX.sym("phi", 3)
    Vinv = ca.Function("Vinv", [phi], [ocp.se3_left_jacobian_inv(phi)])
    for scale in (1e-5, 1e-2, 1.0, 2.5):
        v = scale * rng.normal(size=3)
        t = np.linalg.norm(v)
        K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        V = np.eye(3) + (1 - np.cos(t)) / t**2 * K + (t - np.sin(t)) / t**3 * K @ K
        np.testing.assert_allclose(np.array(Vinv(v)) @ V, np.eye(3), atol=1e-9)


def test_episode_makes_progress_and_stays_near_the_path(episode, env):
    ctrl, acts, obs, infos = episode
    theta = obs[:, 13]
    assert theta[-1] > 0.03  # 24 m track: > 0.7 m in 1.5 s from rest
    assert np.all(np.diff(theta) >= -1e-12)  # θ̇ ≥ 0 is a constraint
    contour = np.array([i["contour_error"] for i in infos])
    assert contour.max() < 0.1 * env.unwrapped.rules.tube_radius / 0.3
    stats = ctrl.episode_stats()
    assert stats["decisions"] == 150 and stats["solver_failures"] == 0
    assert set(stats) >= {"solve_time_ms_p50", "solve_time_ms_p99", "solve_time_ms_max", "solver_iterations_mean"}
    assert 0 < stats["solve_time_ms_p50"] <= stats["solve_time_ms_p99"] <= stats["solve_time_ms_max"]


def test_commanded_inputs_satisfy_box_and_norm_limits(episode, env):
    _, acts, _, infos = episode
    plant = env.unwrapped.plant
    assert np.all(np.abs(acts) <= plant.action_high)
    assert np.all(np.linalg.norm(acts[:, :3], axis=1) <= plant.force_norm_limit)
    assert not any(i["action_clipped"] for i in infos)
    # the box is reached: the constraint, not a timid cost, keeps the inputs inside
    assert np.max(np.abs(acts[:, :3])) > 0.999 * plant.force_limit


def test_failed_solve_is_counted_and_falls_back_to_the_shifted_plan(env):
    _need_extra()
    ctrl = baselines.make("mpcc", env, decision_period=25, verbose=False)  # one decision per shooting interval
    obs, _ = env.reset(seed=4)
    for _ in range(50):
        obs = env.step(ctrl.predict(obs)[0])[0]
    plan = ctrl._plan_u.copy()
    high = env.unwrapped.plant.action_high
    ctrl.solver.constraints_set(3, "lbu", high + 1.0)  # lbu > ubu: an infeasible QP
    a, _ = ctrl.predict(obs)
    assert ctrl.episode_stats()["solver_failures"] == 1
    np.testing.assert_array_equal(a, ctrl._project(plan[1]))  # the previous plan, one interval on
    ctrl.solver.constraints_set(3, "lbu", -high)
    for _ in range(60):
        obs, _, term, trunc, info = env.step(a)
        a, _ = ctrl.predict(obs)
    assert ctrl.episode_stats()["solver_failures"] == 1 and info["contour_error"] < 0.1


def test_same_seed_same_actions_bit_for_bit(env):
    _need_extra()
    runs = []
    for _ in range(2):
        ctrl = baselines.make("dq-mpcc", env, verbose=False)
        obs, _ = env.reset(seed=7)
        acts = []
        for _ in range(100):
            a, _ = ctrl.predict(obs)
            obs = env.step(a)[0]
            acts.append(a)
        runs.append(np.array(acts))
    assert runs[0].tobytes() == runs[1].tobytes()


def test_missing_extra_names_the_install_line(env, monkeypatch):
    monkeypatch.setitem(sys.modules, "acados", None)  # import acados -> ImportError
    with pytest.raises(ImportError, match=r'pip install -e "\.\[mpc\]"'):
        baselines.make("mpcc", env)


def test_bad_parameter_is_a_value_error_naming_it(env):
    with pytest.raises(ValueError, match="decision_period"):
        baselines.make("mpcc", env, decision_period=0)
    with pytest.raises(ValueError, match="w_contour"):
        baselines.make("dq-mpcc", env, w_contour=-1.0)


def test_env_without_tube_or_limits_that_bind_solves_without_failures():
    """The paper's default env (no tube, 100 N / 10 N·m boxes): the tube row must stay inactive and feasible."""
    _need_extra()
    env = gym.make("pf_gym/PoseFollowing-v0")
    ctrl = baselines.make("mpcc", env, verbose=False)
    obs, _ = env.reset(seed=0)
    for _ in range(100):
        obs, _, term, trunc, info = env.step(ctrl.predict(obs)[0])
    st = ctrl.episode_stats()
    assert st["solver_failures"] == 0 and st["decisions"] == 20
    assert obs[14] > 0 and info["position_error"] < 0.05


_BLAS_AFTER_MPC = """
import gymnasium as gym, numpy as np, baselines, pf_gym
env = gym.make("pf_gym/PoseFollowing-v0")
obs, _ = env.reset(seed=0)
ctrl = baselines.make("mpcc", env, verbose=False)
env.step(ctrl.predict(obs)[0])
import torch  # its matrix products call sgemm_, which qpOASES (in the acados wheel) also defines
a, b = np.random.default_rng(0).normal(size=(2, 16, 31)).astype(np.float32)
print(np.abs(torch.nn.functional.linear(torch.from_numpy(a), torch.from_numpy(b)).numpy() - a @ b.T).max())
"""


def test_the_solver_libraries_do_not_replace_another_librarys_blas():
    """acados's libraries are loaded before the generated solver; qpOASES among them exports ``sgemm_`` and
    ``dgemm_`` of its own. Loaded into the global namespace they took the place of torch's BLAS in the same
    process: a learned controller run after an MPC crashed with a segmentation fault. Now torch's products stay
    torch's (checked against numpy) and the process ends normally."""
    _need_extra()
    pytest.importorskip("torch")
    import subprocess

    r = subprocess.run([sys.executable, "-c", _BLAS_AFTER_MPC], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert float(r.stdout.split()[-1]) < 1e-4
