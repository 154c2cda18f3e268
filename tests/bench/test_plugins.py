"""Comparing one's own controller: plug-ins by spec (file, module, entry point), parameters, validation before
any episode, provenance in results.json, ``pf-gym rerun`` bit for bit, and the exit status.

The controllers here are written into temporary directories by the tests: files the project has never seen.
"""

from __future__ import annotations

import hashlib
import json
import textwrap

import numpy as np
import pytest

import baselines
from pf_gym.bench.run import controllers as CT
from pf_gym.bench.run.episodes import run_batch
from pf_gym.bench.run.rerun import rerun_run
from pf_gym.bench.run.results import save_run
from pf_gym.bench.run.runner import run_scenario
from pf_gym.bench.run.scenario import from_dict, parse_value
from pf_gym.cli import main
from pf_gym.envs.pose_following import PoseFollowingEnv

CONTROLLER = '''
import numpy as np
from pf_gym.envs import plant_of

NOT_A_CONTROLLER = 3


def make_nothing(env):
    return object()


class MyPD:
    """A hand-written PD with a per-episode memory kept in an attribute."""

    tunable = {"kp": (0.5, 50.0, "log"), "kv": (0.5, 50.0, "log")}

    def __init__(self, env, kp=4.0, kv=4.0, fail_after=None):
        self.plant = plant_of(env)
        self.kp, self.kv, self.fail_after = kp, kv, fail_after
        self.memory = 0.0

    def reset(self):
        self.memory = 0.0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        x = np.asarray(observation, dtype=float)
        if x.ndim != 1:
            raise ValueError("one observation at a time")
        if self.fail_after is not None and x[13] > self.fail_after:
            raise RuntimeError("my controller gave up")
        r = self.plant.table.evaluate(x[13])
        e = x[:3] - r[:3]
        self.memory += float(e @ e)  # a shared instance would mix the episodes' memories
        f = self.plant.mass * (-self.kp * e - self.kv * (x[3:6] - x[14] * r[3:6]))
        return np.concatenate([f, -0.05 * x[10:13], [-(x[14] - 0.05) - 1e-3 * self.memory]]), state
'''

SCENARIO = """
name = "mini"
[env]
reference = "sine"
dt = 0.01
max_time = 1.0
[[env.disturbances]]
type = "wrench_noise"
force_std = 0.2
[run]
seeds = 2
[[starts]]
name = "a"
theta = 0.0
[[starts]]
name = "b"
theta = 0.1
p = [0.7, 0.3, 0.1]
[[variants]]
name = "pf"
controller = "pose-following"
"""


@pytest.fixture
def files(tmp_path):
    ctrl = tmp_path / "user" / "my_ctrl.py"
    ctrl.parent.mkdir()
    ctrl.write_text(CONTROLLER)
    sc = tmp_path / "mini.toml"
    sc.write_text(SCENARIO)
    return ctrl, sc


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


# --------------------------------------------------------------------------- the done-when of the issue
def test_a_controller_file_runs_beside_pose_following_and_reruns_bit_for_bit(files, tmp_path, capsys):
    ctrl, sc = files
    out = tmp_path / "run"
    spec = f"{ctrl}:MyPD"
    rc, stdout, err = run(
        [
            "bench",
            "--scenario",
            sc,
            "--controllers",
            f"pf,mine={spec}",
            "--param",
            "mine.kp=6",
            "--out",
            out,
            "--quiet",
            "--no-figures",
        ],
        capsys,
    )
    assert rc == 0, err
    doc = json.loads((out / "results.json").read_text())
    prov = doc["resolved"]["mine"]["controller"]
    assert prov["spec"] == spec and prov["kind"] == "file" and prov["rerunnable"] is True
    assert prov["source"]["sha256"] == hashlib.sha256(ctrl.read_bytes()).hexdigest() and prov["source"]["path"] == str(ctrl)
    assert prov["params"] == {"kp": 6, "kv": 4.0, "fail_after": None}
    assert doc["resolved"]["pf"]["controller"]["spec"] == "pose-following"
    mine = [r for r in doc["rows"] if r["variant"] == "mine"]
    assert len(mine) == 4 and all(r["status"] == "timeout" and r["int_cartesian_error"] > 0 for r in mine)
    assert "mine" in stdout
    rc, stdout, _ = run(["rerun", out / "results.json", "--quiet"], capsys)
    assert rc == 0 and stdout.startswith("match: 8 episodes, every number bit for bit")
    # one row alone: equal to the same episode run inside its batch -- each episode had its own controller instance
    idx = mine[-1]["index"]
    rc, stdout, _ = run(["rerun", out, "--index", idx], capsys)
    assert rc == 0 and stdout.startswith("match: 1 episodes")
    # an edited source is not imported by default: the other variants re-run, that one is reported
    ctrl.write_text(CONTROLLER + "\n# edited\n")
    rc, stdout, _ = run(["rerun", out / "results.json", "--quiet"], capsys)
    assert rc == 1 and "mine" in stdout and "match: 4 episodes" in stdout
    # with --allow-changed it runs; an edit that changes nothing the run used is still reported
    rc, stdout, _ = run(["rerun", out / "results.json", "--quiet", "--allow-changed"], capsys)
    assert rc == 1 and "match: 8 episodes" in stdout
    assert f"source changed: resolved.mine.controller: {ctrl} changed: recorded sha256 {prov['source']['sha256'][:12]}" in stdout
    # an edit that changes the controller shows as differences, field by field
    ctrl.write_text(CONTROLLER.replace("kv=4.0", "kv=5.0"))
    rc, stdout, _ = run(["rerun", out / "results.json", "--quiet", "--allow-changed"], capsys)
    assert rc == 1 and "differences in 4 of 8 episodes" in stdout and "| mine" in stdout and "int_cartesian_error" in stdout


