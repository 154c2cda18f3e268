"""The Ray backend on a local cluster started here (2 CPUs, no dashboard): bench, montecarlo, suite, tune and
reproduce's path give per-episode results bit-identical to in-process and process-pool runs; a worker process
killed from outside mid-chunk is replaced and its chunk run again with nothing lost or counted twice; a command
joins an existing cluster by --address; no Ray process outlives the module."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from _backend_helpers import drawing, killer_file, same_rows, scenario  # noqa: E402

from pf_gym.bench.run.backends.ray_cluster import LOCAL_INIT, LOCAL_SYSTEM  # noqa: E402
from pf_gym.bench.run.runner import run_scenario  # noqa: E402
from pf_gym.bench.run.scenario import from_dict  # noqa: E402
from pf_gym.cli import main  # noqa: E402


def _session_processes(session: str) -> list[str]:
    """Processes (not zombies) whose command line names the Ray session folder ``session``."""
    out = []
    for d in Path("/proc").glob("[0-9]*"):
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if session in cmd and state != "Z":
            out.append(f"{d.name}: {cmd[:120]}")
    return out


@pytest.fixture(scope="module")
def cluster():
    """A local Ray cluster for this module; afterwards, no process of its session may be left."""
    if ray.is_initialized():
        ray.shutdown()
    ray.init(
        num_cpus=2,
        runtime_env={"env_vars": {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}},
        **LOCAL_INIT,
        _system_config=LOCAL_SYSTEM,  # as a local cluster of pf_gym's runs (pf_gym.bench.run.backends.ray_cluster)
    )
    node = ray._private.worker.global_worker.node
    session = os.path.basename(node.get_session_dir_path())
    yield {"address": node.address, "session": session}
    ray.shutdown()
    deadline = time.monotonic() + 20.0
    while _session_processes(session) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _session_processes(session), _session_processes(session)


@pytest.fixture(scope="module")
def reference():
    return run_scenario(scenario(), progress=False)


@pytest.mark.parametrize("workers, chunks", [(None, None), (1, 3), (2, 12)])
def test_ray_rows_are_bit_identical_to_in_process(cluster, reference, workers, chunks):
    res = run_scenario(scenario(), backend="ray", workers=workers, chunks=chunks, progress=False)
    same_rows(reference, res)
    assert res.backend == "ray" and res.workers == (workers or 2)
    if chunks == 12:  # one episode a chunk, two at once: they finish in whatever order; the rows do not care
        assert len({c["worker"] for c in res.chunks}) >= 1 and len(res.chunks) == 24


def test_a_ray_worker_killed_from_outside_mid_chunk_is_replaced_and_nothing_is_lost(cluster, reference, tmp_path, capfd):
    d = drawing()
    marker = tmp_path / "wait"
    d["variants"][0] = {
        "name": "pf",
        "controller": f"{killer_file(tmp_path)}:Killer",
        "params": {"mode": "wait", "marker": str(marker)},
    }
    killed = {}

    def kill_when_ready():
        pid_file = Path(str(marker) + ".pid")
        t0 = time.monotonic()
        while not pid_file.exists() and time.monotonic() - t0 < 120:
            time.sleep(0.05)
        if pid_file.exists():
            killed["pid"] = int(pid_file.read_text())
            os.kill(killed["pid"], signal.SIGKILL)  # the worker process, mid-chunk (at its 10th control period)

    t = threading.Thread(target=kill_when_ready, daemon=True)
    t.start()
    res = run_scenario(from_dict(d), backend="ray", progress=False)
    t.join(timeout=5)
    assert killed.get("pid"), "the worker never reached its 10th period"
    assert "running it again (attempt 2)" in capfd.readouterr().err
    retried = [c for c in res.chunks if c["attempts"] == 2]
    assert len(retried) == 1 and not retried[0]["error"] and not res.errors()
    assert all(c["worker"].rsplit(":", 1)[1] != str(killed["pid"]) for c in res.chunks)
    same_rows(reference, res)


def test_a_chunk_whose_ray_worker_always_dies_is_recorded_as_errors_with_rays_reason(cluster, tmp_path):
    d = drawing(seeds=2)
    d["variants"][0] = {"name": "pf", "controller": f"{killer_file(tmp_path)}:Killer", "params": {"mode": "always"}}
    res = run_scenario(from_dict(d), backend="ray", retries=1, progress=False)
    bad = res.errors()
    assert len(bad) == 4 and {r["variant"] for r in bad} == {"pf"}
    assert all("(after 2 attempts)" in r["failure"] and "Error" in r["failure"] for r in bad), bad[0]["failure"]
    assert [r["status"] for r in res.rows if r["variant"] == "pd"] and not [
        r for r in res.rows if r["variant"] == "pd" and r["status"] == "error"
    ]


def test_montecarlo_bench_and_reproduce_on_ray_match_the_process_pool(cluster, tmp_path, capsys):
    common = ["--quiet", "--max-time", "2"]
    rcs = []
    for backend, workers in (("process", "2"), ("ray", "2")):
        assert (
            main(
                [
                    "montecarlo",
                    "--starts",
                    "12",
                    "--map",
                    "--backend",
                    backend,
                    "--workers",
                    workers,
                    "--out",
                    str(tmp_path / f"mc-{backend}"),
                    *common,
                ]
            )
            == 0
        )
        assert main(["bench", "--scenario", "tracking-vs-following", "--controllers", "progressive,tracking", "--backend", backend,
                     "--workers", workers, "--no-figures", "--out", str(tmp_path / f"b-{backend}"), *common]) == 0  # fmt: skip
        rcs.append(main(["reproduce", "tracking-vs-following", "--backend", backend, "--workers", workers, "--no-figures",
                         "--out", str(tmp_path / f"r-{backend}"), *common]))  # fmt: skip
    assert rcs == [1, 1]  # 2 s episodes fail the claims, on both backends alike
    for kind in ("mc", "b", "r"):
        a, b = (json.loads((tmp_path / f"{kind}-{x}" / "results.json").read_text()) for x in ("process", "ray"))
        assert a["rows"] == b["rows"] and b["run"]["backend"] == "ray" and b["run"]["throughput"]["episodes"] == len(b["rows"])
    basin = json.loads((tmp_path / "mc-ray" / "basin.json").read_text())
    assert basin["starts"] == 12 and (tmp_path / "mc-ray" / "figures" / "basin.png").stat().st_size > 10_000
    assert "starts/s of CPU time" in capsys.readouterr().out


def test_suite_on_ray_matches_in_process(cluster, tmp_path):
    from pf_gym.bench.suite.compare import run_suite

    kw = dict(tasks=["saturated-track"], controllers=["pose-following"], seeds=2, max_time=1.0, progress=False, figures=False)
    a = run_suite(**kw)
    b = run_suite(**kw, backend="ray", out=tmp_path)
    assert a.tasks[0].run.rows == b.tasks[0].run.rows and b.tasks[0].run.backend == "ray"
    assert (
        not (tmp_path / "saturated-track" / "episodes.jsonl").exists()
        and (tmp_path / "saturated-track" / "results.json").exists()
    )


def test_tune_on_ray_gives_the_serial_search(cluster):
    """optuna ask/tell in this process, every trial's episodes Ray tasks: the same trials, scores and winners."""
    pytest.importorskip("optuna")
    from pf_gym.bench.run.scenario import load_scenario
    from pf_gym.bench.tune import study as TU

    sc = load_scenario("tracking-vs-following").replace(max_time=2.0)
    plan = TU.prepare(sc, "pose-following,decoupled-pd", {}, {}, range(0, 2), range(2, 4))
    serial = TU.tune(plan, 3, seed=1, progress=False)
    on_ray = TU.tune(plan, 3, seed=1, backend="ray", progress=False)
    for a, b in zip(serial.results, on_ray.results):
        assert a.history == b.history and a.best == b.best
        assert a.test.values == b.test.values and a.default_test.values == b.default_test.values
    assert on_ray.backend == "ray" and on_ray.workers == "every CPU of the cluster"


