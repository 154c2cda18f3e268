"""``pf-gym rerun`` on results folders that changed since the run: an edited controller file (not imported unless
``--allow-changed``), a deleted one (the other variants still re-run), another current directory, and a tampered
results.json (exit 2 naming the file and the field).
"""

from __future__ import annotations

import json

import pytest

from pf_gym.cli import main

CONTROLLER = """
import baselines


class Mine:
    def __init__(self, env):
        self.inner = baselines.make("pose-following", env, profile="fast")

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.inner.predict(obs)
"""

SCENARIO = """
name = "tiny"
[env]
reference = "sine"
dt = 0.01
max_time = 0.3
[run]
seeds = 1
[[starts]]
name = "a"
theta = 0.0
[[variants]]
name = "pf"
controller = "pose-following"
[variants.params]
profile = "fast"
"""


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture
def saved(tmp_path, capsys, monkeypatch):
    """A run of pf and a file controller given by a path relative to the current directory."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "mine.py").write_text(CONTROLLER)
    (work / "s.toml").write_text(SCENARIO)
    monkeypatch.chdir(work)
    rc, _, err = run(
        ["bench", "--scenario", "s.toml", "--controllers", "pf,mine=mine.py:Mine", "--out", "out", "--quiet", "--no-figures"],
        capsys,
    )
    assert rc == 0, err
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # every rerun below runs from another directory
    return work


def test_a_run_reruns_bit_for_bit_from_another_directory(saved, capsys):
    rc, out, err = run(["rerun", saved / "out", "--quiet"], capsys)
    assert rc == 0 and out.startswith("match: 2 episodes"), out + err


def test_an_edited_controller_is_not_imported_unless_allow_changed_and_the_others_rerun(saved, capsys):
    (saved / "mine.py").write_text(CONTROLLER + "\nraise SystemExit('this code must not run')\n")
    rc, out, err = run(["rerun", saved / "out", "--quiet"], capsys)
    assert rc == 1 and "match: 1 episodes" in out
    assert "not re-run: variant 'mine': its code differs from the recorded sha256" in err and "--allow-changed" in err
    assert err.index("not re-run") < len(err)  # said on stderr, before the report
    (saved / "mine.py").write_text(CONTROLLER + "\n# an edit that changes nothing the run used\n")
    rc, out, _ = run(["rerun", saved / "out", "--quiet", "--allow-changed"], capsys)
    assert rc == 1 and "match: 2 episodes" in out and "source changed" in out  # run, and the change still reported


def test_a_deleted_controller_file_leaves_the_builtins_rows_rerunnable(saved, capsys):
    (saved / "mine.py").unlink()
    doc = json.loads((saved / "out" / "results.json").read_text())
    pf = next(r["index"] for r in doc["rows"] if r["variant"] == "pf")
    rc, out, err = run(["rerun", saved / "out", "--index", pf], capsys)
    assert rc == 0 and out.startswith("match: 1 episodes"), out + err
    rc, out, err = run(["rerun", saved / "out", "--quiet"], capsys)
    assert rc == 1 and "match: 1 episodes" in out and "no longer exists" in out and "mine.py" in out


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda t: t[: len(t) // 2], "not JSON"),
        (lambda t: b"\xff\xfe" + t, "not UTF-8"),
        (lambda t: json.dumps({k: v for k, v in json.loads(t).items() if k not in ("rows", "table")}).encode(), "'rows'"),
        (lambda t: _rows(t, lambda r: r.update(seed="0")), "rows[0].seed"),
        (lambda t: _rows(t, lambda r: r.pop("variant")), "rows[0].variant"),
        (lambda t: _rows(t, lambda r: r.update(variant="nobody")), "rows[0].variant 'nobody'"),
        (lambda t: json.dumps([1, 2]).encode(), "expected a JSON object"),
    ],
    ids=["truncated", "not-utf8", "no-rows", "seed-a-string", "no-variant", "unknown-variant", "a-list"],
)
def test_a_tampered_results_json_exits_2_naming_the_file_and_field(saved, capsys, edit, field):
    path = saved / "out" / "results.json"
    path.write_bytes(edit(path.read_bytes()))
    rc, _, err = run(["rerun", path, "--quiet"], capsys)
    assert rc == 2 and field in err and str(path) in err and "Traceback" not in err


def test_an_edited_number_shows_as_a_difference(saved, capsys):
    path = saved / "out" / "results.json"
    doc = json.loads(path.read_text())
    doc["rows"][0]["int_cartesian_error"] *= 1.001
    path.write_text(json.dumps(doc))
    rc, out, _ = run(["rerun", path, "--quiet"], capsys)
    assert rc == 1 and "differences in 1 of 2 episodes" in out and "int_cartesian_error" in out


def _rows(text, change):
    doc = json.loads(text)
    change(doc["rows"][0])
    return json.dumps(doc).encode()


def test_a_rerun_says_on_which_cpus_the_record_and_the_rerun_were_made(saved, capsys):
    """The record keeps the CPU and the CPU type its kernels were compiled for; a re-run elsewhere says so, and with a
    difference says why it may differ; a record made before the CPU was kept is named as such."""
    from pf_gym.algebra.compiled import machine_info

    path = saved / "out" / "results.json"
    doc = json.loads(path.read_text())
    here = machine_info()
    assert (doc["provenance"]["cpu"], doc["provenance"]["llvm_cpu"]) == (here["cpu"], here["llvm_cpu"])
    rc, out, _ = run(["rerun", path, "--quiet"], capsys)
    assert rc == 0 and "recorded on" not in out  # the same machine: nothing to say
    doc["provenance"].update(cpu="Another CPU", llvm_cpu="another-target")
    path.write_text(json.dumps(doc))
    rc, out, _ = run(["rerun", path, "--quiet"], capsys)
    assert rc == 0 and "every number bit for bit" in out  # another CPU is not a difference by itself
    assert (
        f"recorded on Another CPU (kernels for another-target), re-run on {here['cpu']} (kernels for {here['llvm_cpu']})" in out
    )
    assert "round differently" not in out
    doc["rows"][0]["int_cartesian_error"] *= 1.001
    for k in ("cpu", "llvm_cpu"):
        del doc["provenance"][k]  # as a record made before the CPU was kept
    path.write_text(json.dumps(doc))
    rc, out, _ = run(["rerun", path, "--quiet"], capsys)
    assert rc == 1 and "recorded on a CPU the record does not name, re-run on " in out
    assert "kernels compiled for another CPU type may round differently" in out