def test_each_episode_of_a_per_observation_controller_gets_its_own_instance(files):
    ctrl, _ = files
    env = PoseFollowingEnv(reference="sine", dt=0.01, max_time=0.5, disturbances=[{"type": "wrench_noise", "force_std": 0.3}])
    spec = f"{ctrl}:MyPD"
    opts, seeds = [{"theta": 0.0}, {"theta": 0.1, "p": [0.7, 0.3, 0.1]}, {"theta": 0.2}], [3, 4, 5]
    together = run_batch(env, CT.resolve(spec, env), opts, seeds, record_every=0, factory=lambda: CT.resolve(spec, env))
    for o, s, r in zip(opts, seeds, together):
        alone = run_batch(env, CT.resolve(spec, env), [o], [s], record_every=0, factory=lambda: CT.resolve(spec, env))[0]
        assert alone["int_cartesian_error"] == r["int_cartesian_error"] and alone["final_theta_dot"] == r["final_theta_dot"]
    # without a factory (an object from Python) each episode gets a deep copy of it, sharing the env and plant
    obj = CT.resolve(spec, env)
    copies = run_batch(env, obj, opts, seeds, record_every=0)
    assert [r["int_cartesian_error"] for r in copies] == [r["int_cartesian_error"] for r in together]
    assert obj.memory == 0.0  # the object itself was not stepped


@pytest.mark.parametrize(
    "controllers, params, message",
    [
        ("mine=/nonexistent/ctrl.py:MyPD", [], "no file '/nonexistent/ctrl.py'"),
        ("mine=no_such_module_xyz:Ctrl", [], "'no_such_module_xyz:Ctrl': no module named 'no_such_module_xyz'"),
        ("mine={ctrl}:Missing", [], "has no attribute 'Missing'"),
        ("mine={ctrl}:NOT_A_CONTROLLER", [], "is neither a controller"),
        ("mine={ctrl}:make_nothing", [], "which has no predict()"),
        ("mine={ctrl}:MyPD", ["mine.gain=3"], "unknown parameter(s) ['gain']; accepted: ['fail_after', 'kp', 'kv']"),
        ("mine={ctrl}:MyPD", ["nobody.kp=3"], "--param: unknown variant(s) ['nobody']"),
        ("mine={ctrl}:MyPD", ["mine.kp"], "--param: expected NAME.key=value"),
        ("pf", ["pf.kp=-1"], "kp must be positive"),
        ("{broken}:X", [], "executing"),
        ("lqr", [], "--controllers: unknown controller 'lqr'"),
        ("sb3", [], "sb3 needs the path of a saved model"),
    ],
)
def test_bad_specs_and_parameters_exit_2_naming_them_before_any_episode(files, tmp_path, capsys, controllers, params, message):
    ctrl, sc = files
    broken = tmp_path / "broken.py"
    broken.write_text("raise ImportError('this file cannot be imported')\n")
    out = tmp_path / "never"
    argv = ["bench", "--scenario", sc, "--controllers", controllers.format(ctrl=ctrl, broken=broken), "--out", out, "--quiet"]
    for p in params:
        argv += ["--param", p]
    rc, _, err = run(argv, capsys)
    assert rc == 2 and message in err, err
    assert not out.exists()


