"""The process pool: ``workers`` processes of this machine, each running one task at a time, replaced when one dies.

Workers are forked after the kernels were compiled in this process (they
inherit them; ``spawn`` where ``fork`` does not exist), torch single-threaded in
them if the parent imported it (a forked child of a process whose OpenMP pool ran
waits forever in its first parallel region otherwise). Each gets its tasks
one at a time over its own pipe and reports its simulated seconds through a
shared counter, so the parent notices a worker's death by its process
sentinel at once: the task it ran is queued again (first in line), at most
:attr:`~pf_gym.bench.run.backends.Backend.retries` times, on a new worker; then
its episodes are errors naming the exit (e.g. ``killed by SIGKILL``, which is
also what the out-of-memory killer sends).

Stops (:mod:`pf_gym.bench.run.signals`): workers die with this process
(``PR_SET_PDEATHSIG``); on a stop in the parent, the busy workers get SIGINT
and return their batches (finished episodes, the rest ``"interrupted"``)
within :data:`STOP_GRACE` seconds, the queued tasks are never started, and
every worker is killed.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
from collections import deque
from multiprocessing.connection import wait

from pf_gym._validate import positive_number
from pf_gym.bench.run import signals
from pf_gym.bench.run.backends import RETRIES, STALL_TIMEOUT, Backend, Chunk, Work, execute, failed_chunk
from pf_gym.bench.run.episodes import Interrupted, format_exception

#: seconds the workers get to return their interrupted batches after a stop, before they are killed
STOP_GRACE = 5.0


def _main(conn, parent: int, work: Work, counter) -> None:
    """A worker: run the tasks received on ``conn`` until ``None`` (or the parent's death)."""
    signals.worker_init(parent)
    if "torch" in sys.modules:  # forked after torch ran a parallel region: its OpenMP pool is gone in this process,
        sys.modules["torch"].set_num_threads(1)  # and the next parallel region would wait for it forever (a hang)

    def report(s):
        counter.value += s

    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError, KeyboardInterrupt):
            return
        if task is None:
            return
        try:
            with signals.worker_task():
                rows, info = execute(work, task, report=report)
            msg = ("done", rows, info)
        except Interrupted as e:
            msg = ("interrupted", list(e.results), {})
        except KeyboardInterrupt:  # skipped: a stop arrived before the task started
            msg = ("skipped", [], {})
        except Exception as e:  # noqa: BLE001 - run_task does not raise; anything else is reported, not lost
            m, tb = format_exception(e)
            msg = ("raised", m, {"traceback": tb})
        try:
            conn.send(msg)
        except (OSError, KeyboardInterrupt):
            return


def exit_reason(code) -> str:
    """A process's exit code in words (``killed by SIGKILL``, ``exit status 1``)."""
    if code is None:
        return "still running"
    if code < 0:
        return f"killed by {signals.name(-code)}"
    return f"exit status {code}"


class _Worker:
    def __init__(self, ctx, work: Work):
        self.counter = ctx.RawValue("d", 0.0)
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_main, args=(child, os.getpid(), work, self.counter), daemon=True)
        self.proc.start()
        child.close()
        self.task = None
        self.reported = 0.0
        self.alive = time.monotonic()  # when the worker last showed progress on its task (or was given it)

    def give(self, task) -> bool:
        self.task = task
        self.alive = time.monotonic()
        try:
            self.conn.send(task)
        except OSError:  # already dead: the sentinel tells
            return False
        return True

    def progress(self) -> float:
        v = self.counter.value
        d, self.reported = v - self.reported, v
        if d:
            self.alive = time.monotonic()
        return d

    def message(self):
        """The next message from the worker, ``None`` if there is none, ``"dead"`` if its pipe is closed."""
        try:
            if not self.conn.poll():
                return None
            return self.conn.recv()
        except (EOFError, OSError):
            return "dead"
        except Exception:  # noqa: BLE001 - a message cut by a signal: the worker is of no more use
            return "dead"

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()


