"""Saved models (pickles) named by a results.json are checked against their recorded sha256 before loading."""

import json
import shutil

import pytest

pytest.importorskip("stable_baselines3")
pytestmark = pytest.mark.slow  # imports torch and Stable-Baselines3

from pf_gym import cli, rl  # noqa: E402


def _run(tmp_path, monkeypatch):
    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(rl.shipped_model_path(), models / "policy.zip")
    meta = rl.shipped_model_path()[: -len(".zip")] + ".json"
    shutil.copy(meta, models / "policy.json")
    monkeypatch.chdir(models)
    argv = ["bench", "--scenario", "stability", "--controllers", "learned-theta:policy.zip", "--max-time", "0.004"]
    assert cli.main(argv + ["--seeds", "1", "--out", str(tmp_path / "o"), "--quiet", "--no-figures"]) == 0
    return models / "policy.zip", tmp_path / "o"


def test_a_relative_model_run_reruns_from_another_folder(tmp_path, monkeypatch, capsys):
    _, out = _run(tmp_path, monkeypatch)
    res = json.loads((out / "results.json").read_text())
    src = next(iter(res["resolved"].values()))["controller"]["source"]
    assert len(src["sha256"]) == 64
    monkeypatch.chdir(tmp_path)  # "policy.zip" is not here
    capsys.readouterr()
    assert cli.main(["rerun", str(out), "--quiet"]) == 0
    assert "bit for bit" in capsys.readouterr().out


def test_a_changed_model_is_refused_before_it_is_loaded(tmp_path, monkeypatch, capsys):
    model, out = _run(tmp_path, monkeypatch)
    with open(model, "ab") as f:  # tampered: any other bytes (a zip with a trailing byte still loads)
        f.write(b"x")
    loaded = []
    real = rl.load_controller
    monkeypatch.setattr(rl, "load_controller", lambda *a, **k: loaded.append(a) or real(*a, **k))
    capsys.readouterr()
    assert cli.main(["rerun", str(out), "--quiet"]) != 0
    err = capsys.readouterr().err
    assert "sha256" in err and "--allow-changed" in err, err
    assert loaded == []  # never unpickled
    # asked for, it runs the changed model (which here still gives the same numbers)
    assert cli.main(["rerun", str(out), "--quiet", "--allow-changed"]) in (0, 1)
    assert loaded
