"""Ray across nodes: a cluster of a head and two worker nodes on this machine (``ray.cluster_utils.Cluster``), a
sweep run through the harness by its address, the worker node running a chunk removed mid-chunk: every episode
delivered once and bit-identical to the in-process run. And addresses where no Ray cluster answers -- nothing
listening, a plain TCP service -- refused within seconds, naming the address."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest
from _backend_helpers import drawing, killer_file, same_rows, scenario

from pf_gym.bench.run.backends.ray_cluster import check_address
from pf_gym.bench.run.runner import run_scenario
from pf_gym.bench.run.scenario import from_dict
from pf_gym.cli import main


@pytest.fixture()
def tcp_listener():
    """A plain TCP service on 127.0.0.1 that accepts connections and never says a word."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                continue

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    yield srv.getsockname()[1]
    stop.set()
    t.join(2)
    for c in held:
        c.close()
    srv.close()


def test_a_port_where_a_non_ray_service_listens_is_refused_within_seconds_naming_the_address(tcp_listener, capsys):
    address = f"127.0.0.1:{tcp_listener}"
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=f"'{address}'.*not a Ray cluster"):
        check_address(address, timeout=1.0)
    assert time.monotonic() - t0 < 3
    pytest.importorskip("ray")
    t0 = time.monotonic()
    rc = main(["montecarlo", "--starts", "2", "--max-time", "0.1", "--backend", "ray", "--address", address, "--quiet"])
    assert rc == 2 and time.monotonic() - t0 < 30
    err = capsys.readouterr().err
    assert address in err and "not a Ray cluster" in err


def test_a_service_that_answers_something_else_or_hangs_up_is_not_a_ray_cluster():
    for reply in (b"HTTP/1.1 400 Bad Request\r\n\r\n", b""):
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)

        def answer(srv=srv, reply=reply):
            c, _ = srv.accept()
            c.recv(64)
            if reply:
                c.sendall(reply)
            c.close()

        threading.Thread(target=answer, daemon=True).start()
        with pytest.raises(ValueError, match="not a Ray cluster"):
            check_address(f"127.0.0.1:{srv.getsockname()[1]}", timeout=2.0)
        srv.close()


def test_a_dead_address_is_an_error_at_once():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=f"'127.0.0.1:{port}': no Ray cluster answers there"):
        check_address(f"127.0.0.1:{port}")
    assert time.monotonic() - t0 < 3


def _raylet_pid(node) -> int:
    from ray._private import ray_constants

    return node.all_processes[ray_constants.PROCESS_TYPE_RAYLET][0].process.pid


def _ancestors(pid: int) -> set:
    out = set()
    while pid > 1:
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            break
        out.add(pid)
    return out


@pytest.mark.slow
def test_a_sweep_on_a_multi_node_cluster_survives_losing_a_worker_node_mid_chunk(tmp_path):
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    reference = run_scenario(scenario(), progress=False)
    if ray.is_initialized():
        ray.shutdown()
    env = {"env_vars": {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}}
    from pf_gym.bench.run.backends.ray_cluster import LOCAL_SYSTEM

    head = {"num_cpus": 0, "include_dashboard": False, "_system_config": LOCAL_SYSTEM}
    cluster = Cluster(initialize_head=True, head_node_args=head)
    try:
        workers = [cluster.add_node(num_cpus=1) for _ in range(2)]
        cluster.wait_for_nodes()
        d = drawing()
        marker = tmp_path / "wait"
        d["variants"][0] = {
            "name": "pf",
            "controller": f"{killer_file(tmp_path)}:Killer",
            "params": {"mode": "wait", "marker": str(marker)},
        }
        removed = {}

        def remove_the_node_running_the_waiting_chunk():
            pid_file = Path(str(marker) + ".pid")
            t0 = time.monotonic()
            while not pid_file.exists() and time.monotonic() - t0 < 600:  # the worker nodes' processes start first
                time.sleep(0.05)
            if not pid_file.exists():
                return
            up = _ancestors(int(pid_file.read_text()))
            removed["ancestors"] = sorted(up)
            node = next((n for n in workers if _raylet_pid(n) in up), None)
            if node is not None:
                removed["node"] = node.node_id
                cluster.remove_node(node)  # the whole node: its raylet, its workers, its object store

        t = threading.Thread(target=remove_the_node_running_the_waiting_chunk, daemon=True)
        t.start()
        journal = tmp_path / "run" / "episodes.jsonl"
        ray.init(address=cluster.address, runtime_env=env, include_dashboard=False, log_to_driver=False)
        try:
            res = run_scenario(from_dict(d), backend="ray", address=cluster.address, chunks=4, progress=False, journal=journal)
        finally:
            ray.shutdown()
        t.join(timeout=10)
        assert removed.get("node"), f"no worker node removed: {removed}, pid file {Path(str(marker) + '.pid').exists()}"
        retried = [c for c in res.chunks if c["attempts"] > 1]
        assert len(retried) == 1 and not retried[0]["error"] and not res.errors()
        same_rows(reference, res)  # every episode once, each number bit for bit
        assert sum(c["episodes"] for c in res.chunks) == len(reference.rows)
        from pf_gym.bench.run import journal as J

        assert J.read(journal)["rows"] == [{k: v for k, v in r.items()} for r in J.read(journal)["rows"]]
        assert sorted(r["index"] for r in J.read(journal)["rows"]) == [r["index"] for r in reference.rows]
    finally:
        if ray.is_initialized():
            ray.shutdown()
        cluster.shutdown()


_NICENESS = """
import os
from pf_gym.bench.run.backends.ray_cluster import connect
ray = connect(None)
print(os.nice(0), ray.get(ray.remote(lambda: os.nice(0)).options(num_cpus=1).remote()))
ray.shutdown()
"""


def test_a_local_cluster_runs_its_workers_at_the_drivers_priority():
    """Ray's default worker niceness (15) starves the run's workers behind any busy process; pf_gym's own local
    cluster runs them at the driver's priority (pf_gym.bench.run.backends.ray_cluster.LOCAL_SYSTEM)."""
    import os
    import subprocess
    import sys

    pytest.importorskip("ray")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    r = subprocess.run([sys.executable, "-c", _NICENESS], capture_output=True, text=True, timeout=180, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    driver, worker = (int(x) for x in r.stdout.split()[-2:])
    assert worker == driver, f"Ray worker at niceness {worker}, the driver at {driver}"
