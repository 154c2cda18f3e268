"""A sweep of wrong-typed input over the public surface: every error names the culprit, nothing is coerced.

Each argument of the env, its resets and steps, the vector env, the
controllers, the disturbance specs, the references and the integrator gets
every value of :data:`HOSTILE` (strings, numeric strings, booleans, complex
numbers, dicts, ragged lists, objects, ``None``, NaN, inf) that is not valid
for it. Each must be a ``ValueError`` (``TypeError`` where noted) whose message
names the argument and shows what was given -- never numpy's or Python's
conversion error -- and a rejected call leaves the env as it was.

Before, about twenty of these failed: inertia as a string, a dict, a ragged
list or complex numbers raised ``could not convert``/``float() argument``
errors; ragged and string actions and observations, numpy's "inhomogeneous
shape"; a disturbance ``type`` that is not a string, ``unhashable type``;
``up``/``center``/``n_steps`` of the references, ``int()``/``float()`` errors; and
numeric strings, booleans and complex numbers were silently accepted as actions,
reset values, observations, inertia, ``lookahead``, ``decision_period``,
``closed`` and θ (a complex value losing its imaginary part with a warning).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import warnings

import numpy as np
import pytest

import baselines
import pf_gym  # noqa: F401
from pf_gym.envs.config import OPTIONAL_LIMITS, TaskConfig
from pf_gym.envs.pose_following import PoseFollowingEnv
from pf_gym.envs.vector import PoseFollowingVectorEnv
from pf_gym.model import disturbances as D
from pf_gym.model import references as R
from pf_gym.model.dynamics import integrate

HOSTILE = {
    "string": "abc",
    "numeric string": "1",
    "bytes": b"1",
    "dict": {"a": 1},
    "ragged list": [[1, 2], [3]],
    "complex": 1 + 2j,
    "complex list": [1 + 1j, 1, 1],
    "boolean": True,
    "boolean list": [True, True, True],
    "string list": ["1", "2", "3"],
    "object": object(),
    "None": None,
    "NaN": math.nan,
    "inf": math.inf,
}
#: messages of conversions that escaped a validator (they never name the argument)
LEAKS = ("could not convert", "setting an array element", "argument must be", "unhashable", "invalid literal", "cannot convert")
LINE = dict(reference="line", table_nodes=65)


def _check(fn, culprit: str, label: str, exc=ValueError) -> str | None:
    """``None`` if ``fn()`` raises ``exc`` naming ``culprit``; else what went wrong (collected, not raised)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a ComplexWarning or RuntimeWarning is a coercion, not a check
            fn()
    except exc as e:
        msg = str(e)
        if culprit not in msg:
            return f"{label}: message does not name {culprit!r}: {msg}"
        if any(leak in msg for leak in LEAKS):
            return f"{label}: a conversion error leaked: {msg}"
        return None
    except Exception as e:  # noqa: BLE001 - the point is to report any other exception
        return f"{label}: {type(e).__name__}: {e}"
    return f"{label}: accepted"


def _assert_all(problems):
    problems = [p for p in problems if p is not None]
    assert not problems, "\n".join(problems)


# --- the env's keywords ---------------------------------------------------------------------
#: keywords for which None is a valid value
NONE_OK = {"timing_law", "table_nodes", "gravity", "reward_weights", "disturbances", "pace", *OPTIONAL_LIMITS}


@pytest.mark.parametrize("keyword", TaskConfig.keywords())
def test_every_env_keyword_refuses_wrong_types_naming_itself(keyword):
    problems = []
    for label, value in HOSTILE.items():
        if value is None and keyword in NONE_OK:
            continue
        problems.append(_check(lambda v=value: PoseFollowingEnv(**{**LINE, keyword: v}), keyword, f"{keyword}={label}"))
    _assert_all(problems)


# --- reset options and actions ----------------------------------------------------------------
@pytest.fixture(scope="module")
def env():
    return PoseFollowingEnv(**LINE, max_time=5.0)


