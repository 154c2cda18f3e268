"""A tuned.json records the file of a tuned controller (path and sha256); reading it back refuses a file that has
changed since, before anything runs, unless --allow-changed (loading a controller file or a model runs code)."""

from __future__ import annotations

import json

from pf_gym.cli import main

CONTROLLER = '''
import numpy as np


class Creep:
    """No wrench; θ̇ driven towards k / 10."""

    tunable = {"k": (0.5, 2.0, "linear")}

    def __init__(self, env, k=1.0):
        self.k = float(k)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        a = np.zeros(7)
        a[6] = 5.0 * (0.1 * self.k - obs[14])
        return a, state
'''

SCENARIO = """
name = "creep"
[env]
reference = "line"
dt = 1e-2
max_time = 0.5
[[starts]]
name = "on"
[[variants]]
name = "creep"
controller = "creep.py:Creep"
"""


def test_a_tuned_controller_file_that_changed_is_refused_unless_allowed(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "creep.py").write_text(CONTROLLER)
    (tmp_path / "creep.toml").write_text(SCENARIO)
    argv = ["tune", "--scenario", "creep.toml", "--trials", "2", "--train-seeds", "1", "--test-seeds", "1", "--quiet"]
    assert main(argv + ["--out", "t"]) == 0, capsys.readouterr().err
    src = json.loads((tmp_path / "t" / "tuned.json").read_text())["controllers"]["creep"]["source"]
    assert src["kind"] == "file" and src["path"] == str(tmp_path / "creep.py") and len(src["sha256"]) == 64
    assert main(["bench", "--tuned", "t/tuned.json", "--out", "b1", "--quiet"]) == 0, capsys.readouterr().err
    capsys.readouterr()
    with open(tmp_path / "creep.py", "a") as fh:  # any edit: the code is no longer the one tuned
        fh.write("\n# edited\n")
    assert main(["bench", "--tuned", "t/tuned.json", "--out", "b2", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "creep.py changed" in err and "--allow-changed" in err and "Traceback" not in err
    assert not (tmp_path / "b2").exists()  # refused before any work
    assert main(["bench", "--tuned", "t/tuned.json", "--allow-changed", "--out", "b3", "--quiet"]) == 0
    (tmp_path / "creep.py").unlink()
    capsys.readouterr()
    assert main(["bench", "--tuned", "t/tuned.json", "--out", "b4", "--quiet"]) == 2  # gone: named, before any work
    err = capsys.readouterr().err
    assert "creep.py" in err and "Traceback" not in err and not (tmp_path / "b4").exists()
