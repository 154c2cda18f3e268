"""The design checks of ``pf-gym reproduce`` catch wrong controllers that the paper's six claims let through.

Each known break is built as a test double: the independent numpy implementation of the paper's
law with one switch turned (``tests/baselines/_paper_law.py``; checked equal to the compiled law first), or a
subclass of a compiled controller whose parameter record is altered after construction. Every
break must fail at least one check, the same checks must pass for the real controllers, and for
the unbroken double. Durations are shortened (the same checks run).
"""

from __future__ import annotations

import os
import sys

import numpy as np

try:
    import pytest
except ImportError:  # `python tests/baselines/test_mutations.py` prints its table without pytest

    class _Marks:
        def __getattr__(self, name):
            return lambda *args, **kw: lambda f: f

    class pytest:  # noqa: N801 - stands in for the module's decorators only
        mark = _Marks()


sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # _paper_law, when run as a script
from _paper_law import BREAKS, NumpyPoseFollowing, broken

import baselines
from baselines import PoseFollowing, PoseFollowingLocal, PoseTracking
from pf_gym.bench.paper.checks import check_error_dynamics, check_tracking_convergence, design_checks
from pf_gym.bench.run.scenario import load_scenario
from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.model.dynamics import make_state

SHORT = {"error_dynamics": {"duration": 0.1}}


def states(env, n=24, seed=0):
    rng = np.random.default_rng(seed)
    ref = env.config.reference
    th = rng.uniform(0.1, 0.9, n)
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = ref.position(th) + 0.5 * rng.standard_normal((n, 3))
    return make_state(p, rng.standard_normal((n, 3)), q, rng.standard_normal((n, 3)), th, rng.uniform(0.02, 0.3, n))


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"lookahead": 0.5},
        {"profile": "sinusoidal", "kp": (2.0, 3.0), "kv": (4.0, 5.0)},
        {"profile": "medium", "k_theta": 2.0},
    ],
)
@pytest.mark.parametrize("gravity", [None, 9.81], ids=["no-gravity", "gravity"])
def test_the_numpy_double_is_the_compiled_law(params, gravity):
    """Written from the equations, not from the kernel: equal to it to round-off on the anisotropic plant."""
    sc = load_scenario("anisotropic-stability")
    env = PoseFollowingEnv(**{**sc.env_kwargs(sc.variant("pose-following")), "gravity": gravity})
    x = states(env)
    a = baselines.make("pose-following", env, **params).predict(x)[0]
    b = NumpyPoseFollowing(env, **params).predict(x)[0]
    assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    for switches in BREAKS.values():  # every switch changes the action on these states (gravity's: with gravity on)
        if "gravity_sign" in switches and gravity is None:
            continue
        c = NumpyPoseFollowing(env, **params, **switches).predict(x)[0]
        assert np.abs(c - a).max() > 1e-3 * np.abs(a).max(), switches


# --------------------------------------------------------------------------- compiled doubles
class _Altered:
    """Mixin: alter the compiled law's parameter record after the real constructor ran (a broken port)."""

    alter = staticmethod(lambda prm: None)

    def __init__(self, env, **params):
        super().__init__(env, **params)
        self.alter(self._prm[0])


def _iso(c):
    j = np.trace(c["J"]) / 3.0 * np.eye(3)
    c["J"], c["Jinv"] = j, np.linalg.inv(j)


def _log_factor(f):
    def alter(c):
        c["kp"][5:8] *= f  # −2 k̂p ⊙ ln q̂_e with the translational part ½ p_e scaled by f

    return alter


def _no_lambda(c):
    c["lambda_switch"] = False


COMPILED_ALTERATIONS = {
    "isotropic J assumed": _iso,
    "log translation × 2": _log_factor(2.0),
    "log translation × ½": _log_factor(0.5),
    "λ ignored": _no_lambda,
}


def altered(base, name):
    return type(f"{base.__name__}[{name}]", (_Altered, base), {"alter": staticmethod(COMPILED_ALTERATIONS[name])})


# --------------------------------------------------------------------------- the breaks fail
def test_the_unbroken_double_passes_the_error_dynamics_check():
    row = check_error_dynamics(broken(), settings=SHORT["error_dynamics"])
    assert row["passed"], row["evidence"]
    assert "with gravity [0.0, 0.0, -9.81]" in row["evidence"]  # the check ran with gravity on too


def test_a_wrong_gravity_sign_is_seen_only_with_gravity_on():
    """Without gravity the flipped feedforward is the right law (no check could see it); with gravity it fails."""
    flipped = broken(**BREAKS["gravity feedforward sign flipped"])
    off = check_error_dynamics(flipped, settings={**SHORT["error_dynamics"], "gravity": None})
    on = check_error_dynamics(flipped, settings=SHORT["error_dynamics"])
    assert off["passed"] and not on["passed"], (off["evidence"], on["evidence"])
    assert "with gravity" in on["summary"]


@pytest.mark.parametrize("name", list(BREAKS))
def test_each_break_of_the_papers_law_fails_a_design_check(name):
    rows = design_checks({"pose-following": broken(**BREAKS[name])}, SHORT, only={"D1"})
    assert [r["id"] for r in rows] == ["D1"]
    assert rows[0]["passed"] is False, rows[0]["evidence"]
    assert float(rows[0]["summary"].split()[1]) > 100 * 5e-5  # far beyond the threshold, not a marginal miss


