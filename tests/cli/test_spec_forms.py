"""Entry points with malformed values, and ``--controllers`` paths holding ``=``: read as meant, or exit 2 saying how."""

import json
from importlib.metadata import EntryPoint

import pytest

from pf_gym import _plugins, cli

CONTROLLER = """
import numpy as np


class Still:
    batched = False

    def __init__(self, env, **params):
        pass

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(7), None
"""


def _bench(out, controllers):
    argv = ["bench", "--scenario", "stability", "--controllers", controllers, "--max-time", "0.003", "--seeds", "1"]
    return cli.main(argv + ["--out", str(out), "--quiet", "--no-figures"])


def test_a_path_holding_equals_is_the_file_meant(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs=2").mkdir()
    (tmp_path / "runs=2" / "ctrl.py").write_text(CONTROLLER)
    assert _bench(tmp_path / "o1", "runs=2/ctrl.py:Still") == 0
    res = json.loads((tmp_path / "o1" / "results.json").read_text())
    assert {r["variant"] for r in res["rows"]} == {"runs=2/ctrl.py:Still"}
    # NAME=SPEC with such a path: the first "=" ends the name
    assert _bench(tmp_path / "o2", "mine=runs=2/ctrl.py:Still") == 0
    res = json.loads((tmp_path / "o2" / "results.json").read_text())
    assert {r["variant"] for r in res["rows"]} == {"mine"}
    # a path holding "=" whose file does not exist: exit 2, saying how to write it
    assert _bench(tmp_path / "o3", "runs=3/ctrl.py:Still") == 2
    err = capsys.readouterr().err
    assert "NAME=PATH:attr" in err and "mine=runs=3/ctrl.py:Still" in err
    assert not (tmp_path / "o3").exists() or not any((tmp_path / "o3").iterdir())


@pytest.mark.parametrize("value", ["pf_gym_test_ep_mod", "pf_gym_test_ep_mod:", "a:b:c", "mod attr", ":Still", "a..b:c"])
def test_a_malformed_entry_point_value_is_refused_with_how_to_write_it(tmp_path, monkeypatch, capsys, value):
    name = "ep-bad-" + str(abs(hash(value)))
    eps = {name: EntryPoint(name, value, "pf_gym.controllers")}
    monkeypatch.setattr(_plugins, "_entry_points", lambda group: eps if group == "pf_gym.controllers" else {})
    assert _bench(tmp_path / "o", name) == 2
    err = capsys.readouterr().err
    assert "malformed value" in err and "package.module:attr" in err and name in err, err
    assert "Traceback" not in err


def test_an_entry_point_value_with_spaces_and_extras_loads(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "pf_gym_test_ep_mod.py").write_text(CONTROLLER)
    eps = {"ep-good": EntryPoint("ep-good", "pf_gym_test_ep_mod : Still [extra]", "pf_gym.controllers")}
    monkeypatch.setattr(_plugins, "_entry_points", lambda group: eps if group == "pf_gym.controllers" else {})
    assert _bench(tmp_path / "o", "ep-good") == 0
    res = json.loads((tmp_path / "o" / "results.json").read_text())
    assert res["errors"] == [] and {r["variant"] for r in res["rows"]} == {"ep-good"}
