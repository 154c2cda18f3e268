"""``pf-gym tune``: equal budgets, determinism, ``bench --tuned`` reproducing the test scores, an objective
that a controller racing θ cannot game, bad spaces refused before any trial, and trials as a pure function."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from pf_gym.bench.run.runner import run_scenario
from pf_gym.bench.run.scenario import from_dict, load_scenario
from pf_gym.bench.tune import space as TS
from pf_gym.bench.tune import study as TU
from pf_gym.bench.tune.tuned import load_tuned
from pf_gym.cli import main
from pf_gym.model.score import FAILURE_PENALTY, W_DEVIATION

pytest.importorskip("optuna")

STUDY1 = ["--scenario", "tracking-vs-following", "--controllers", "pose-tracking,pose-following,decoupled-pd"]
SMALL = ["--trials", "3", "--train-seeds", "2", "--test-seeds", "3", "--quiet"]


@pytest.fixture(scope="module")
def study1(tmp_path_factory):
    """One small tune of study 1 (3 trials, 2 training seeds, 3 test seeds) and a second identical one."""
    root = tmp_path_factory.mktemp("tune")
    outs = []
    for name in ("a", "b"):
        out = root / name
        assert main(["tune", *STUDY1, *SMALL, "--out", str(out)]) == 0
        outs.append(out)
    return outs


def _numbers(doc):
    return {k: v for k, v in doc.items() if k != "provenance"}


def test_a_rerun_writes_the_same_tuned_json_and_every_controller_gets_the_same_budget(study1):
    a, b = (json.loads((p / "tuned.json").read_text()) for p in study1)
    assert _numbers(a) == _numbers(b)  # every number: history, winners, test scores
    assert a["provenance"]["optuna_version"] and a["provenance"]["pf_gym_version"]
    assert a["train_seeds"] == [0, 1] and a["test_seeds"] == [2, 3, 4] and a["sampler"] == {"name": "TPESampler", "seed": 0}
    assert set(a["controllers"]) == {"pose-tracking", "pose-following", "decoupled-pd"}
    for c in a["controllers"].values():
        assert [h["number"] for h in c["history"]] == [0, 1, 2]  # the same number of trials for all
        for h in c["history"]:
            for k, v in h["params"].items():
                e = c["space"][k]
                assert v in e["choices"] if "choices" in e else e["low"] <= v <= e["high"]
        done = [h for h in c["history"] if h["state"] == "COMPLETE"]
        assert c["best_train_score"] == min(h["score"] for h in done)
        assert c["params"] == {**c["fixed_params"], **c["best_params"]}
        t = c["test_score"]
        assert t["n"] == 3 and t["ci95_low"] < t["mean"] < t["ci95_high"] and t["mean"] == pytest.approx(np.mean(t["values"]))
    assert a["controllers"]["pose-tracking"]["env"] == {"timing_law": 14.445}  # T stays the scenario's
    assert set(a["controllers"]["pose-following"]["space"]) == {"kp", "kv", "k_theta", "profile"}
    assert a["controllers"]["decoupled-pd"]["default_params"]["kp"] == 3.0
    assert (study1[0] / "history.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| pose-following |" in (study1[0] / "summary.md").read_text()


def test_the_history_holds_real_scores_an_independent_rerun_of_the_winner_gives_its_training_score(study1):
    doc = json.loads((study1[0] / "tuned.json").read_text())
    c = doc["controllers"]["pose-tracking"]
    sc = from_dict(doc["scenario_resolved"]).replace(seed=0, seeds=2)
    v = {"name": "w", "controller": c["spec"], "params": c["params"], "env": c["env"]}
    rows = run_scenario(sc.replace(variants=[v]), progress=False).rows
    own = [r["score"] + W_DEVIATION * r["int_lag_error"] for r in rows]  # the objective, written out here
    assert sum(own) / len(own) == c["best_train_score"]
    assert doc["scenario_resolved"]["env"]["arrival_radius"] == 0.01
    assert [d["type"] for d in doc["scenario_resolved"]["env"]["disturbances"]] == ["random_pulse"]


@pytest.mark.slow  # a study, then its test scores
def test_bench_tuned_reproduces_the_test_scores_and_records_where_the_parameters_came_from(study1, tmp_path, capsys):
    path = study1[0] / "tuned.json"
    out = tmp_path / "bench"
    rc = main(["bench", "--tuned", str(path), "--out", str(out), "--quiet", "--no-figures"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "reproduces the test score of tuned.json" in cap.out
    doc, res = json.loads(path.read_text()), json.loads((out / "results.json").read_text())
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    for label, c in doc["controllers"].items():
        name = f"tuned:{label}"
        rows = [r for r in res["rows"] if r["variant"] == name]
        assert [r["seed"] for r in rows] == doc["test_seeds"]
        assert [r["score"] + W_DEVIATION * r["int_lag_error"] for r in rows] == c["test_score"]["values"]
        prov = res["resolved"][name]["controller"]
        assert prov["tuned_from"] == {"path": str(path.resolve()), "sha256": digest, "label": label}
        assert all(prov["params"][k] == v for k, v in c["params"].items())
        assert res["tuned"]["controllers"][name]["reproduced"] is True
    assert load_tuned(path)["pose-tracking"]["env"] == {"timing_law": 14.445}


def test_bench_tuned_says_when_the_file_no_longer_matches(study1, tmp_path, capsys):
    doc = json.loads((study1[0] / "tuned.json").read_text())
    doc["controllers"]["pose-following"]["test_score"]["values"][0] += 1e-9  # as if the code had changed
    path = tmp_path / "tuned.json"
    path.write_text(json.dumps(doc))
    rc = main(["bench", "--tuned", str(path), "--out", str(tmp_path / "b"), "--quiet", "--no-figures"])
    cap = capsys.readouterr()
    assert rc == 1 and "DIFFERS FROM" in cap.out and "tuned:pose-following" in cap.err


def test_bench_tuned_on_another_scenario_next_to_the_scenarios_variants(study1, tmp_path, capsys):
    out = tmp_path / "paper"
    rc = main(
        ["bench", "--tuned", str(study1[0]), "--scenario", "tracking-vs-following", "--controllers", "tracking"]
        + ["--out", str(out), "--quiet", "--no-figures", "--max-time", "2"]
    )
    assert rc == 0, capsys.readouterr().err
    res = json.loads((out / "results.json").read_text())
    assert [v["name"] for v in res["scenario"]["variants"]] == [
        "tuned:pose-tracking",
        "tuned:pose-following",
        "tuned:decoupled-pd",
        "tracking",
    ]
    assert res["resolved"]["tuned:pose-tracking"]["env"]["timing_law"] == 14.445  # the scenario's T for its spec
    assert "tuned_from" not in res["resolved"]["tracking"]["controller"]
    assert res["tuned"]["controllers"]["tuned:pose-tracking"]["reproduced"] is None


# --------------------------------------------------------------------------- the objective
RACER = '''
import numpy as np
from baselines import PoseFollowing


class Lazy:
    """Pose-following whose wrench is scaled by 1 - lazy and whose θ gets lazy * 10 more acceleration."""

    batched = True
    tunable = {"lazy": [0.0, 1.0]}

    def __init__(self, env, lazy=0.0):
        self.pf = PoseFollowing(env)
        self.lazy = float(lazy)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        a, _ = self.pf.predict(observation)
        a = np.array(a, dtype=float)
        a[..., :6] *= 1.0 - self.lazy
        a[..., 6] += 10.0 * self.lazy
        return a, state
'''

LINE = """
name = "line"
[env]
reference = "line"
dt = 1e-2
max_time = 20.0
arrival_radius = false  # no arrival judgement: the composite score alone (the env's default would judge it)
[run]
convergence_threshold = 1e-2
[[starts]]
name = "near"
random_start = {radius = 0.05, max_angle = 0.1, theta = [0.0, 0.0]}
[[variants]]
name = "lazy"
controller = "lazy.py:Lazy"
"""


def test_racing_theta_scores_well_on_the_score_alone_but_not_on_the_tuning_objective(tmp_path, monkeypatch, capsys):
    """A controller may race θ and leave the body behind (lazy = 1): the composite score prefers it, tune does not."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lazy.py").write_text(RACER)
    (tmp_path / "line.toml").write_text(LINE)
    sc = load_scenario(tmp_path / "line.toml")
    both = [{"name": f"l{k}", "controller": "lazy.py:Lazy", "params": {"lazy": k}} for k in (0.0, 1.0)]
    rows = run_scenario(sc.replace(variants=both, seeds=2), progress=False).by_variant()
    honest, racer = rows["l0.0"], rows["l1.0"]
    assert max(r["score"] for r in racer) < min(r["score"] for r in honest)  # the score alone is gamed
    assert all(r["int_transverse_distance"] < 0.1 for r in racer)
    # the tuning scenario: reaching θf off the path is a failure
    t = TU.tuning_scenario(sc)
    assert t.env["arrival_radius"] == sc.run.convergence_threshold
    rows = run_scenario(t.replace(variants=both, seeds=2), progress=False).by_variant()
    assert all(r["failure"] == "finished off the path" for r in rows["l1.0"])
    assert min(TU.episode_value(r) for r in rows["l1.0"]) > FAILURE_PENALTY + t.env["max_time"]
    assert max(TU.episode_value(r) for r in rows["l0.0"]) < 20.0
    # end to end: tune picks the honest controller
    rc = main(
        ["tune", "--scenario", "line.toml", "--trials", "4", "--train-seeds", "2", "--test-seeds", "2", "--quiet"]
        + ["--out", "o"]
    )
    assert rc == 0, capsys.readouterr().err
    c = json.loads((tmp_path / "o" / "tuned.json").read_text())["controllers"]["lazy"]
    assert {h["params"]["lazy"] for h in c["history"]} == {0.0, 1.0}  # both were tried
    assert c["best_params"] == {"lazy": 0.0}
    by = {h["params"]["lazy"]: h for h in c["history"]}
    assert by[1.0]["failed_episodes"] == 2 and by[0.0]["failed_episodes"] == 0


