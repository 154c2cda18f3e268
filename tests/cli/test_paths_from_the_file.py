"""Relative paths in a scenario file are taken from the file's folder; its run re-runs from any folder."""

import json

from pf_gym import cli

CTRL = """
import baselines


def make(env, **params):
    return baselines.make("pose-following", env, **params)
"""
PUSH = """
import numpy as np


def push(t, state, theta, rng):
    return np.array([0.0, 0.0, 0.5 if t < 0.05 else 0.0]), np.zeros(3)
"""
SCENARIO = """
name = "mine"
[env]
reference = "sine"
dt = 0.005
max_time = 0.1
disturbances = [{ type = "python", spec = "lib/push.py:push" }]
[run]
seeds = 1
[[starts]]
name = "rest"
theta = 0.0
[[variants]]
name = "mine"
controller = "lib/ctrl.py:make"
params = { profile = "fast" }
"""


def test_a_scenario_files_relative_paths_and_its_rerun_work_from_other_folders(tmp_path, monkeypatch, capsys):
    project = tmp_path / "project"
    (project / "lib").mkdir(parents=True)
    (project / "lib" / "ctrl.py").write_text(CTRL)
    (project / "lib" / "push.py").write_text(PUSH)
    (project / "mine.toml").write_text(SCENARIO)
    for d in ("elsewhere", "third"):
        (tmp_path / d).mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")  # not the file's folder: "lib/..." is not there
    assert cli.main(["bench", "--scenario", "../project/mine.toml", "--out", "o", "--quiet", "--no-figures"]) == 0
    res = json.loads((tmp_path / "elsewhere" / "o" / "results.json").read_text())
    assert res["errors"] == []
    assert res["scenario"]["variants"][0]["controller"] == f"{project / 'lib' / 'ctrl.py'}:make"
    dist = res["resolved"]["mine"]["env"]["disturbances"][0]
    assert dist["spec"] == f"{project / 'lib' / 'push.py'}:push" and len(dist["source"]["sha256"]) == 64
    # the disturbance acted: it pushed along +z during the first 0.05 s
    assert res["rows"][0]["int_cartesian_error"] > 0
    capsys.readouterr()
    monkeypatch.chdir(tmp_path / "third")
    assert cli.main(["rerun", "../elsewhere/o", "--quiet"]) == 0
    assert "bit for bit" in capsys.readouterr().out
    # and a changed disturbance file is refused, not imported, from there too
    (project / "lib" / "push.py").write_text(PUSH + "\n# edited\n")
    assert cli.main(["rerun", "../elsewhere/o", "--quiet"]) != 0
    assert "allow-changed" in capsys.readouterr().err


def test_a_python_scenario_with_a_relative_disturbance_reruns_from_another_folder(tmp_path, monkeypatch, capsys):
    import tomllib

    from pf_gym.bench.run.results import save_run
    from pf_gym.bench.run.runner import run_scenario
    from pf_gym.bench.run.scenario import from_dict

    project = tmp_path / "project"
    (project / "lib").mkdir(parents=True)
    (project / "lib" / "ctrl.py").write_text(CTRL)
    (project / "lib" / "push.py").write_text(PUSH)
    (tmp_path / "other").mkdir()
    monkeypatch.chdir(project)  # from Python, relative paths are the current directory's
    sc = from_dict(tomllib.loads(SCENARIO), "mine (from Python)")
    save_run(run_scenario(sc, progress=False), tmp_path / "o", figures=False)
    monkeypatch.chdir(tmp_path / "other")
    capsys.readouterr()
    assert cli.main(["rerun", str(tmp_path / "o"), "--quiet"]) == 0
    assert "bit for bit" in capsys.readouterr().out
