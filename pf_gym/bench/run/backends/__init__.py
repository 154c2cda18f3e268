"""Where the chunks of a run execute: in this process, in a pool of processes, or on a Ray cluster.

One interface for every command that runs episodes (``bench``, ``montecarlo``,
``suite``, ``tune``, ``reproduce``, ``rerun``): :func:`make` gives a
:class:`Backend`, whose :meth:`Backend.run` executes a list of *tasks* -- a
chunk of one variant's episodes each, ``{"id", "variant", "episodes": [(index,
start, seed), ...], "sim_seconds"}`` (:func:`pf_gym.bench.run.runner.plan`) -- with
a :class:`Work` (the function that runs one task, the scenario as plain data,
the success criterion) and hands every finished chunk to ``deliver`` as a
:class:`Chunk`, in the order they finish. Each task is delivered exactly once:

* with its rows (``[(index, row), ...]``) when one attempt finished it;
* when the process running it died (killed, out of memory, a node lost), it is
  run again from the start, up to ``retries`` more times; after that, with
  every episode recorded as an error naming the reason (``Chunk.error``);
* on a stop (Ctrl-C, SIGTERM, SIGHUP) the backend delivers what it can
  collect (finished chunks; with the process pool, the running chunks'
  finished episodes and the rest as ``"interrupted"``), stops its workers and
  re-raises ``KeyboardInterrupt``.

Every episode's numbers depend only on its variant, start and seed (the batch
kernels treat bodies independently), so a chunk gives the same rows on any
backend, in any chunking, after any number of retries.
"""

from __future__ import annotations

import abc
import os
import socket
import time
from dataclasses import dataclass, field

from pf_gym._validate import integer

BACKENDS = ("process", "ray")
#: how many times a chunk whose worker died is run again before its episodes are recorded as errors
RETRIES = 2
#: seconds a process-pool worker may run a chunk without finishing a single period of its batch (it reports at
#: least once a second while it does) before the chunk is given up as hung: the worker is killed and the
#: chunk's episodes are errors that say so. ``None``: wait forever. Generous: an MPC's first solver build
#: takes tens of seconds.
STALL_TIMEOUT = 600.0


@dataclass
class Work:
    """What runs one task: ``fn(scenario, task, controller=, success=, report=) -> [(index, row), ...]``.

    ``scenario`` is plain data (or a :class:`~pf_gym.bench.run.scenario.Scenario`
    when the work stays in this process); ``controllers`` maps variant names to
    controllers given from Python (in-process only).
    """

    fn: object
    scenario: object
    success: tuple | None = None
    controllers: dict = field(default_factory=dict)

    def __call__(self, task: dict, report=None) -> list:
        ctrl = self.controllers.get(task["variant"]) if self.controllers else None
        return self.fn(self.scenario, task, controller=ctrl, success=self.success, report=report)

    @property
    def name(self) -> str:
        sc = self.scenario
        return sc["name"] if isinstance(sc, dict) else sc.name


@dataclass
class Chunk:
    """A delivered task: its rows, how many attempts it took, where and how long it ran, and why it failed."""

    task: dict
    rows: list
    attempts: int = 1
    wall_s: float | None = None
    cpu_s: float | None = None
    worker: str | None = None
    #: why every attempt failed (the rows are then error rows), or None
    error: str | None = None
    #: a chunk stopped by a signal: finished episodes plus "interrupted" ones
    partial: bool = False

    def record(self) -> dict:
        """The chunk as a line of the run's facts (results.json ``run.chunks``)."""
        return {
            "id": self.task.get("id"),
            "variant": self.task["variant"],
            "episodes": len(self.task["episodes"]),
            "attempts": self.attempts,
            "wall_s": self.wall_s,
            "cpu_s": self.cpu_s,
            "worker": self.worker,
            "error": self.error,
            "partial": self.partial,
        }


def execute(work: Work, task: dict, report=None) -> tuple[list, dict]:
    """Run ``task`` here; returns its rows and where and how long (wall and CPU seconds) it ran."""
    w0, c0 = time.perf_counter(), time.process_time()
    rows = work(task, report=report)
    info = {
        "wall_s": time.perf_counter() - w0,
        "cpu_s": time.process_time() - c0,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    return rows, info


def failed_chunk(name: str, task: dict, reason: str, attempts: int, traceback: str = "") -> Chunk:
    """The chunk of a task no attempt finished: every episode an error row naming ``reason``, marked ``lost``
    (it never ran: neither a success nor a failure for the studies)."""
    from pf_gym.bench.run.episodes import error_rows

    rows = [
        (i, {"index": i, "scenario": name, "variant": task["variant"], "start": start, "seed": seed, **r})
        for (i, start, seed), r in zip(task["episodes"], error_rows(len(task["episodes"]), reason, traceback, lost=True))
    ]
    return Chunk(task, rows, attempts=attempts, error=reason)


class Backend(abc.ABC):
    """Runs tasks (module docstring). ``workers``: processes (or Ray tasks) at once; ``retries``: per task."""

    name = "?"

    def __init__(self, workers: int = 1, retries: int = RETRIES):
        self.workers = integer(workers, "workers", lo=1)
        self.retries = integer(retries, "retries", lo=0)

    @abc.abstractmethod
    def run(self, work: Work, tasks: list, deliver, progress=None) -> None:
        """Run every task of ``tasks`` on ``work``; call ``deliver(chunk)`` once per task as it finishes (any order);
        ``progress``, if given, is the runner's progress callback."""


def make(
    backend: str = "process",
    workers: int = 1,
    *,
    address: str | None = None,
    retries: int = RETRIES,
    stall_timeout: float | None = STALL_TIMEOUT,
) -> Backend:
    """The backend called ``backend`` (``"process"``: in this process when ``workers == 1``, else a pool).

    ``stall_timeout`` applies to the process pool (:data:`STALL_TIMEOUT`); in this process a hung controller
    is stopped with Ctrl-C (the finished episodes are saved), on Ray by Ray's own task cancellation."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        from pf_gym.bench.run.backends.ray_cluster import RayCluster

        return RayCluster(workers, retries=retries, address=address)
    if address is not None:
        raise ValueError(f"address is for backend 'ray' (a Ray cluster), got address={address!r} with backend 'process'")
    if workers <= 1:
        from pf_gym.bench.run.backends.local import InProcess

        return InProcess(1, retries=retries)
    from pf_gym.bench.run.backends.pool import ProcessPool

    return ProcessPool(workers, retries=retries, stall_timeout=stall_timeout)
