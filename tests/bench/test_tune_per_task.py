"""Tuning per task (``pf-gym tune --task``): only training seeds reach the search, a controller planted to score
well only on the test seeds is not favoured, the keyed tuned.json is read per task and refused (exit 2, naming
the file and field) when edited, of another format version, or an interrupted run's partial file.

The planted controller is an evaluator put in place of :func:`pf_gym.bench.tune.study.evaluate`: on a training
seed a trial scores ``|kp − 2|``, on a test seed ``|kp − 9|``. No episode is simulated.
"""

from __future__ import annotations

import json

import pytest
from test_suite import line_task

from pf_gym.bench.tune import study
from pf_gym.bench.tune import tasks as per_task
from pf_gym.bench.tune.tuned import TASKS_FORMAT, Evaluation, load_task_tuned
from pf_gym.cli import main
from pf_gym.stats import summarize

pytest.importorskip("optuna")

SPACE = {"pose-following": {"kp": {"low": 0.5, "high": 10.0, "log": False}}}


def _planted(seen):
    def evaluate(scenario, variants, seeds, **kw):
        seen.append(list(seeds))
        out = {}
        for v in variants:
            kp = v["params"].get("kp", 3.0)
            vals = [abs(kp - 2.0) if s < 100 else abs(kp - 9.0) for s in seeds]  # the task's test seeds are 100..102
            out[v["name"]] = Evaluation(values=vals, summary=summarize(vals), mean_score=sum(vals) / len(vals), mean_effort=kp)
        return out

    return evaluate


def _tune(tmp_path, monkeypatch, out=None):
    seen: list = []
    monkeypatch.setattr(study, "evaluate", _planted(seen))
    plans = per_task.prepare([line_task(tmp_path)], "pose-following", {}, SPACE, train_seeds=4)
    res = per_task.tune_tasks(plans, 12, 0, out=out, effort_weight=0.0, progress=False, warm_up=False)
    return res, seen


def test_only_training_seeds_reach_the_search_and_a_test_seed_specialist_is_not_favoured(tmp_path, monkeypatch):
    res, seen = _tune(tmp_path, monkeypatch)
    r = res["results"]["line"].results[0]
    trial_calls = seen[:12]  # one call per trial (one controller); then the finals
    assert all(s == [0, 1, 2, 3] for s in trial_calls)
    assert all(set(s) <= set(range(0, 10)) or set(s) == {100, 101, 102} for s in seen)
    assert [100, 101, 102] in seen[12:]  # the winner is judged on the test seeds
    best = r.best["params"]["kp"]
    assert abs(best - 2.0) < abs(best - 9.0)  # the training optimum, not the test seeds' one
    assert r.test.summary["mean"] == pytest.approx(abs(best - 9.0))
    doc = res["document"]
    assert doc["format"] == TASKS_FORMAT and doc["complete"] is True
    assert doc["tasks"]["line"]["train_seeds"] == [0, 1, 2, 3] and doc["tasks"]["line"]["test_seeds"] == [100, 101, 102]
    assert "task's own random" in doc["tasks"]["line"]["perturbation"]
    assert set(res["timing"]["line"]["studies_s"]) == {"pose-following"}


def test_the_deterministic_task_tunes_on_study_1s_pulse_perturbations():
    t = per_task.read_task("paper-sine")
    assert "planar pulse" in t.perturbation
    tsc = study.tuning_scenario(t.scenario)
    assert study.draws_per_seed(tsc)
    # every training seed is its own episode (the task's start ran once: seeds = 1)
    assert [seed for _, seed in tsc.replace(seeds=3, seed=0).episodes(tsc.variants[0])] == [0, 1, 2]
    assert "own random" in per_task.read_task("saturated-track").perturbation


@pytest.fixture
def tuned_dir(tmp_path, monkeypatch):
    _tune(tmp_path, monkeypatch, out=tmp_path / "tuned")
    return tmp_path


def _expected(tmp_path):
    return {"line": (0, 10, [100, 101, 102])}


