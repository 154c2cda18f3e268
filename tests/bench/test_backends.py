"""The backend interface without Ray: per-episode results bit for bit across in-process runs, process pools of any
size, any chunking and any order in which the chunks finish; a worker killed mid-chunk retried with nothing lost
or counted twice, and recorded as an error with its reason once the retries are spent; the journal written as
chunks arrive, read, re-run and recovered after the run was killed outright."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest
from _backend_helpers import drawing, killer_file, same_rows, scenario

from pf_gym.bench.run import backends as B
from pf_gym.bench.run import journal as J
from pf_gym.bench.run.results import save_run
from pf_gym.bench.run.runner import plan, run_scenario, run_task
from pf_gym.cli import main


@pytest.fixture(scope="module")
def reference():
    """The in-process run: one chunk per variant."""
    return run_scenario(scenario(), progress=False)


@pytest.mark.parametrize("workers, chunks", [(1, 5), (2, None), (2, 6), (3, 1)])
def test_rows_are_bit_identical_for_any_workers_and_chunking(reference, workers, chunks):
    res = run_scenario(scenario(), workers=workers, chunks=chunks, progress=False)
    same_rows(reference, res)
    n_chunks = len(res.chunks)
    assert n_chunks == len(plan(scenario(), workers if workers > 1 else 1, chunks))


def test_rows_do_not_depend_on_the_order_the_chunks_finish(reference):
    """Chunks of one episode each, run in a shuffled order and delivered in it: the same rows as one batch."""
    sc = scenario()
    tasks = plan(sc, 1, chunks=12)
    assert max(len(t["episodes"]) for t in tasks) == 1
    random.Random(3).shuffle(tasks)
    got: dict = {}
    order = []

    def deliver(chunk):
        order.append(chunk.task["id"])
        for i, r in chunk.rows:
            assert i not in got
            got[i] = r

    B.make("process", 1).run(B.Work(run_task, sc.to_dict(), None), tasks, deliver)
    assert order == [t["id"] for t in tasks] and order != sorted(order)
    rows = [got[i] for i in sorted(got)]
    for a, b in zip(reference.rows, rows):
        b = dict(b)
        traj = b.pop("trajectory")
        assert {k: v for k, v in a.items()} == b
        for col, arr in reference.trajectories[a["index"]].items():
            assert (arr == traj[col]).all()


def test_a_worker_killed_mid_chunk_is_replaced_and_its_chunk_run_again(reference, tmp_path, capfd):
    d = drawing()
    marker = tmp_path / "died-once"
    d["variants"][0] = {"name": "pf", "controller": f"{killer_file(tmp_path)}:Killer", "params": {"marker": str(marker)}}
    res = run_scenario(from_dict_(d), workers=2, progress=False)
    assert marker.exists()  # a worker did die (SIGKILL to itself at its 10th period)
    err = capfd.readouterr().err
    assert "died (killed by SIGKILL) while running this chunk; running it again (attempt 2)" in err
    assert sorted(c["attempts"] for c in res.chunks).count(2) == 1 and not res.errors()
    same_rows(reference, res)  # the killer is pose-following itself: the reference's rows, each episode once


def test_a_chunk_whose_worker_always_dies_becomes_errors_naming_why_and_the_rest_completes(reference, tmp_path):
    d = drawing()
    d["variants"][0] = {"name": "pf", "controller": f"{killer_file(tmp_path)}:Killer", "params": {"mode": "always"}}
    res = run_scenario(from_dict_(d), workers=2, retries=1, progress=False)
    bad = res.errors()
    assert {r["variant"] for r in bad} == {"pf"} and len(bad) == len([r for r in reference.rows if r["variant"] == "pf"])
    assert all("died (killed by SIGKILL) while running this chunk, 2 times" in r["failure"] for r in bad)
    assert all(c["attempts"] == 2 and c["error"] for c in res.chunks if c["variant"] == "pf")
    ok = [r for r in res.rows if r["variant"] == "pd"]
    assert ok == [r for r in reference.rows if r["variant"] == "pd"]


def from_dict_(d):
    from pf_gym.bench.run.scenario import from_dict

    return from_dict(d)


# --------------------------------------------------------------------------- the journal
def test_the_journal_holds_each_chunk_as_it_arrives_and_save_run_replaces_it(reference, tmp_path):
    path = tmp_path / J.FILE
    seen = []
    real = J.Journal.append

    def spy(self, chunk):
        real(self, chunk)
        seen.append(len(J.read(path)["rows"]))  # on disk at once, not at the end

    J.Journal.append = spy
    try:
        res = run_scenario(scenario(), workers=2, chunks=3, progress=False, journal=path)
    finally:
        J.Journal.append = real
    assert seen == sorted(seen) and seen[-1] == len(reference.rows) and len(seen) == len(res.chunks) == 6
    doc = J.read(path)
    assert doc["rows"] == json.loads(json.dumps([{k: v for k, v in r.items()} for r in res.rows]))
    assert doc["seeds"] == res.scenario.run.seed_list and set(doc["resolved"]) == {"pf", "pd"}
    save_run(res, tmp_path, figures=False)
    assert not path.exists() and json.loads((tmp_path / "results.json").read_text())["run"]["chunks"]


def test_a_cut_last_line_is_ignored_and_a_damaged_journal_is_named(tmp_path):
    path = tmp_path / J.FILE
    run_scenario(scenario(seeds=2), chunks=2, progress=False, journal=path)
    n = len(J.read(path)["rows"])
    with open(path, "a") as f:
        f.write('{"chunk": 9, "rows": [{"ind')  # the line being written when the machine went down
    assert len(J.read(path)["rows"]) == n
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "garbage", *lines[1:]]) + "\n")
    with pytest.raises(ValueError, match="line 2 is not JSON"):
        J.read(path)
    (tmp_path / "other.jsonl").write_text('{"a": 1}\n')
    with pytest.raises(ValueError, match="not a pf_gym journal"):
        J.read(tmp_path / "other.jsonl")


def _popen(argv, cwd):
    return subprocess.Popen(
        [sys.executable, "-m", "pf_gym", *map(str, argv)],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.mark.slow  # a run killed, re-run and recovered
def test_a_run_killed_outright_keeps_its_finished_chunks_which_rerun_compares_and_recover_saves(tmp_path, capsys):
    out = tmp_path / "run"
    p = _popen(["montecarlo", "--starts", "400", "--workers", "2", "--out", out, "--quiet"], tmp_path)
    try:
        t0 = time.monotonic()
        while not (out / J.FILE).exists() or len((out / J.FILE).read_text().splitlines()) < 3:
            assert p.poll() is None, p.communicate()
            assert time.monotonic() - t0 < 240, "no chunk arrived"
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGKILL)  # no handler runs: only what was on disk survives
        p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert not (out / "results.json").exists()
    doc = J.read(out)
    n = len(doc["rows"])
    assert 0 < n < 400 and doc["run"]["crashed"] and doc["run"]["planned_episodes"] == 400
    assert len({r["index"] for r in doc["rows"]}) == n
    assert main(["rerun", str(out), "--quiet"]) == 0
    assert f"match: {n} episodes, every number bit for bit" in capsys.readouterr().out
    assert main(["rerun", str(out), "--recover"]) == 0
    assert f"recovered {n} of 400 episodes" in capsys.readouterr().out
    saved = json.loads((out / "results.json").read_text())
    assert saved["rows"] == doc["rows"] and saved["run"]["interrupted"] and saved["recovered_from"] == J.FILE
    assert main(["rerun", str(out / "results.json"), "--quiet"]) == 0  # the recovered file re-runs too
    assert main(["rerun", str(out), "--recover"]) == 2  # once


def test_backend_options_are_checked_before_anything_runs(tmp_path, capsys, monkeypatch):
    import pf_gym.bench.run.runner as R

    monkeypatch.setattr(R, "run_batch", lambda *a, **k: pytest.fail("an episode ran"))
    out = tmp_path / "o"
    rc = main(["bench", "--scenario", "tracking-vs-following", "--address", "auto", "--out", str(out), "--quiet"])
    assert rc == 2 and "--address 'auto' is the address of a Ray cluster: give it with --backend ray" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError, match="address is for backend 'ray'"):
        run_scenario(scenario(), address="auto", progress=False)
    with pytest.raises(ValueError, match="retries must be an integer >= 0"):
        run_scenario(scenario(), retries=-1, progress=False)
    monkeypatch.setattr("pf_gym.bench.run.backends.ray_cluster.available", lambda: False)
    rc = main(["montecarlo", "--starts", "2", "--backend", "ray", "--out", str(out), "--quiet"])
    assert rc == 2 and "--backend ray needs Ray: pip install 'pf_gym[ray]'" in capsys.readouterr().err


def test_an_address_where_no_cluster_answers_is_a_usage_error_before_any_work(tmp_path, capsys, monkeypatch):
    import socket

    import pf_gym.bench.run.runner as R

    monkeypatch.setattr(R, "run_batch", lambda *a, **k: pytest.fail("an episode ran"))
    monkeypatch.setattr("pf_gym.bench.run.backends.ray_cluster.available", lambda: True)  # the check needs no Ray
    with socket.socket() as s:  # a port nothing listens on: bound, then released
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "o"
    for address, says in (
        (f"127.0.0.1:{port}", f"--address '127.0.0.1:{port}': no Ray cluster answers there (Connection refused)"),
        ("headnode", "--address 'headnode': expected HOST:PORT"),
        ("h:99999", "--address 'h:99999': expected HOST:PORT"),
    ):
        rc = main(["montecarlo", "--starts", "2", "--backend", "ray", "--address", address, "--out", str(out), "--quiet"])
        assert rc == 2 and says in capsys.readouterr().err
        assert not out.exists()


TORCH_CONTROLLER = """
import torch