@pytest.mark.parametrize("option", ["p", "v", "q", "w", "theta", "theta_dot", "random_start"])
def test_reset_options_refuse_wrong_types_and_leave_the_env_as_it_was(env, option):
    env.reset(seed=0, options={"random_start": {"radius": 0.2}})
    env.step(np.ones(7))
    state, t = env.state, env.time
    problems = []
    for label, value in HOSTILE.items():
        if value is None or (option == "random_start" and value is True):
            continue  # None: the default; random_start=True: the default random start
        culprit = "random_start" if option == "random_start" else repr(option)
        problems.append(_check(lambda v=value: env.reset(options={option: v}), culprit, f"{option}={label}"))
    for key in ("radius", "max_angle", "theta"):
        for label, value in HOSTILE.items():
            fn = lambda k=key, v=value: env.reset(options={"random_start": {k: v}})  # noqa: E731
            problems.append(_check(fn, f"random_start[{key!r}]", f"random_start[{key!r}]={label}"))
    _assert_all(problems)
    np.testing.assert_array_equal(env.state, state)
    assert env.time == t


ACTIONS = {
    "numeric strings": ["1"] * 7,
    "numpy strings": np.array(["1"] * 7),
    "booleans": [True] * 7,
    "numpy booleans": np.ones(7, dtype=bool),
    "complex": np.ones(7) * (1 + 1j),
    "None entries": [None] * 7,
    "ragged": [[1], [2, 3], 1, 1, 1, 1, 1],
    "a string": "abcdefg",
    "objects": [object()] * 7,
    "numbers as objects": np.array([1.0] * 7, dtype=object),
    "a dict": {"f": 1},
}


def test_actions_of_wrong_type_are_refused_and_nothing_is_stepped(env):
    env.reset(seed=0)
    state, t = env.state, env.time
    _assert_all(_check(lambda a=a: env.step(a), "action", f"action as {label}") for label, a in ACTIONS.items())
    np.testing.assert_array_equal(env.state, state)
    assert env.time == t
    obs, *_ = env.step(np.zeros(7, dtype=np.float32))  # float32, float64 and integer actions are fine
    env.step([0, 0, 0, 0, 0, 0, 1])
    assert np.all(np.isfinite(obs))


def test_vector_env_actions_and_keywords_of_wrong_type_are_refused():
    venv = PoseFollowingVectorEnv(2, **LINE)
    venv.reset(seed=0)
    state = venv.state
    problems = [_check(lambda a=a: venv.step([a, a]), "actions", f"actions of {label}") for label, a in ACTIONS.items()]
    problems.append(_check(lambda: venv.step([[0.0] * 7, [0.0] * 6]), "actions", "ragged actions"))
    np.testing.assert_array_equal(venv.state, state)
    for keyword in ("num_envs", "max_episode_steps", "autoreset_mode", "copy", "threads", "seed entries"):
        for label, value in HOSTILE.items():
            if (value is None and keyword in ("max_episode_steps", "seed entries")) or (value is True and keyword == "copy"):
                continue
            if keyword == "seed entries":
                problems.append(_check(lambda v=value: venv.reset(seed=[v, 0]), keyword, f"seed=[{label}, 0]"))
            else:
                fn = lambda k=keyword, v=value: PoseFollowingVectorEnv(**{**LINE, k: v})  # noqa: E731
                problems.append(_check(fn, keyword, f"{keyword}={label}"))
    _assert_all(problems)


# --- controllers --------------------------------------------------------------------------------
CONTROLLER_PARAMS = {
    "pose-following": ("kp", "kv", "k_theta", "profile", "lambda_switch", "lookahead", "theta_law"),
    "decoupled-pd": ("kp", "kv", "k_theta", "profile", "lambda_switch", "theta_law"),
}


@pytest.mark.parametrize("name", sorted(CONTROLLER_PARAMS))
def test_controller_parameters_and_observations_of_wrong_type_are_refused(env, name):
    problems = []
    for param in CONTROLLER_PARAMS[name]:
        for label, value in HOSTILE.items():
            if (value is None and param in ("theta_law", "profile")) or (value is True and param == "lambda_switch"):
                continue  # valid values
            exc = TypeError if param == "theta_law" else ValueError
            fn = lambda p=param, v=value: baselines.make(name, env, **{p: v})  # noqa: E731
            problems.append(_check(fn, param, f"{name}({param}={label})", exc))
    ctrl = baselines.make(name, env)
    observations = {
        **{k: v for k, v in HOSTILE.items() if k not in ("NaN", "inf")},
        "ragged rows": [[0.0] * 31, [0.0] * 30],
        "numeric strings": ["0"] * 31,
        "complex": np.zeros(31) * (1 + 1j),
        "booleans": np.zeros(31, dtype=bool),
    }
    for label, obs in observations.items():
        problems.append(_check(lambda o=obs: ctrl.predict(o), "observation", f"predict({label})"))
    _assert_all(problems)