def test_the_keyed_file_is_read_per_task_and_the_suite_runs_the_tuned_parameters(tuned_dir):
    from pf_gym.bench.suite.compare import prepare

    got = load_task_tuned(tuned_dir / "tuned" / "tuned.json", _expected(tuned_dir))
    kp = got["line"]["pose-following"]["params"]["kp"]
    (p,) = prepare([line_task(tuned_dir)], None, tuned=tuned_dir / "tuned" / "tuned.json")
    v = p.scenario.variant("pose-following")
    assert v.params["kp"] == kp and p.tuned_from["pose-following"]["task"] == "line"


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d.update(format="pf_gym.tuned-tasks/2"), "field 'format'"),
        (lambda d: d.update(complete=False), "field 'complete'"),
        (lambda d: d["tasks"]["line"].update(test_seeds=[100, 101, 103]), "field 'tasks.line.test_seeds'"),
        (lambda d: d["tasks"]["line"].update(train_seeds=[0, 1, 2, 100]), "field 'tasks.line.train_seeds'"),
        (lambda d: d["tasks"].pop("line"), "field 'tasks.line' is missing"),
    ],
)
def test_an_edited_tuned_file_exits_2_naming_the_file_and_field(tuned_dir, capsys, edit, field):
    path = tuned_dir / "tuned" / "tuned.json"
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    code = main(["suite", "--tasks", str(line_task(tuned_dir)), "--tuned", str(path), "--out", str(tuned_dir / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and field in err and "tuned.json" in err
    assert not (tuned_dir / "o" / "leaderboard.json").exists()


def test_an_interrupted_runs_partial_file_is_refused(tuned_dir, capsys):
    path = tuned_dir / "tuned" / "tuned.json"
    partial = path.with_name("tuned.partial.json")
    partial.write_text(path.read_text())  # even with complete = true, the name says it is partial
    code = main(
        ["suite", "--tasks", str(line_task(tuned_dir)), "--tuned", str(partial), "--out", str(tuned_dir / "o"), "--quiet"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "tuned.partial.json" in err and "field 'complete'" in err


def test_a_single_study_partial_file_is_refused_by_the_suite(tmp_path, capsys):
    partial = tmp_path / "tuned.partial.json"
    doc = {
        "format": "pf_gym.tuned/1",
        "complete": False,
        "controllers": {"pose-following": {"spec": "pose-following", "params": {}}},
    }
    partial.write_text(json.dumps(doc))
    code = main(["suite", "--tasks", str(line_task(tmp_path)), "--tuned", str(partial), "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 2 and "field 'complete'" in capsys.readouterr().err


def _tune_one(tmp_path, monkeypatch, controller, out, trials=12):
    monkeypatch.setattr(study, "evaluate", _planted([]))
    space = {controller: {"kp": {"low": 0.5, "high": 10.0, "log": False}}}
    plans = per_task.prepare([line_task(tmp_path)], controller, {}, space, train_seeds=4)
    per_task.tune_tasks(plans, trials, 0, out=out, effort_weight=0.0, progress=False, warm_up=False)
    return out / "tuned.json"


def test_files_tuned_in_separate_runs_at_equal_effort_share_one_board(tmp_path, monkeypatch, capsys):
    from pf_gym.bench.suite.compare import prepare

    a = _tune_one(tmp_path, monkeypatch, "pose-following", tmp_path / "a")
    b = _tune_one(tmp_path, monkeypatch, "decoupled-pd", tmp_path / "b")
    (p,) = prepare([line_task(tmp_path)], None, tuned=[a, b])
    for name, path in (("pose-following", a), ("decoupled-pd", b)):
        want = json.loads(path.read_text())["tasks"]["line"]["controllers"][name]["params"]["kp"]
        assert p.scenario.variant(name).params["kp"] == want  # each from its own file
        assert p.tuned_from[name]["path"] == str(path.resolve())
    # the same label in two files, and a file tuned with fewer trials, are refused before anything runs
    with pytest.raises(ValueError, match="'pose-following' is in both"):
        prepare([line_task(tmp_path)], None, tuned=[a, a])
    c = _tune_one(tmp_path, monkeypatch, "pose-tracking", tmp_path / "c", trials=6)
    code = main(
        [
            "suite",
            "--tasks",
            str(line_task(tmp_path)),
            "--tuned",
            str(a),
            "--tuned",
            str(c),
            "--out",
            str(tmp_path / "o"),
            "--quiet",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "field 'trials' is 6 but" in err and not (tmp_path / "o" / "leaderboard.json").exists()


def test_files_tuned_on_other_training_seeds_are_refused(tmp_path, monkeypatch):
    from pf_gym.bench.suite.compare import prepare

    a = _tune_one(tmp_path, monkeypatch, "pose-following", tmp_path / "a")
    b = _tune_one(tmp_path, monkeypatch, "decoupled-pd", tmp_path / "b")
    doc = json.loads(b.read_text())
    doc["tasks"]["line"]["train_seeds"] = [4, 5, 6, 7]  # the same count, other seeds of the training range
    b.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"field 'tasks.line.train_seeds'.*other seeds"):
        prepare([line_task(tmp_path)], None, tuned=[a, b])
    doc.update(effort_weight=0.1)
    b.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"field 'effort_weight' is 0.1 but .* has 0.0: controllers tuned at unequal effort"):
        prepare([line_task(tmp_path)], None, tuned=[a, b])