def test_learned_theta_without_stable_baselines3_exits_2_before_any_episode(files, tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    _, sc = files
    rc, _, err = run(["bench", "--scenario", sc, "--controllers", "learned-theta", "--out", tmp_path / "x", "--quiet"], capsys)
    assert rc == 2 and "'learned-theta' needs stable-baselines3" in err and not (tmp_path / "x").exists()


def test_an_episode_that_raises_makes_bench_exit_1_after_saving_everything(files, tmp_path, capsys):
    ctrl, sc = files
    argv = [
        "bench",
        "--scenario",
        sc,
        "--controllers",
        f"pf,mine={ctrl}:MyPD",
        "--param",
        "mine.fail_after=0.105",
        "--quiet",
        "--no-figures",
    ]
    rc, _, err = run([*argv, "--out", tmp_path / "a"], capsys)
    assert rc == 1 and "2 episode(s) raised" in err and "mine: 2 episode(s)" in err and "my controller gave up" in err
    doc = json.loads((tmp_path / "a" / "results.json").read_text())
    assert len(doc["rows"]) == 8 and doc["run"]["errors"] == 2
    assert doc["errors"] == [{"variant": "mine", "failure": "RuntimeError: my controller gave up", "episodes": [6, 7]}]
    assert (tmp_path / "a" / "results.csv").exists() and (tmp_path / "a" / "metrics.md").exists()
    rc, _, _ = run([*argv, "--out", tmp_path / "b", "--keep-going"], capsys)
    assert rc == 0


def test_param_values_are_parsed_as_data():
    assert parse_value("3") == 3 and parse_value("0.5") == 0.5 and parse_value("true") is True and parse_value("False") is False
    assert parse_value("[3, 6]") == [3, 6] and parse_value('"fast"') == "fast" and parse_value("fast") == "fast"
    assert parse_value("(1, 2)") == (1, 2) and parse_value("{a = 1}") == {"a": 1}
    assert parse_value("__import__('os').system('true')") == "__import__('os').system('true')"  # a string, never evaluated


# --------------------------------------------------------------------------- modules and entry points
@pytest.fixture
def installed(tmp_path, monkeypatch):
    """A package 'acme_ctrl' 1.2.3 on the path with the entry point 'acme' of group pf_gym.controllers."""
    site = tmp_path / "site"
    (site / "acme_ctrl").mkdir(parents=True)
    (site / "acme_ctrl" / "__init__.py").write_text(CONTROLLER)
    (site / "acme_refs.py").write_text(
        textwrap.dedent(
            """
            from pf_gym.model.references import make_reference
            REF = make_reference("line", start=(0, 0, 0), end=(2, 1, 0))
            def gust(t, state, theta, rng):
                return [0.0, 0.3 * (t > 0.2), 0.0], [0.0, 0.0, 0.0]
            """
        )
    )
    info = site / "acme_ctrl-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: acme-ctrl\nVersion: 1.2.3\n")
    (info / "top_level.txt").write_text("acme_ctrl\n")
    (info / "entry_points.txt").write_text("[pf_gym.controllers]\nacme = acme_ctrl:MyPD\n")
    monkeypatch.syspath_prepend(str(site))
    return site


def test_module_and_entry_point_specs_record_the_package_version(installed):
    assert CT.parse_spec("acme") == ("entry-point", "acme") and "acme (entry point)" in CT.valid_specs()
    digest = hashlib.sha256((installed / "acme_ctrl" / "__init__.py").read_bytes()).hexdigest()
    ep = CT.describe("acme", {"kp": 2.0})
    assert ep["kind"] == "entry-point" and ep["source"]["value"] == "acme_ctrl:MyPD"
    assert (ep["source"]["distribution"], ep["source"]["version"], ep["source"]["sha256"]) == ("acme-ctrl", "1.2.3", digest)
    mod = CT.describe("acme_ctrl:MyPD")
    assert mod["kind"] == "module" and (mod["source"]["distribution"], mod["source"]["version"]) == ("acme-ctrl", "1.2.3")
    env = PoseFollowingEnv(reference="line", max_time=0.1)
    assert type(CT.resolve("acme", env, kp=2.0)).__name__ == "MyPD"