# --- disturbance specs ----------------------------------------------------------------------------
@pytest.mark.parametrize("kind", sorted(D.SPECS))
def test_every_disturbance_field_refuses_wrong_types_naming_type_and_field(kind):
    problems = []
    for f in dataclasses.fields(D.SPECS[kind]):
        for label, value in HOSTILE.items():
            if value is None and f.name in ("theta_window", "time_window"):
                continue
            if value is True and f.name == "planar":
                continue
            spec = {"type": kind, f.name: value}
            if kind == "pulse" and f.name not in ("theta_window", "time_window"):
                spec["theta_window"] = (0.1, 0.2)
            problems.append(_check(lambda s=spec: D.parse(s), f"{kind}.{f.name}", f"{kind}.{f.name}={label}"))
    _assert_all(problems)


def test_a_disturbance_type_that_is_not_a_known_string_is_named():
    problems = [_check(lambda v=v: D.parse({"type": v}), "type", f"type={label}") for label, v in HOSTILE.items()]
    problems.append(_check(lambda: D.parse({"force": (1, 0, 0)}), "'type'", "no type key"))
    problems.append(_check(lambda: D.parse({"type": ["wind"]}), "'type'", "type as a list"))
    _assert_all(problems)


# --- references and the integrator ----------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(R.REFERENCES))
def test_reference_parameters_of_wrong_type_are_named(name):
    problems = []
    for param in inspect.signature(R.REFERENCES[name]).parameters:
        for label, value in HOSTILE.items():
            fn = lambda p=param, v=value: R.make_reference(name, **{p: v})  # noqa: E731
            problems.append(_check(fn, param, f"{name}({param}={label})"))
    _assert_all(problems)


@pytest.mark.parametrize("name, param", [("sine", "length_x"), ("sine", "frequency"), ("helix", "radius"), ("climb", "length")])
def test_reference_parameters_beyond_double_precision_are_a_value_error(name, param):
    """A length of 1e308 used to overflow with a RuntimeWarning or an ``OverflowError``."""
    _assert_all([_check(lambda: R.make_reference(name, **{param: 1e308}).table(), "overflow", f"{name}({param}=1e308)")])


def test_paths_frames_tables_and_the_integrator_refuse_wrong_types():
    sine = R.make_reference("sine")
    pts = [(0, 0, 0), (1, 0, 0), (1, 1, 0)]
    problems = []
    for label, value in HOSTILE.items():
        problems.append(_check(lambda v=value: R.WaypointSpline(v), "points", f"WaypointSpline({label})"))
        if value is not None:
            problems.append(_check(lambda v=value: R.WaypointSpline(pts, theta=v), "theta", f"WaypointSpline(theta={label})"))
            problems.append(_check(lambda v=value: sine.table(v), "n (table nodes)", f"table({label})"))
        if not isinstance(value, bool):
            problems.append(_check(lambda v=value: R.WaypointSpline(pts, closed=v), "closed", f"WaypointSpline(closed={label})"))
        problems.append(_check(lambda v=value: sine.position(v), "theta", f"position({label})"))
        problems.append(_check(lambda v=value: R.PlanarFrame(normal=v), "normal", f"PlanarFrame(normal={label})"))
        for arg in ("dt", "mass", "substeps"):
            fn = lambda a=arg, v=value: integrate(np.zeros(15), np.zeros(7), **{"dt": 0.1, a: v})  # noqa: E731
            problems.append(_check(fn, arg, f"integrate({arg}={label})"))
        problems.append(_check(lambda v=value: integrate(v, np.zeros(7), 0.1), "x", f"integrate(x={label})"))
        problems.append(
            _check(lambda v=value: integrate(np.zeros(15), np.zeros(7), 0.1, inertia=v), "inertia", f"inertia={label}")
        )
    _assert_all(problems)