def test_the_lag_term_charges_the_distance_to_the_path_that_d_perp_misses():
    """The tuning score's integrals bound the harness's contour integral (closest-point search, independent of d⊥):
    ∫contour ≤ ∫d⊥ + ∫|lag| on every episode, while d⊥ alone falls short of it on some."""
    sc = TU.tuning_scenario(load_scenario("tracking-vs-following"))
    vs = [
        {"name": "pt", "controller": "pose-tracking", "params": {}, "env": {"timing_law": 14.445}},
        {"name": "pd", "controller": "decoupled-pd", "params": {}},
        {"name": "soft", "controller": "pose-following", "params": {"kp": 0.5, "kv": 0.5}},
    ]
    rows = run_scenario(sc.replace(variants=vs, seeds=3), progress=False).rows
    for r in rows:
        assert r["int_contour_error"] <= r["int_transverse_distance"] + r["int_lag_error"]
        assert TU.episode_value(r) == r["score"] + W_DEVIATION * r["int_lag_error"]
    short = [r for r in rows if r["int_contour_error"] > r["int_transverse_distance"] + 0.05]
    assert short, "d⊥ alone would charge the whole distance to the path: the lag term would not be needed"
    row = {"status": "completed", "score": 3.0, "int_lag_error": 0.25}
    assert TU.episode_value({**row, "status": "error"}) is None and TU.episode_value({**row, "score": None}) is None