def test_controllers_from_python_are_recorded_honestly_and_never_substituted(installed, files, tmp_path):
    import acme_ctrl

    _, sc_path = files
    d = {
        "name": "py",
        "env": {"reference": "sine", "dt": 0.01, "max_time": 0.5},
        "run": {"seeds": 2},
        "variants": [
            {"name": "pf", "controller": "pose-following"},
            {"name": "cls", "controller": acme_ctrl.MyPD, "params": {"kp": 3.0}},  # a class: no placeholder needed
            {"name": "obj", "controller": "pose-following"},
        ],
    }
    sc = from_dict(d)
    env = sc.make_env(sc.variant("obj"))
    res = run_scenario(sc, progress=False, controllers={"obj": acme_ctrl.MyPD(env, kp=8.0)})
    save_run(res, tmp_path / "py", figures=False)
    doc = json.loads((tmp_path / "py" / "results.json").read_text())
    cls, obj = doc["resolved"]["cls"]["controller"], doc["resolved"]["obj"]["controller"]
    assert cls["spec"] == "acme_ctrl:MyPD" and cls["rerunnable"] and cls["params"]["kp"] == 3.0
    assert obj["spec"] is None and obj["rerunnable"] is False and "passed from Python without a spec" in obj["reason"]
    assert doc["scenario"]["variants"][2]["controller"] is None  # not the placeholder "pose-following"
    assert any("obj" in n for n in doc["not_rerunnable"])
    report = rerun_run(tmp_path / "py" / "results.json")
    assert report.compared == 4 and not report.differences  # pf and cls, bit for bit
    assert list(report.not_rerunnable) == ["obj"] and not report.match
    assert "not re-runnable: variant 'obj'" in report.text()


def test_tunable_spaces_of_the_built_ins_and_of_a_plug_in(files):
    ctrl, _ = files
    pf = CT.tunable_of("pose-following")
    # the profile: every preset, or None (the task's pace)
    assert set(pf) == {"kp", "kv", "k_theta", "profile"} and set(pf["profile"]) == {None, *baselines.PRESETS}
    assert set(CT.tunable_of("pose-tracking")) == {"kp", "kv"}  # T stays the scenario's
    assert set(CT.tunable_of("decoupled-pd")) == {"kp", "kv"}
    for name in baselines.REGISTRY:
        for k, dom in CT.tunable_of(name).items():
            assert isinstance(dom, list) or (0 < dom[0] < dom[1] and dom[2] in ("log", "linear")), (name, k)
    assert CT.tunable_of(f"{ctrl}:MyPD") == {"kp": (0.5, 50.0, "log"), "kv": (0.5, 50.0, "log")}

    class Bad:
        tunable = {"kp": (5.0, 1.0, "log")}

        def __init__(self, env, kp=1.0):
            pass

    with pytest.raises(ValueError, match=r"tunable\['kp'\] must be \(low, high"):
        CT.tunable_of(Bad)
    Bad.tunable = {"gain": (1.0, 2.0, "linear")}
    with pytest.raises(ValueError, match="'gain' is not a parameter"):
        CT.tunable_of(Bad)


def test_a_non_finite_action_ends_its_episode_and_leaves_the_others_draws_unchanged():
    env = PoseFollowingEnv(reference="sine", dt=3e-3, max_time=0.6, disturbances=[{"type": "wrench_noise", "force_std": 0.5}])
    inner = baselines.make("pose-following", env, profile="fast")

    class NaNLater:
        batched = True

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            a, _ = inner.predict(obs)
            a[np.atleast_2d(obs)[:, 13] > 0.505] = np.nan
            return a, None

    opts = [{"theta": 0.0}, {"theta": 0.5}, {"theta": 0.2}]
    res = run_batch(env, NaNLater(), opts, [0, 1, 2], record_every=1)
    assert [r["status"] for r in res] == ["timeout", "error", "timeout"] and "non-finite action" in res[1]["failure"]
    for i in (0, 2):
        alone = run_batch(env, inner, [opts[i]], [i], record_every=1)[0]
        np.testing.assert_array_equal(alone["trajectory"]["state"], res[i]["trajectory"]["state"])