@pytest.mark.parametrize("name", list(COMPILED_ALTERATIONS))
@pytest.mark.parametrize(
    "base, role, cid", [(PoseFollowing, "pose-following", "D1"), (PoseFollowingLocal, "pose-following-local", "D2")]
)
def test_each_break_of_a_compiled_law_fails_a_design_check(name, base, role, cid):
    (row,) = design_checks({role: altered(base, name)}, SHORT, only={cid})
    assert row["passed"] is False, row["evidence"]


class WeakTracking(PoseTracking):
    """A weakened baseline: its gains set to 1 whatever it is asked for."""

    def __init__(self, env, kp=3.0, kv=3.0, **params):
        super().__init__(env, kp=1.0, kv=1.0, **params)


class StiffTracking(PoseTracking):
    """k_p = 4 instead of 3: the same decay rate k_v/2 = 1.5 /s, other poles (s = −1.5 ± 1.32i)."""

    def __init__(self, env, kp=3.0, kv=3.0, **params):
        super().__init__(env, kp=4.0, kv=kv, **params)


@pytest.mark.parametrize("factory", [WeakTracking, StiffTracking])
def test_a_mistuned_tracking_baseline_fails_its_designed_convergence(factory):
    row = check_tracking_convergence(factory)
    assert row["passed"] is False, row["evidence"]


def test_the_weakened_baseline_is_seen_through_its_rate():
    """Gains 1 design the rate 0.5 /s; the check compares with the declared gains' 1.5 /s."""
    row = check_tracking_convergence(WeakTracking)
    words = row["summary"].split()
    assert words[:2] == ["decay", "rate"] and abs(float(words[2]) - 0.5) < 0.03 and "designed 1.500" in row["summary"]


# --------------------------------------------------------------------------- the real controllers pass
def test_the_real_controllers_pass_every_design_check():
    rows = design_checks()
    assert [r["id"] for r in rows] == ["D1", "D2", "D3", "D4", "D5", "D6"]
    bad = [(r["id"], r["evidence"]) for r in rows if r["passed"] is False]
    assert not bad
    assert all(r["passed"] is True for r in rows if r["id"] != "D6")  # D6 needs the harness's invariant metrics
    assert all(r["tests"] == "controller" for r in rows)
    d4 = next(r for r in rows if r["id"] == "D4")
    assert "paper's law +9.3%" in d4["summary"]  # the documented origin sensitivity (README)


def test_the_checks_take_factories_by_name_or_callable_and_reject_bad_ones():
    by_name = check_tracking_convergence("pose-tracking")
    by_class = check_tracking_convergence(PoseTracking)
    assert by_name["passed"] and by_name["evidence"] == by_class["evidence"]
    with pytest.raises(ValueError, match="unknown controller role"):
        design_checks({"pose-folowing": PoseFollowing})
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        design_checks({"pose-following": "nope"})
    with pytest.raises(ValueError, match="factory"):
        design_checks({"pose-following": 3.0})


def test_bad_settings_raise_before_any_check_runs_and_a_broken_factory_fails_only_its_check():
    with pytest.raises(ValueError, match=r"'error_dynamics': unknown key\(s\) \['durration'\]"):
        design_checks(settings={"error_dynamics": {"durration": 1.0}})
    with pytest.raises(ValueError, match=r"unknown check name\(s\) \['errors'\]"):
        design_checks(settings={"errors": {}})
    with pytest.raises(ValueError, match=r"unknown check id\(s\) \['D9'\]"):
        design_checks(only={"D9"})

    def boom(env, **params):
        raise RuntimeError("cannot build")

    rows = design_checks({"pose-tracking": boom}, only={"D3", "D1"}, settings=SHORT)
    assert [(r["id"], r["passed"]) for r in rows] == [("D1", True), ("D3", False)]
    assert "RuntimeError: cannot build" in rows[1]["evidence"]


# the mutation table at the durations `pf-gym reproduce` uses: python tests/baselines/test_mutations.py
if __name__ == "__main__":
    doubles = {f"{name} (numpy)": ("pose-following", broken(**sw)) for name, sw in BREAKS.items()}
    doubles.update({f"{name} (compiled)": ("pose-following", altered(PoseFollowing, name)) for name in COMPILED_ALTERATIONS})
    doubles.update(
        {f"{name} (local law)": ("pose-following-local", altered(PoseFollowingLocal, name)) for name in COMPILED_ALTERATIONS}
    )
    doubles.update({"tracking gains 1": ("pose-tracking", WeakTracking), "tracking k_p = 4": ("pose-tracking", StiffTracking)})
    doubles["none (the real controllers)"] = (None, None)
    print("| break | failed checks | summary |\n|---|---|---|")
    for label, (role, factory) in doubles.items():
        rows = design_checks({role: factory} if role else None, only=None if role is None else {"D1", "D2", "D3"})
        failed = [r["id"] for r in rows if r["passed"] is False]
        print(
            f"| {label} | {', '.join(failed) or 'none'} | "
            + "; ".join(f"{r['id']}: {r['summary']}" for r in rows if r["id"] in failed or not failed)
            + " |"
        )
