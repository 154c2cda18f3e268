"""The MPC controllers in the harness: a saved mpcc suite run is re-run bit for bit (``pf-gym rerun`` says match),
its rows carry the solver statistics, and the acados solver options are checked before any build."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import baselines
import pf_gym  # noqa: F401  (registers the env)


def _need_extra():
    pytest.importorskip("casadi", reason='the optional extra "mpc" is not installed (pip install -e ".[mpc]")')
    pytest.importorskip("acados", reason='the optional extra "mpc" is not installed (pip install -e ".[mpc]")')


@pytest.mark.slow  # the suite's time-optimal bound and three short mpcc runs: about 15 s on an idle 2-core machine
def test_an_mpcc_suite_run_reruns_bit_for_bit(tmp_path):
    """0.3 s of saturated-track (two seeds, 30 decisions each) through the suite, then ``pf-gym rerun`` on the record;
    and the comparison can fail: a record whose contour weight was edited does not match its re-run."""
    _need_extra()
    import json

    from pf_gym.bench.run.rerun import rerun_run
    from pf_gym.bench.suite.compare import run_suite
    from pf_gym.cli import main

    out = tmp_path / "suite"
    res = run_suite(["saturated-track"], ["mpcc"], seeds=2, max_time=0.3, out=out, figures=False, progress=False)
    rows = res.tasks[0].run.rows
    assert len(rows) == 2 and {r["seed"] for r in rows} == {1000000, 1000001}
    for r in rows:
        assert r["decisions"] == 30 and r["solver_failures"] == 0 and r["clip_fraction"] == 0.0
        assert 0 < r["solve_time_ms_p50"] <= r["solve_time_ms_p99"] <= r["solve_time_ms_max"]
    report = rerun_run(out / "saturated-track" / "results.json")
    assert report.match and report.compared == 2, report.text()
    # the command line says it, too
    assert main(["rerun", str(out / "saturated-track")]) == 0
    doc = json.loads((out / "saturated-track" / "results.json").read_text(encoding="utf-8"))
    (variant,) = doc["scenario"]["variants"]
    variant["params"] = {**variant.get("params", {}), "w_contour": 20.0}  # the run was made at the default 2000
    doc["rows"] = doc["rows"][:1]
    edited = rerun_run(doc, allow_changed=True)
    assert edited.compared == 1 and not edited.match
    assert {d[4] for d in edited.differences} >= {"rms_contour_error"}, edited.text()


def test_solver_options_are_checked_before_any_build():
    _need_extra()
    env = gym.make("pf_gym/PoseFollowing-v0")
    with pytest.raises(ValueError, match=r"solver_options has unknown names \['qp_solver_cond_n'\]"):
        baselines.make("mpcc", env, solver_options={"qp_solver_cond_n": 2})


def test_commanded_torque_stays_inside_its_norm_limit():
    """A torque norm limit below the box diagonal (0.1 N·m against 0.08·√3): the commanded ‖τ‖ never exceeds it."""
    _need_extra()
    env = gym.make(
        "pf_gym/PoseFollowing-v0", reference="track", force_limit=1.5, torque_limit=0.08, torque_norm_limit=0.1, tube_radius=0.3
    )
    ctrl = baselines.make("mpcc", env, w_attitude=1e4, verbose=False)
    obs, _ = env.reset(seed=0, options={"random_start": {"radius": 0.01, "max_angle": 1.5, "theta": [0.0, 0.0]}})
    taus = []
    for _ in range(200):
        a, _ = ctrl.predict(obs)
        taus.append(np.linalg.norm(a[3:6]))
        obs, _, term, trunc, info = env.step(a)
        assert not info["action_clipped"]
    assert max(taus) <= 0.1 and max(taus) > 0.09  # the limit is reached, and respected
