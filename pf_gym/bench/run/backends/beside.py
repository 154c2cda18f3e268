"""Calls run beside a command's main work: one forked process runs them in turn while this one goes on.

``pf-gym reproduce all`` runs its design checks this way while it runs the two studies: on two cores the
checks cost no wall time of their own. :meth:`Beside.start` forks the process (``None`` where ``fork`` does not
exist, or with fewer than two CPUs: the caller then runs the calls itself); :meth:`Beside.result` waits for one
call's value. A call that raised, or a process that died, is :class:`NotDone`: the caller runs that call itself,
so its error is raised where it would have been without this module. The process dies with this one
(``PR_SET_PDEATHSIG``) and is killed by :meth:`Beside.close`; a stop signal in the parent interrupts the wait
(``KeyboardInterrupt``), as it would the call.

The calls are inherited by the fork (closures are fine), their values come back pickled.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys

from pf_gym.bench.run import signals
from pf_gym.bench.run.episodes import format_exception


class NotDone(Exception):
    """The call did not give a value beside (it raised, or the process died): run it here."""


def _main(conn, parent: int, calls) -> None:
    signals.worker_init(parent)
    if "torch" in sys.modules:  # forked after torch ran: its OpenMP pool is gone here (see the process pool)
        sys.modules["torch"].set_num_threads(1)
    for key, fn in calls:
        try:
            msg = ("done", key, fn())
        except BaseException as e:  # noqa: BLE001 - reported; the parent runs the call again and raises it there
            msg = ("raised", key, format_exception(e)[0])
        try:
            conn.send(msg)
        except (OSError, KeyboardInterrupt):
            return


def available() -> bool:
    """Whether :meth:`Beside.start` starts a process here (``fork`` exists and there are two CPUs or more)."""
    return "fork" in mp.get_all_start_methods() and (os.cpu_count() or 1) >= 2


class Beside:
    """A forked process running ``calls`` (``[(key, fn), ...]``, in order); see the module docstring."""

    def __init__(self, calls, ctx):
        self.keys = [k for k, _ in calls]
        self._got: dict = {}
        self.conn, child = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_main, args=(child, os.getpid(), list(calls)), daemon=True)
        self.proc.start()
        child.close()

    @classmethod
    def start(cls, calls) -> Beside | None:
        """The process running ``calls``, or ``None`` where it would not help (no ``fork``, one CPU)."""
        if not available():
            return None
        return cls(calls, mp.get_context("fork"))

    def result(self, key):
        """The value of call ``key``, waiting for it; :class:`NotDone` if it raised or the process died."""
        if key not in self.keys:
            raise KeyError(key)
        while key not in self._got:
            try:
                status, k, value = self.conn.recv()
            except (EOFError, OSError):  # the process ended (or died) without this call's value
                raise NotDone(f"{key}: the process beside ended ({self.proc.exitcode})") from None
            self._got[k] = (status, value)
        status, value = self._got[key]
        if status != "done":
            raise NotDone(f"{key}: {value}")
        return value

    def close(self) -> None:
        """Kill the process (if it still runs) and wait for it."""
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()