class ProcessPool(Backend):
    """``workers`` local processes (module docstring)."""

    name = "process"

    def __init__(self, workers: int = 1, retries: int = RETRIES, stall_timeout: float | None = STALL_TIMEOUT):
        super().__init__(workers, retries)
        if stall_timeout is not None:
            stall_timeout = positive_number(stall_timeout, "stall_timeout")
        self.stall_timeout = stall_timeout

    def run(self, work: Work, tasks: list, deliver, progress=None) -> None:
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        queue = deque(tasks)
        attempts: dict = {}
        pool = [_Worker(ctx, work) for _ in range(min(self.workers, len(tasks)))]
        try:
            while queue or any(w.task is not None for w in pool):
                for w in pool:
                    if w.task is None and queue:
                        t = queue.popleft()
                        attempts[id(t)] = attempts.get(id(t), 0) + 1
                        w.give(t)
                busy = [w for w in pool if w.task is not None]
                wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.25)
                for k, w in enumerate(pool):
                    d = w.progress()
                    if progress is not None:
                        progress(d)
                    if w.task is None:
                        continue
                    t = w.task
                    kind = self._service(w, work, deliver, attempts[id(t)])
                    if kind == "skipped":  # a stop signal reached this worker alone: the task goes to a new one
                        attempts[id(t)] -= 1
                        queue.appendleft(t)
                        w.kill()
                        pool[k] = _Worker(ctx, work)
                    if kind is not None:
                        continue
                    if not w.proc.is_alive():  # died holding the task: run it again, or record why it failed
                        w.proc.join(timeout=1.0)
                        why = f"worker process {w.proc.pid} died ({exit_reason(w.proc.exitcode)}) while running this chunk"
                        if attempts[id(t)] <= self.retries:
                            print(f"{why}; running it again (attempt {attempts[id(t)] + 1})", file=sys.stderr, flush=True)
                            queue.appendleft(t)
                        else:
                            deliver(failed_chunk(work.name, t, f"{why}, {attempts[id(t)]} times", attempts[id(t)]))
                        pool[k] = _Worker(ctx, work)
                    elif self.stall_timeout is not None and time.monotonic() - w.alive > self.stall_timeout:
                        pid = w.proc.pid
                        w.kill()
                        w.proc.join(timeout=1.0)
                        why = (
                            f"worker process {pid} finished no period of its batch for {self.stall_timeout:g} s "
                            "(a controller, disturbance or solver that does not return?): killed, and the chunk is "
                            "not run again (--stall-timeout sets the limit)"
                        )
                        print(why, file=sys.stderr, flush=True)
                        deliver(failed_chunk(work.name, t, why, attempts[id(t)]))
                        pool[k] = _Worker(ctx, work)
        except KeyboardInterrupt:
            self._stop(pool, work, deliver, attempts)
            raise
        finally:
            for w in pool:
                w.kill()
            for w in pool:
                w.proc.join(timeout=2.0)
                w.conn.close()

    def _service(self, w: _Worker, work: Work, deliver, attempt: int) -> str | None:
        """Handle the worker's message if there is one (its kind; the task is then off the worker)."""
        msg = w.message()
        if msg is None or msg == "dead":
            return None
        kind, payload, info = msg
        t, w.task = w.task, None
        if kind == "done":
            deliver(Chunk(t, payload, attempts=attempt, **info))
        elif kind == "raised":
            deliver(failed_chunk(work.name, t, payload, attempt, info.get("traceback", "")))
        elif kind == "interrupted":  # a stop signal of its own (a Ctrl-C to the whole group): the run stops
            deliver(Chunk(t, payload, attempts=attempt, partial=True))
            raise KeyboardInterrupt
        return kind

    def _stop(self, pool, work, deliver, attempts) -> None:
        """Busy workers are interrupted and their batches collected for up to STOP_GRACE seconds."""
        for w in pool:
            if w.task is not None:
                try:
                    os.kill(w.proc.pid, signal.SIGINT)
                except (OSError, TypeError):
                    pass
        deadline = time.monotonic() + STOP_GRACE
        while time.monotonic() < deadline:
            busy = [w for w in pool if w.task is not None and w.proc.is_alive()]
            if not busy:
                break
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=0.25)
            for w in busy:
                try:
                    self._service(w, work, deliver, attempts.get(id(w.task), 1))
                except KeyboardInterrupt:
                    pass
        for w in pool:  # a worker that died in the meantime may still have left its message
            if w.task is not None:
                try:
                    self._service(w, work, deliver, attempts.get(id(w.task), 1))
                except KeyboardInterrupt:
                    pass