def test_a_command_joins_an_existing_cluster_by_address(cluster, tmp_path):
    out = tmp_path / "joined"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pf_gym",
            "montecarlo",
            "--starts",
            "4",
            "--max-time",
            "1",
            "--backend",
            "ray",
            "--address",
            cluster["address"],
            "--out",
            str(out),
            "--quiet",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=240,
        env={**os.environ, "NUMBA_NUM_THREADS": "1"},
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Started a local Ray instance" not in r.stderr and "Connecting to existing Ray cluster" in r.stderr
    doc = json.loads((out / "results.json").read_text())
    assert doc["run"]["backend"] == "ray" and doc["run"]["workers"] == 2 and len(doc["rows"]) == 4


def test_sigterm_on_ray_saves_the_finished_chunks_and_frees_the_cluster(cluster, tmp_path):
    out = tmp_path / "stopped"
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pf_gym",
            "montecarlo",
            "--starts",
            "2000",
            "--max-time",
            "2",  # four chunks of 500 starts, each a few seconds (not ~10 s) long
            "--backend",
            "ray",
            "--address",
            cluster["address"],
            "--out",
            str(out),
            "--quiet",
        ],  # fmt: skip
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        t0 = time.monotonic()
        while not (out / "episodes.jsonl").exists() or len((out / "episodes.jsonl").read_text().splitlines()) < 2:
            assert p.poll() is None, p.communicate()
            assert time.monotonic() - t0 < 240, "no chunk arrived"
            time.sleep(0.05)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 143, err[-2000:]
    assert f"stopped by SIGTERM: the finished episodes are saved in {out}" in err
    doc = json.loads((out / "results.json").read_text())
    assert doc["run"]["interrupted"] and 0 < len(doc["rows"]) < 2000 and not (out / "episodes.jsonl").exists()
    assert {r["status"] for r in doc["rows"]} <= {"converged", "timeout", "diverged"}  # whole chunks only
    assert len(doc["rows"]) == sum(c["episodes"] for c in doc["run"]["chunks"])
    deadline = time.monotonic() + 30  # the cancelled chunks give their CPUs back
    while ray.available_resources().get("CPU", 0) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert ray.available_resources().get("CPU", 0) == 2