import baselines

torch.nn.init.orthogonal_(torch.empty(64, 64))  # a parallel region of torch's, in whichever process imports this file


class Mine:
    def __init__(self, env):
        torch.nn.init.orthogonal_(torch.empty(64, 64))  # as a saved model's policy initialises its weights when loaded
        self.inner = baselines.make("pose-following", env)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.inner.predict(obs)
"""


@pytest.mark.slow  # a command with two workers and torch
def test_workers_forked_after_torch_ran_in_the_parent_do_not_hang(tmp_path):
    """torch's OpenMP pool does not survive a fork: a worker forked after the parent ran a parallel region (the
    controller check imports the controller's file) waited forever in its own first one (seen with a learned
    controller and ``--workers 2``). torch is multi-threaded here, as it is by default outside the tests."""
    pytest.importorskip("torch")
    (tmp_path / "mine.py").write_text(TORCH_CONTROLLER)
    env = {**os.environ, "OMP_NUM_THREADS": "2", "MKL_NUM_THREADS": "2"}
    argv = ["bench", "--scenario", "tracking-vs-following", "--controllers", f"mine={tmp_path / 'mine.py'}:Mine",
            "--seeds", "4", "--workers", "2", "--max-time", "0.2", "--no-figures", "--quiet", "--out", tmp_path / "out"]  # fmt: skip
    p = subprocess.Popen([sys.executable, "-m", "pf_gym", *map(str, argv)], cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    try:
        _, err = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        pytest.fail("the run hung: a forked worker waits for torch's threads")
    assert p.returncode == 0, err[-2000:]
    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    assert doc["run"]["workers"] == 2 and {r["variant"] for r in doc["rows"]} == {"mine"} and not doc["errors"]


# --------------------------------------------------------------------------- a worker that hangs
SLOW = '''
import time

import baselines


class Slow:
    """Pose-following that takes ``pause`` seconds per period; from period ``hang_at`` on, an hour (a hung solver)."""

    batched = True

    def __init__(self, env, pause=0.0, hang_at=0, profile="fast"):
        self.inner = baselines.make("pose-following", env, profile=profile)
        self.profile = self.inner.profile
        self.pause, self.hang_at, self.calls = pause, hang_at, 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        time.sleep(3600 if self.hang_at and self.calls >= self.hang_at else self.pause)
        return self.inner.predict(obs)
'''


def test_a_hung_worker_is_given_up_after_the_stall_timeout_and_a_slow_one_is_not(reference, tmp_path, capfd):
    (tmp_path / "slow.py").write_text(SLOW)
    d = drawing()
    d["variants"][0] = {"name": "pf", "controller": f"{tmp_path / 'slow.py'}:Slow", "params": {"hang_at": 10}}
    t0 = time.monotonic()
    res = run_scenario(from_dict_(d), workers=2, stall_timeout=1.5, progress=False)
    assert time.monotonic() - t0 < 30  # not the hour
    bad = res.errors()
    assert {r["variant"] for r in bad} == {"pf"} and len(bad) == len([r for r in reference.rows if r["variant"] == "pf"])
    assert all("finished no period of its batch for 1.5 s" in r["failure"] and "not run again" in r["failure"] for r in bad)
    assert all(c["attempts"] == 1 for c in res.chunks if c["variant"] == "pf")
    assert [r for r in res.rows if r["variant"] == "pd"] == [r for r in reference.rows if r["variant"] == "pd"]
    assert "--stall-timeout" in capfd.readouterr().err
    # 20 ms a period for 150 periods is 3 s of a chunk, twice the limit: alive (it reports once a second), not hung
    d["variants"][0]["params"] = {"pause": 0.02}
    res = run_scenario(from_dict_(d), workers=2, stall_timeout=1.5, progress=False)
    assert not res.errors()
    same_rows(reference, res)


def test_the_stall_timeout_is_checked_before_any_work():
    with pytest.raises(ValueError, match="stall_timeout"):
        run_scenario(scenario(), workers=2, stall_timeout=-1.0, progress=False)
    rc = main(["bench", "--scenario", "tracking-vs-following", "--workers", "2", "--stall-timeout", "-3"])
    assert rc == 2