# --------------------------------------------------------------------------- bad input before any trial
@pytest.mark.parametrize(
    "extra, message",
    [
        (["--space", "pose-following.kp=5:1"], "low < high"),
        (["--space", "pose-following.kp=0:10:log"], "a log range needs low > 0"),
        (["--space", "pose-following.kp=1:10:cubic"], "expected low:high"),
        (["--space", "pose-following.gain=1:10"], "unknown parameter(s) ['gain']"),
        (["--space", "lqr.kp=1:10"], "--space: unknown controller(s) ['lqr']"),
        (["--space", "pose-following.profile=[]"], "choices must be a non-empty list"),
        (["--space", "pose-following.profile=[fast, warp]"], "unknown profile 'warp'"),
        (["--space", "pose-following.kp=1:2", "--space", "pose-following.kp=1:3"], "given twice"),
        (["--space", "pose-following.kp=1:10", "--param", "pose-following.kp=3"], "both fixed"),
        (["--train-seeds", "0:4", "--test-seeds", "3:9"], "must not overlap"),
        (["--train-seeds", "4:2"], "--train-seeds: expected N"),
        (["--test-seeds", "x"], "--test-seeds: expected N"),
    ],
)
def test_bad_spaces_and_seeds_are_errors_before_any_trial(extra, message, tmp_path, capsys):
    out = tmp_path / "never"
    rc = main(["tune", *STUDY1, "--trials", "2", "--quiet", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert rc == 2 and message in err, err
    assert not out.exists()


def test_a_controller_with_nothing_to_tune_is_an_error(tmp_path, capsys):
    (tmp_path / "plain.py").write_text(
        "class Plain:\n    def __init__(self, env, k=1.0):\n        pass\n    def predict(self, o, state=None, episode_start=None, deterministic=True):\n        return o[..., :7] * 0, state\n"
    )
    argv = ["tune", "--scenario", "tracking-vs-following", "--controllers", f"p={tmp_path / 'plain.py'}:Plain", "--trials", "1"]
    assert main(argv) == 2 and "declares no tunable parameters" in capsys.readouterr().err
    assert main(argv + ["--space", "p.k=0.5:2", "--max-time", "0.05", "--quiet", "--out", str(tmp_path / "o")]) == 0
    doc = json.loads((tmp_path / "o" / "tuned.json").read_text())
    assert doc["controllers"]["p"]["space"] == {"k": {"low": 0.5, "high": 2.0, "log": False}}


def test_space_parsing_and_fixed_parameters_leave_the_space():
    got = TS.parse_space(
        ["a.kp=0.5:50:log", "a.kv=1:2", "a.profile=[fast, medium]", 'b.x=["u", "v"]', "my.mod:C.k=1e-3:1e-1:log"]
    )
    assert got == {
        "a": {
            "kp": {"low": 0.5, "high": 50.0, "log": True},
            "kv": {"low": 1.0, "high": 2.0, "log": False},
            "profile": {"choices": ["fast", "medium"]},
        },
        "b": {"x": {"choices": ["u", "v"]}},
        "my.mod:C": {"k": {"low": 1e-3, "high": 1e-1, "log": True}},
    }
    space = TS.controller_space("pf", "pose-following", {"profile": "progressive"})
    assert set(space) == {"k_theta", "kp", "kv"}
    pts = TS.probe_points(TS.controller_space("pf", "pose-following", {}))
    # every preset, and None: the task's pace (what the other built-ins run at)
    assert {p["profile"] for p in pts} == {None, "slow", "fast", "sinusoidal", "progressive", "medium", "conservative"}
    assert sorted({p["kp"] for p in pts}) == pytest.approx([0.1, np.sqrt(0.1 * 100.0), 100.0])  # ends and geometric middle


# --------------------------------------------------------------------------- the seeds of study 1, trials as a pure function
def test_study1_tuning_keeps_the_plant_and_draws_a_pulse_per_seed():
    sc = load_scenario("tracking-vs-following")
    t = TU.tuning_scenario(sc)
    same = {k: v for k, v in sc.env.items() if k != "disturbances"}
    assert {k: v for k, v in t.env.items() if k not in ("disturbances", "arrival_radius")} == same
    assert [s.spec for s in t.starts] == [s.spec for s in sc.starts]
    rows = run_scenario(t.replace(seeds=2, variants=[t.variant("progressive")]), progress=False).rows
    assert rows[0]["score"] != rows[1]["score"]  # the seeds draw different disturbances
    plain = run_scenario(sc.replace(seeds=2, variants=[sc.variant("progressive")]), progress=False).rows
    assert plain[0]["score"] == plain[1]["score"]  # the paper's episode is the same for every seed
    assert TU.draws_per_seed(t) and not TU.draws_per_seed(sc) and not TU.draws_per_seed(load_scenario("stability"))
    rs = from_dict(
        {
            "name": "r",
            "starts": [{"name": "s", "random_start": True}],
            "variants": [{"name": "f", "controller": "pose-following"}],
        }
    )
    assert TU.draws_per_seed(rs)


def test_a_trial_is_a_pure_function_batching_and_workers_do_not_change_it():
    sc = TU.tuning_scenario(load_scenario("tracking-vs-following")).replace(max_time=3.0)
    sd = sc.to_dict()
    vs = [
        {"name": "a", "controller": "pose-tracking", "params": {"kp": 20.0}, "env": {"timing_law": 14.445}},
        {"name": "b", "controller": "decoupled-pd", "params": {"kv": 7.0}, "env": {}},
    ]
    seeds = range(5, 8)
    together = TU.evaluate(sd, vs, seeds)
    alone = {v["name"]: TU.evaluate(sd, [v], seeds)[v["name"]] for v in vs}
    pooled = TU.evaluate(sd, vs, seeds, workers=2)
    for name in ("a", "b"):
        assert together[name].values == alone[name].values == pooled[name].values
        assert len(together[name].values) == 3 and together[name].value is not None


def test_an_interrupted_tune_keeps_its_finished_trials(monkeypatch, tmp_path):
    from pf_gym.bench.tune import report as TR

    plan = TU.prepare(load_scenario("tracking-vs-following").replace(max_time=1.0), "decoupled-pd", {}, {}, range(2), range(2, 4))
    real, calls = TU.evaluate, []

    def flaky(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(TU, "evaluate", flaky)
    res = TU.tune(plan, 5, progress=False)
    assert res.interrupted and len(res.results[0].history) == 2 and res.results[0].test is None
    paths, doc = TR.write_outputs(res, tmp_path)
    assert "tuned.partial.json" in paths and not (tmp_path / "tuned.json").exists()
    assert doc["complete"] is False and doc["trials_per_controller"] == {"decoupled-pd": 2}
    assert load_tuned(tmp_path / "tuned.partial.json")["decoupled-pd"]["params"] == doc["controllers"]["decoupled-pd"]["params"]


def test_the_readme_section_runs_as_written(tmp_path, capsys):
    """The commands of the README's "Equal tuning effort", with 2 trials, fewer seeds and another output folder."""
    import re
    import shlex
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Equal tuning effort") :]
    block = re.search(r"```bash\n(.*?)\n```", section, flags=re.S).group(1)
    commands = [shlex.split(line) for line in block.splitlines() if line.startswith("pf-gym ")]
    assert [c[1] for c in commands] == ["tune", "bench"]
    for argv in commands:
        argv = [a.replace("runs/", f"{tmp_path}/") for a in argv[1:]]
        if argv[0] == "tune":
            argv[argv.index("--trials") + 1] = "2"
            argv += ["--train-seeds", "2", "--test-seeds", "2"]
        argv += ["--quiet"] + (["--no-figures"] if argv[0] == "bench" else [])
        rc = main(argv)
        cap = capsys.readouterr()
        assert rc == 0, cap.err
    assert cap.out.count("reproduces the test score of tuned.json") == 3


def test_a_spec_named_on_the_command_line_meets_the_env_the_scenario_gives_it(tmp_path, capsys):
    out = tmp_path / "b"
    argv = ["bench", "--scenario", "tracking-vs-following", "--controllers", "pose-tracking,decoupled-pd"]
    assert main(argv + ["--max-time", "0.2", "--quiet", "--no-figures", "--out", str(out)]) == 0, capsys.readouterr().err
    resolved = json.loads((out / "results.json").read_text())["resolved"]
    assert resolved["pose-tracking"]["env"]["timing_law"] == 14.445  # the scenario's "tracking" variant's T
    assert resolved["decoupled-pd"]["env"]["timing_law"] is None  # no variant of the scenario uses it: the plain env
