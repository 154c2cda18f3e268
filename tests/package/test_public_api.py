"""The public face: the names at the top of ``pf_gym``, one controller factory, and every old module path.

``OLD_PATHS`` is every module of the last two releases' trees (``git ls-tree``
of the release commits), written out here rather than read from the table of
moves, so that a path the table forgot fails this test.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import baselines
import pf_gym

ENV_ID = "pf_gym/PoseFollowing-v0"

OLD_PATHS = [
    "baselines",
    "baselines.base",
    "baselines.closed_loop",
    "baselines.decoupled_pd",
    "baselines.fused",
    "baselines.pose_following",
    "baselines.pose_following_local",
    "baselines.profiles",
    "baselines.registry",
    "pf_gym",
    "pf_gym._cache",
    "pf_gym._numba",
    "pf_gym._plugins",
    "pf_gym._validate",
    "pf_gym.algebra",
    "pf_gym.algebra.compiled",
    "pf_gym.algebra.dq",
    "pf_gym.algebra.quat",
    "pf_gym.bench",
    "pf_gym.bench.accumulator",
    "pf_gym.bench.backends",
    "pf_gym.bench.backends.local",
    "pf_gym.bench.backends.pool",
    "pf_gym.bench.backends.ray_cluster",
    "pf_gym.bench.basin",
    "pf_gym.bench.bounds",
    "pf_gym.bench.checks",
    "pf_gym.bench.claims",
    "pf_gym.bench.contour",
    "pf_gym.bench.controllers",
    "pf_gym.bench.episodes",
    "pf_gym.bench.figures",
    "pf_gym.bench.invariance",
    "pf_gym.bench.io",
    "pf_gym.bench.journal",
    "pf_gym.bench.leaderboard",
    "pf_gym.bench.metric_info",
    "pf_gym.bench.metrics",
    "pf_gym.bench.montecarlo",
    "pf_gym.bench.moved",
    "pf_gym.bench.predictor",
    "pf_gym.bench.preflight",
    "pf_gym.bench.record",
    "pf_gym.bench.recorder",
    "pf_gym.bench.reftables",
    "pf_gym.bench.report",
    "pf_gym.bench.rerun",
    "pf_gym.bench.results",
    "pf_gym.bench.runner",
    "pf_gym.bench.scenarios",
    "pf_gym.bench.score",
    "pf_gym.bench.selection",
    "pf_gym.bench.signals",
    "pf_gym.bench.speed",
    "pf_gym.bench.speed_harness",
    "pf_gym.bench.speed_phases",
    "pf_gym.bench.starts",
    "pf_gym.bench.stats",
    "pf_gym.bench.suite",
    "pf_gym.bench.suite_figures",
    "pf_gym.bench.tables",
    "pf_gym.bench.task",
    "pf_gym.bench.theta_eval",
    "pf_gym.bench.tune",
    "pf_gym.bench.tune_report",
    "pf_gym.bench.tune_space",
    "pf_gym.bench.tuned",
    "pf_gym.cli",
    "pf_gym.cli.bench",
    "pf_gym.cli.common",
    "pf_gym.cli.montecarlo",
    "pf_gym.cli.reproduce",
    "pf_gym.cli.rerun",
    "pf_gym.cli.speed",
    "pf_gym.cli.suite",
    "pf_gym.cli.tune",
    "pf_gym.disturbances",
    "pf_gym.dq",
    "pf_gym.dynamics",
    "pf_gym.envs",
    "pf_gym.envs.config",
    "pf_gym.envs.info",
    "pf_gym.envs.inputs",
    "pf_gym.envs.kernel",
    "pf_gym.envs.layout",
    "pf_gym.envs.loop",
    "pf_gym.envs.pose_following",
    "pf_gym.envs.rendering",
    "pf_gym.envs.simulator",
    "pf_gym.envs.starts",
    "pf_gym.envs.task",
    "pf_gym.envs.theta_features",
    "pf_gym.envs.theta_policy",
    "pf_gym.envs.vector",
    "pf_gym.envs.video",
    "pf_gym.errors",
    "pf_gym.model",
    "pf_gym.model.disturbances",
    "pf_gym.model.dynamics",
    "pf_gym.model.errors",
    "pf_gym.model.plant",
    "pf_gym.model.random_specs",
    "pf_gym.model.references",
    "pf_gym.model.references.base",
    "pf_gym.model.references.closest",
    "pf_gym.model.references.curves",
    "pf_gym.model.references.domain",
    "pf_gym.model.references.fd",
    "pf_gym.model.references.frames",
    "pf_gym.model.references.projection",
    "pf_gym.model.references.table",
    "pf_gym.model.references.tracks",
    "pf_gym.model.score",
    "pf_gym.model.time_optimal",
    "pf_gym.model.user_disturbance",
    "pf_gym.quat",
    "pf_gym.references",
    "pf_gym.references.base",
    "pf_gym.references.curves",
    "pf_gym.references.fd",
    "pf_gym.references.frames",
    "pf_gym.references.table",
    "pf_gym.rl",
    "pf_gym.rl.controllers",
    "pf_gym.rl.evaluation",
    "pf_gym.rl.full_action",
    "pf_gym.rl.models",
    "pf_gym.rl.theta_features",
    "pf_gym.rl.theta_loop",
    "pf_gym.rl.theta_policy",
    "pf_gym.rl.theta_preview",
    "pf_gym.rl.training",
    "pf_gym.rl.vec_env",
    "pf_gym.stats",
]


_PROBE = """
import importlib, json, sys, warnings
warnings.simplefilter("always")
out = {}
for path in sys.argv[1:]:
    with warnings.catch_warnings(record=True) as w:
        try:
            m = importlib.import_module(path)
        except Exception as e:
            out[path] = {"error": f"{type(e).__name__}: {e}"}
            continue
    moved = [str(x.message) for x in w if issubclass(x.category, DeprecationWarning) and path + " has moved" in str(x.message)]
    rec = {"name": m.__name__, "spec": m.__spec__.name, "warnings": moved}
    if moved:
        new = moved[0].split(" has moved to ")[1].split(";")[0]
        rec["new"] = new
        rec["same_object"] = m is importlib.import_module(new)
    out[path] = rec
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def imported_old_paths():
    """Every old path imported in one fresh interpreter (nothing of pf_gym imported before)."""
    out = subprocess.run([sys.executable, "-c", _PROBE, *OLD_PATHS], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


@pytest.mark.parametrize("path", OLD_PATHS)
def test_every_module_path_of_the_last_releases_still_imports(path, imported_old_paths):
    """The old path imports; a moved one warns once, naming its new path, and is the very module object of that path."""
    rec = imported_old_paths[path]
    assert "error" not in rec, rec
    if rec["warnings"]:
        assert len(rec["warnings"]) == 1, rec
        assert rec["same_object"] and rec["name"] == rec["new"] and rec["spec"] == rec["new"], rec
        assert rec["new"] != path
    else:
        assert rec["name"] == path and rec["spec"] == path, rec


def test_an_old_path_and_its_new_one_are_one_module_so_a_patch_of_either_is_seen_by_both():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        old = importlib.import_module("pf_gym.bench.runner")
    new = importlib.import_module("pf_gym.bench.run.runner")
    assert old is new and old.run_scenario is new.run_scenario


def test_an_unknown_old_looking_path_is_still_an_import_error():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("pf_gym.bench.no_such_module")
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("pf_gym.references.no_such_module")


def test_the_top_level_names_are_the_objects_they_stand_for():
    from pf_gym.bench.run.controllers import ControllerSpec, make_controller
    from pf_gym.bench.run.runner import run_scenario
    from pf_gym.bench.run.scenario import Scenario, load_scenario
    from pf_gym.envs import EpisodeRules, plant_of, rules_of
    from pf_gym.envs.protocol import Controller
    from pf_gym.model import disturbances
    from pf_gym.model.plant import Plant
    from pf_gym.model.references import Reference, make_reference

    expected = dict(
        make_controller=make_controller,
        ControllerSpec=ControllerSpec,
        run_scenario=run_scenario,
        Scenario=Scenario,
        load_scenario=load_scenario,
        plant_of=plant_of,
        EpisodeRules=EpisodeRules,
        rules_of=rules_of,
        Controller=Controller,
        disturbances=disturbances,
        Plant=Plant,
        Reference=Reference,
        make_reference=make_reference,
    )
    for name, obj in expected.items():
        assert getattr(pf_gym, name) is obj, name
        assert name in pf_gym.__all__ and name in dir(pf_gym)
    with pytest.raises(AttributeError, match="no_such_name"):
        pf_gym.no_such_name  # noqa: B018


def test_import_pf_gym_stays_light():
    """The face is lazy: importing the package (which registers the envs) imports neither the harness nor torch."""
    code = "import sys, pf_gym; print(sorted(m for m in ('pf_gym.bench', 'torch', 'numba', 'matplotlib') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("spec", ["pose-following", "decoupled-pd", "learned-theta"])
def test_make_controller_builds_every_kind_and_each_follows_the_protocol(spec):
    env = gym.make(ENV_ID, reference="sine")
    ctrl = pf_gym.make_controller(spec, env)
    assert isinstance(ctrl, pf_gym.Controller)
    obs, _ = env.reset(seed=0)
    action, _ = ctrl.predict(obs, deterministic=True)
    assert np.shape(action) == env.action_space.shape and np.all(np.isfinite(action))


def test_make_controller_agrees_with_baselines_make_and_names_a_bad_spec():
    env = gym.make(ENV_ID, reference="sine")
    obs, _ = env.reset(seed=3)
    a1, _ = pf_gym.make_controller("pose-following", env, profile="slow").predict(obs)
    a2, _ = baselines.make("pose-following", env, profile="slow").predict(obs)
    np.testing.assert_array_equal(a1, a2)
    with pytest.raises(ValueError, match="posefollowing.*valid"):
        pf_gym.make_controller("posefollowing", env)
    with pytest.raises(ValueError, match="must be a spec string.*got \\[.pose-following.\\]"):
        pf_gym.make_controller(["pose-following"], env)


def test_baselines_make_points_at_make_controller_for_what_is_not_a_built_in():
    env = gym.make(ENV_ID, reference="sine")
    with pytest.raises(ValueError, match="pf_gym.make_controller"):
        baselines.make("learned-theta", env)


def test_a_controller_spec_is_parsed_once_and_compares_by_value():
    from pf_gym.bench.run.controllers import ControllerSpec

    a = ControllerSpec.parse("learned-theta:some/model.zip")
    assert (a.kind, a.argument, a.learned, str(a)) == ("learned-theta", "some/model.zip", True, "learned-theta:some/model.zip")
    assert ControllerSpec.parse("learned-theta:some/model.zip") is a  # the cache: parsed once per process
    assert ControllerSpec.parse(a) is a
    assert ControllerSpec.parse("pose-following").kind == "baseline"


def test_the_protocol_is_structural():
    class Mine:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(7), state

    class NotOne:
        pass

    assert isinstance(Mine(), pf_gym.Controller)
    assert not isinstance(NotOne(), pf_gym.Controller)


def test_the_old_name_of_the_compiled_base_class_warns_and_is_the_new_class():
    with pytest.warns(DeprecationWarning, match="CompiledController"):
        cls = baselines.base.Controller
    assert cls is baselines.base.CompiledController
    assert issubclass(baselines.PoseFollowing, cls)