def test_plug_ins_run_in_worker_processes_and_montecarlo_like_in_process(files, tmp_path, capsys, monkeypatch):
    ctrl, sc_path = files
    monkeypatch.chdir(ctrl.parent)  # a relative file spec
    from pf_gym.bench.run.scenario import load_scenario

    sc = load_scenario(str(sc_path))
    sc = sc.replace(variants=[{"name": "pf", "controller": "pose-following"}, {"name": "mine", "controller": "my_ctrl.py:MyPD"}])
    one, two = run_scenario(sc, progress=False), run_scenario(sc, workers=2, progress=False)
    assert [r["int_lag_error"] for r in one.rows] == [r["int_lag_error"] for r in two.rows]
    out = tmp_path / "mc"
    argv = ["montecarlo", "--starts", "3", "--reference", "line", "--max-time", "2", "--controller", "my_ctrl.py:MyPD"]
    rc, stdout, _ = run([*argv, "--param", "my_ctrl.py:MyPD.kp=5", "--out", out, "--quiet"], capsys)
    assert rc == 0 and "Wilson interval" in stdout
    doc = json.loads((out / "results.json").read_text())
    assert doc["resolved"]["my_ctrl.py:MyPD"]["controller"]["params"]["kp"] == 5
    rc, stdout, _ = run(["rerun", out, "--quiet"], capsys)
    assert rc == 0 and stdout.startswith("match: 3 episodes")
    rc, _, err = run([*argv, "--param", "my_ctrl.py:MyPD.fail_after=0.001", "--out", tmp_path / "mc2", "--quiet"], capsys)
    assert rc == 1 and "episode(s) raised" in err and "my controller gave up" in err


def test_the_readme_section_runs_as_written(tmp_path, capsys, monkeypatch):
    """The commands of the README's "Compare your own controller", with a shorter horizon and another output folder."""
    import re
    import shlex
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    readme = (root / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Compare your own controller") :]
    block = re.search(r"```bash\n(.*?)\n```", section, flags=re.S).group(1)
    commands = [shlex.split(line) for line in block.splitlines() if line.startswith("pf-gym ")]
    assert [c[1] for c in commands] == ["bench", "rerun"]
    monkeypatch.chdir(root)  # the example file is named relative to the checkout
    for argv in commands:
        argv = [a.replace("runs/compare", str(tmp_path / "compare")) for a in argv[1:]]
        if argv[0] == "bench":
            argv += ["--max-time", "1.0", "--quiet", "--no-figures"]
        rc, stdout, err = run(argv, capsys)
        assert rc == 0, err
    assert stdout.startswith("match: 3 episodes")
    doc = json.loads((tmp_path / "compare" / "results.json").read_text())
    assert doc["resolved"]["stiff"]["controller"]["params"]["kp"] == 9


def test_a_module_in_the_current_directory_is_found_as_with_python_dash_m(tmp_path, monkeypatch):
    (tmp_path / "mypd_here.py").write_text(CONTROLLER)
    (tmp_path / "needs_dep.py").write_text("import no_such_dependency_xyz\n")
    monkeypatch.chdir(tmp_path)
    env = PoseFollowingEnv(reference="line", max_time=0.1)
    assert type(CT.resolve("mypd_here:MyPD", env, kp=2.0)).__name__ == "MyPD"
    prov = CT.describe("mypd_here:MyPD")
    assert (
        prov["kind"] == "module"
        and prov["source"]["file"] == str(tmp_path / "mypd_here.py")
        and prov["source"]["version"] is None
    )
    with pytest.raises(
        ValueError, match="importing 'needs_dep' failed: ModuleNotFoundError: No module named 'no_such_dependency_xyz'"
    ):
        CT.resolve("needs_dep:X", env)


def test_load_tuned_reads_the_format_and_refuses_anything_else(tmp_path):
    import json as _json

    from pf_gym.bench.tune.tuned import FORMAT, load_tuned

    doc = {"format": FORMAT, "controllers": {"pf": {"spec": "pose-following", "params": {"kp": 5.0}}}}
    (tmp_path / "tuned.json").write_text(_json.dumps(doc))
    got = load_tuned(tmp_path)
    assert got["pf"]["spec"] == "pose-following" and got["pf"]["params"] == {"kp": 5.0}
    assert got["pf"]["tuned_from"]["path"].endswith("tuned.json") and len(got["pf"]["tuned_from"]["sha256"]) == 64
    for bad, why in (
        ("{", "not a JSON"),
        (_json.dumps({"format": "x"}), "format"),
        (_json.dumps({"format": FORMAT, "controllers": {}}), "no tuned controllers"),
        (_json.dumps({"format": FORMAT, "controllers": {"a": {"spec": 3, "params": {}}}}), "spec string"),
    ):
        (tmp_path / "bad.json").write_text(bad)
        with pytest.raises(ValueError, match=why):
            load_tuned(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="no tuned.json"):
        load_tuned(tmp_path / "missing.json")
