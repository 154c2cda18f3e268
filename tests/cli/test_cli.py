"""The ``pf-gym`` command line: help, argument errors, and reduced-horizon smoke runs of
every subcommand into a temporary directory (the files exist and parse)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import types

import pytest

from pf_gym.cli import main


def run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("cmd", [[], ["reproduce"], ["bench"], ["montecarlo"], ["rerun"]])
def test_help_on_every_command(cmd, capsys):
    rc, out, _ = run(cmd + ["--help"], capsys)
    assert rc == 0 and "usage: pf-gym" in out
    if cmd and cmd != ["rerun"]:
        assert "--out" in out and "--workers" in out and "--quiet" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["bench", "--scenario", "stability", "--seeds", "0"], "--seeds must be a positive integer"),
        (
            ["bench", "--scenario", "nowhere"],
            "--scenario: unknown scenario 'nowhere'; valid names: ['anisotropic-stability', 'stability'",
        ),
        (
            ["bench", "--scenario", "stability", "--controllers", "fast,lqr"],
            "--controllers: unknown controller 'lqr'; valid: the scenario's variants",
        ),
        (["bench", "--scenario", "stability", "--workers", "-1"], "--workers must be a positive integer"),
        (["reproduce", "everything"], "invalid choice: 'everything'"),
        (["montecarlo", "--starts", "10", "--profile", "warp"], "unknown profile 'warp'"),
        (["montecarlo", "--starts", "10", "--reference", "moebius"], "unknown reference name 'moebius'"),
        (["montecarlo", "--starts", "x"], "--starts must be a positive integer"),
        (["montecarlo", "--starts", "5", "--max-time", "-3"], "--max-time must be a positive"),
        (["montecarlo", "--starts", "2", "--controller", "nope.py:X"], "'nope.py:X': no file 'nope.py'"),
        (["montecarlo", "--starts", "2", "--param", "other.kp=3"], "--param: unknown variant(s) ['other']"),
        (["rerun", "/nonexistent/results.json"], "cannot read '/nonexistent/results.json'"),
    ],
)
def test_bad_arguments_name_the_argument(argv, message, capsys):
    rc, _, err = run(argv, capsys)
    assert rc == 2 and message in err


def test_no_command_prints_help(capsys):
    rc, out, _ = run([], capsys)
    assert rc == 2 and "reproduce" in out


def test_bench_smoke(tmp_path, capsys):
    out = tmp_path / "bench"
    rc, stdout, _ = run(
        [
            "bench",
            "--scenario",
            "tracking-vs-following",
            "--controllers",
            "progressive,tracking,decoupled-pd",
            "--seeds",
            "2",
            "--max-time",
            "1.5",
            "--out",
            str(out),
            "--quiet",
        ],
        capsys,
    )
    assert rc == 0  # every episode times out at 1.5 s: timeouts are results, not errors
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["variant"], r["seed"]) for r in rows] == [
        (v, s) for v in ("progressive", "tracking", "decoupled-pd") for s in ("0", "1")
    ]
    assert all(r["status"] == "timeout" and float(r["duration"]) == pytest.approx(1.5) for r in rows)
    doc = json.loads((out / "results.json").read_text())
    assert doc["provenance"]["pf_gym_version"] and "git_commit" in doc["provenance"]
    assert doc["seeds"] == [0, 1] and doc["scenario"]["env"]["max_time"] == 1.5
    assert doc["resolved"]["tracking"]["env"]["timing_law"] == 14.445
    assert doc["resolved"]["progressive"]["controller"]["params"]["profile"] == "progressive"
    assert (out / "metrics.md").read_text().count("\n|") >= 4
    assert (out / "figures" / "fig2_tracking_vs_following.png").stat().st_size > 10_000
    assert "following, progressive" in stdout and "results in" in stdout


@pytest.mark.slow  # both studies, end to end
def test_reproduce_smoke_each_study_writes_the_claims(tmp_path, capsys):
    out = tmp_path / "all"
    rc, stdout, _ = run(["reproduce", "all", "--max-time", "0.6", "--out", str(out), "--quiet", "--workers", "2"], capsys)
    assert rc == 1  # truncated runs cannot bear the claims out
    claims = json.loads((out / "claims.json").read_text())
    assert [c["id"] for c in claims] == ["1", "2", "3", "4", "5a", "5b", "5c", "6", "D1", "D2", "D3", "D4", "D5", "D6"]
    keys = {"id", "title", "claim", "tests", "summary", "evidence", "passed"}
    assert all(set(c) - {"seconds"} == keys for c in claims)
    # --max-time truncates the studies, not the design checks: those still pass (D6 needs the invariant metrics)
    assert all(c["passed"] is not False for c in claims if c["id"].startswith("D"))
    assert all(c["passed"] is False for c in claims if c["id"] in ("1", "3", "5b"))
    for study, n_claims, figs in (
        ("tracking-vs-following", 4, ["fig2_tracking_vs_following.png"]),
        ("stability", 4, ["fig1a_motions.png", "fig1b_theta_dot.png", "fig1c_lambda_ablation.png"]),
    ):
        d = out / study
        assert len(json.loads((d / "claims.json").read_text())) == n_claims
        assert "| # " in (d / "claims.md").read_text() and "| evidence" in (d / "claims.md").read_text()
        doc = json.loads((d / "results.json").read_text())
        assert doc["scenario"]["name"] == study and doc["run"]["workers"] == 2
        for f in figs:
            assert (d / "figures" / f).stat().st_size > 10_000
    assert "## Claims" in stdout and "FAIL" in stdout and "## Design checks" in stdout
    assert "| tests " in stdout and "controller" in stdout and "θ-law" in stdout


def test_reproduce_checks_runs_the_design_checks_only(tmp_path, capsys):
    out = tmp_path / "checks"
    rc, stdout, _ = run(["reproduce", "checks", "--out", str(out), "--quiet"], capsys)
    assert rc == 0
    claims = json.loads((out / "claims.json").read_text())
    assert [c["id"] for c in claims] == ["D1", "D2", "D3", "D4", "D5", "D6"]
    assert not (out / "stability").exists() and "## Design checks  (6 checks" in stdout
    assert all(c["evidence"] in (out / "claims.md").read_text() for c in claims)


def test_montecarlo_smoke(tmp_path, capsys):
    out = tmp_path / "mc"
    rc, stdout, _ = run(["montecarlo", "--starts", "3", "--max-time", "14", "--seed", "7", "--out", str(out), "--quiet"], capsys)
    assert rc == 0
    doc = json.loads((out / "results.json").read_text())
    mc = doc["montecarlo"]
    assert mc["starts"] == 3 and 0 <= mc["wilson95"][0] <= mc["success_rate"] <= mc["wilson95"][1] <= 1
    assert [r["seed"] for r in doc["rows"]] == [7, 8, 9]
    failures = json.loads((out / "failures.json").read_text())
    assert len(failures) == 3 - mc["successes"]
    assert "Wilson interval" in stdout
    # a horizon too short to converge: every start fails and is saved with its seed
    out2 = tmp_path / "mc2"
    rc, _, _ = run(["montecarlo", "--starts", "2", "--max-time", "0.2", "--out", str(out2), "--quiet"], capsys)
    failures = json.loads((out2 / "failures.json").read_text())
    assert rc == 0 and [f["seed"] for f in failures] == [0, 1]
    assert failures[0]["reset"]["options"]["random_start"]["radius"] == 3.0


def test_speed_delegates_to_the_speed_module(monkeypatch):
    seen = {}
    fake = types.ModuleType("pf_gym.bench.speed.throughput")
    fake.main = lambda argv: seen.setdefault("argv", argv) and 0
    fake.TARGETS, fake.Args, fake.Row, fake.parse_args, fake.run = {}, None, None, None, None  # the package's face
    monkeypatch.setitem(sys.modules, "pf_gym.bench.speed.throughput", fake)
    import pf_gym.bench.speed as speed_package  # with the fake in place, whether or not the real module was loaded

    monkeypatch.setattr(speed_package, "throughput", fake, raising=False)
    assert main(["speed", "--quick", "x"]) == 0
    assert seen["argv"] == ["--quick", "x"]


def test_python_dash_m_entry_point():
    r = subprocess.run([sys.executable, "-m", "pf_gym", "reproduce", "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "tracking-vs-following" in r.stdout
