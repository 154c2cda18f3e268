"""The Ray backend: every task a Ray task, on a local instance or on the cluster at ``address``.

What is sent: the :class:`~pf_gym.bench.run.backends.Work` once per run
(``ray.put``: the scenario as plain data -- controller specs, file specs as
absolute paths, the env keywords -- and the success criterion) and per task
its variant name and episode list ``[(index, start name, seed), ...]``; what
comes back: the rows (and trajectories when the scenario records them). So
every node needs pf_gym (and a plug-in's file at the same path, or its
package) installed; numba compiles the kernels once per node into its cache.

At most ``workers`` tasks are in flight (default: every CPU of the cluster);
one task takes one CPU (``NUMBA_NUM_THREADS=1`` on the workers). Ray's own
retries are off (``max_retries=0``): a task whose worker process or node died
(:class:`ray.exceptions.RayTaskError` is an exception *of* the task, anything
else from ``ray.get`` a failure of the system) is submitted again, at most
``retries`` times, then its episodes are errors naming Ray's reason. On a stop
the tasks in flight are cancelled (their episodes are not in the results) and
the finished ones are delivered.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
from collections import deque

from pf_gym.bench.run import signals
from pf_gym.bench.run.backends import Backend, Chunk, Work, execute, failed_chunk

#: what a local instance started by pf_gym gets
LOCAL_INIT = {"include_dashboard": False, "log_to_driver": False}
#: the system settings of a local cluster this process starts: Ray runs its worker processes at niceness 15 by
#: default, so that they starve behind any other busy process (a 200-start montecarlo took 81 s on Ray against 4.3 s
#: in the process pool while two other processes kept the 2 cores busy); here they do the run's work, at the
#: driver's priority. A cluster joined by address keeps the settings it was started with.
LOCAL_SYSTEM = {"worker_niceness": 0}


def _ray():
    try:
        import ray
    except ModuleNotFoundError:
        raise ValueError("--backend ray needs Ray: pip install 'pf_gym[ray]'") from None
    return ray


def available() -> bool:
    """Whether Ray can be imported."""
    try:
        _ray()
    except ValueError:
        return False
    return True


#: the HTTP/2 client preface and an empty SETTINGS frame: what a gRPC client (Ray's GCS and client server speak
#: gRPC) sends first; a gRPC server answers with its own SETTINGS frame (RFC 9113, 3.4)
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
_SETTINGS = 0x04


def _recv(sock, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            break
        data += chunk
    return data


def check_address(address: str | None, timeout: float = 5.0) -> None:
    """A ``ValueError`` within ``timeout`` seconds when no Ray cluster answers at ``address`` (``HOST:PORT`` or
    ``ray://HOST:PORT``), naming it.

    ``ray.init`` retries an address where no cluster answers for many minutes, and hangs on a port where another
    service listens. So: a TCP connection (refused, unreachable, or not accepted within ``timeout``: nothing
    listens), then the start of a gRPC conversation -- the HTTP/2 preface and a SETTINGS frame -- which Ray's GCS
    (and its client server, ``ray://``) answers with a SETTINGS frame of its own; a service that answers anything
    else, closes, or stays silent for ``timeout`` seconds is not a Ray cluster. ``None``, ``auto`` and ``local``
    are left to Ray (it says at once when it finds no cluster on this machine).
    """
    if address is None or address in ("auto", "local"):
        return
    if not isinstance(address, str):
        raise ValueError(f"--address must be a string (HOST:PORT, ray://HOST:PORT or auto), got {address!r}")
    host, sep, port = address.split("://", 1)[-1].rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(
            f"--address {address!r}: expected HOST:PORT (the head node's `ray start --head --port=PORT`), ray://HOST:PORT or auto"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as sock:
            sock.settimeout(timeout)
            try:
                sock.sendall(_H2_PREFACE)
                head = _recv(sock, 9)
            except socket.timeout:
                raise ValueError(
                    f"--address {address!r}: a service listens there but it is not a Ray cluster (no gRPC answer in "
                    f"{timeout:g} s); give the head node's GCS port (`ray start --head --port=PORT`, 6379 by default)"
                ) from None
            except OSError as e:
                head = b""
                if not isinstance(e, (ConnectionResetError, BrokenPipeError)):
                    raise
    except OSError as e:
        reason = e.strerror or str(e) or type(e).__name__
        raise ValueError(
            f"--address {address!r}: no Ray cluster answers there ({reason}); start one with "
            f"`ray start --head --port={port}` on {host}, or give auto for a cluster on this machine"
        ) from None
    if len(head) < 9 or head[3] != _SETTINGS:
        what = "closed the connection" if not head else f"answered {head[:9]!r}"
        raise ValueError(
            f"--address {address!r}: a service listens there but it is not a Ray cluster (it {what} instead of a gRPC "
            "handshake); give the head node's GCS port (`ray start --head --port=PORT`, 6379 by default)"
        )


def connect(address: str | None = None):
    """``ray`` initialised: the instance already running in this process, the cluster at ``address``, or a new local one."""
    ray = _ray()
    if not ray.is_initialized():
        check_address(address)
        env = {"NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "1"), "OMP_NUM_THREADS": "1"}
        handlers = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
        try:
            local = address is None and not os.environ.get("RAY_ADDRESS")
            extra = {"_system_config": LOCAL_SYSTEM} if local else {}
            ray.init(address=address, runtime_env={"env_vars": env}, **LOCAL_INIT, **extra)
        except ConnectionError as e:
            raise ValueError(f"--address {address!r}: cannot connect to a Ray cluster there: {e}") from None
        finally:  # ray.init installs its own SIGTERM handler (exit at once): stops stay pf_gym's (save what finished)
            if threading.current_thread() is threading.main_thread():
                for s, h in handlers.items():
                    if h is not None:
                        signal.signal(s, h)
    return ray


def cluster_cpus(ray) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _remote_execute(work, task):
    return execute(work, task)


def system_failure(ray, e: BaseException) -> bool:
    """Whether ``e`` (from ``ray.get``) is a failure of a worker, a node or an object, not an exception of the task."""
    return isinstance(e, ray.exceptions.RayError) and not isinstance(e, ray.exceptions.RayTaskError)


class RayCluster(Backend):
    """Ray tasks (module docstring); ``workers=None`` or more than the cluster's CPUs: one task per CPU."""

    name = "ray"

    def __init__(self, workers: int | None = None, retries: int = 2, address: str | None = None):
        super().__init__(workers or 1, retries)
        self.requested = workers
        self.address = address

    def concurrency(self) -> int:
        ray = connect(self.address)
        cpus = cluster_cpus(ray)
        return cpus if self.requested is None else min(int(self.requested), cpus)

    def run(self, work: Work, tasks: list, deliver, progress=None) -> None:
        ray = connect(self.address)
        limit = self.concurrency()
        remote = ray.remote(_remote_execute).options(max_retries=0, num_cpus=1)
        work_ref = ray.put(work)
        queue = deque(tasks)
        attempts: dict = {}
        inflight: dict = {}
        try:
            while queue or inflight:
                while queue and len(inflight) < limit:
                    t = queue.popleft()
                    attempts[id(t)] = attempts.get(id(t), 0) + 1
                    inflight[remote.remote(work_ref, t)] = t
                done, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
                for ref in done:
                    t = inflight.pop(ref)
                    n = attempts[id(t)]
                    try:
                        rows, info = ray.get(ref)
                    except Exception as e:  # noqa: BLE001 - sorted below: the system's failure or the task's
                        reason = f"{type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''}"
                        if system_failure(ray, e) and n <= self.retries:
                            print(
                                f"Ray: a chunk of {t['variant']!r} failed ({reason}); running it again (attempt {n + 1})",
                                file=sys.stderr,
                            )
                            queue.appendleft(t)
                            continue
                        deliver(failed_chunk(work.name, t, f"{reason} (after {n} attempt{'s' if n > 1 else ''})", n))
                    else:
                        deliver(Chunk(t, rows, attempts=n, **info))
                    if progress is not None:
                        progress(t["sim_seconds"])
        except KeyboardInterrupt:
            for ref in inflight:
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - already finished or gone
                    pass
            raise
