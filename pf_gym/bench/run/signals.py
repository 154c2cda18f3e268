"""Stopping a run cleanly on SIGINT (Ctrl-C), SIGTERM and SIGHUP, in the main process and in the workers.

* :func:`handle_stops` (installed by the ``pf-gym`` command for the whole
  command): each of the three signals raises :class:`Stopped` -- a
  ``KeyboardInterrupt`` carrying the signal -- in the main thread, so SIGTERM
  (``timeout``, job schedulers, ``docker stop``) and SIGHUP take the path of a
  Ctrl-C: the running batches end their episodes as ``"interrupted"``, the
  finished ones are saved, and the exit status is ``128 + signal``
  (:func:`exit_status`: 130, 143, 129).
* The handlers also record the signal (:func:`pending`), and every batch checks it between control periods:
  a controller whose bare ``except:`` swallows the ``KeyboardInterrupt`` still stops, at the end of the control
  period it is computing (one ``predict`` call per batch), within the same time as one that lets it through.
* :func:`deferred`: a signal that arrives while results are being written is
  held until the files are complete, then delivered as it would have been
  (with any handler, including Python's defaults), so a results folder is
  never left half-written by a signal.
* :func:`stop_if_output_closed`: a ``BrokenPipeError`` raised in the user's code (a controller's ``print``) while
  this process's stdout or stderr is a pipe whose reader went away (``pf-gym … | head -1``) is the run's own
  business, never an episode's error: the output is pointed at the null device and the run stops as on a stop
  signal, SIGPIPE (finished episodes saved, exit status 141).
* :func:`worker_init` / :func:`worker_task` for pool processes: the process
  is killed when its parent dies (Linux ``PR_SET_PDEATHSIG``; elsewhere a
  watcher thread), so no orphan keeps running or holds the caller's
  stdout/stderr; a stop signal interrupts the task it is running once (its
  batch returns the finished episodes) and makes it skip any task queued
  after, and is ignored while the worker is idle (the parent collects the
  results, then kills the pool).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

#: the signals that stop a run (SIGHUP does not exist on Windows)
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

_received: int | None = None  # the first stop signal of this command
_handling = False  # within handle_stops (the pf-gym command)
#: SIGPIPE's number (13; not defined on Windows): the "signal" of a closed output pipe, exit status 141
SIGPIPE = int(getattr(signal, "SIGPIPE", 13))


class Stopped(KeyboardInterrupt):
    """A stop signal (SIGINT, SIGTERM, SIGHUP) turned into a ``KeyboardInterrupt``."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(name(signum))
        self.signum = int(signum)

    def __reduce__(self):
        return (Stopped, (self.signum,))


def name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def received() -> int | None:
    """The first stop signal received since :func:`handle_stops` was entered, or ``None``."""
    return _received


def pending() -> int | None:
    """The stop signal this process received (main process or pool worker), or ``None``.

    Batches call it between control periods (and so between chunks): a stop is acted on even when the signal's
    ``KeyboardInterrupt`` was swallowed by a controller's bare ``except:``.
    """
    return _received if _received is not None else _worker["stop"]


def exit_status(default_signum: int = signal.SIGINT) -> int:
    """``128 + signal`` of the first stop signal received (Ctrl-C when none was: 130)."""
    return 128 + (_received if _received is not None else int(default_signum))


def reason() -> str:
    """What stopped the run, for messages: ``interrupted (Ctrl-C)`` or ``stopped by SIGTERM``."""
    if _received is None or _received == signal.SIGINT:
        return "interrupted (Ctrl-C)"
    if _received == SIGPIPE:
        return "stopped: the output pipe was closed"
    return f"stopped by {name(_received)}"


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _stop(signum, frame):
    global _received
    if _received is None:
        _received = signum
    raise Stopped(signum)


@contextlib.contextmanager
def handle_stops():
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`Stopped` in the main thread.

    :func:`received` tells the first one until the block ends; then the
    previous handlers are back and nothing is remembered.
    """
    global _received, _handling
    if not _main_thread():
        yield
        return
    _received = None
    old = {s: signal.signal(s, _stop) for s in STOP_SIGNALS}
    _handling = True
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        _received = None
        _handling = False


def _closed_pipes() -> list:
    """The file descriptors among stdout (1) and stderr (2) that are pipes whose reader has gone (poll: POLLERR)."""
    try:
        import select

        poll = select.poll()
    except (ImportError, AttributeError):  # no poll (Windows): a BrokenPipeError is taken at its word
        return [1]
    for fd in (1, 2):
        poll.register(fd, select.POLLOUT)
    try:
        return [fd for fd, ev in poll.poll(0) if ev & (select.POLLERR | select.POLLNVAL)]
    except OSError:
        return []


def stop_if_output_closed(e: BaseException) -> None:
    """Stop the run (raise :class:`Stopped` with SIGPIPE) if ``e`` is a write to this process's closed output pipe.

    Called where the harness catches the user's exceptions: a ``BrokenPipeError`` while stdout or stderr is
    a pipe without reader is not the controller's error. The closed descriptors are pointed at the null
    device (so later writes, the interpreter's last flush included, succeed), the stop is recorded as
    SIGPIPE (the command exits with 141, :func:`exit_status`) and :class:`Stopped` is raised: the episodes
    running end as ``"interrupted"``, the finished ones are saved. Any other exception returns.
    """
    global _received
    if not isinstance(e, BrokenPipeError):
        return
    closed = _closed_pipes()
    if not closed:  # the controller's own pipe (a subprocess it talks to): its error
        return
    with contextlib.suppress(OSError):
        null = os.open(os.devnull, os.O_WRONLY)
        for fd in closed:
            os.dup2(null, fd)
        os.close(null)
    if _worker["pool"]:
        if _worker["stop"] is None:
            _worker["stop"] = SIGPIPE
    elif _handling and _received is None:
        _received = SIGPIPE
    raise Stopped(SIGPIPE) from None


@contextlib.contextmanager
def deferred():
    """Hold the stop signals during the block (writing results); deliver the first one held at its end.

    Delivered "as it would have been": to the handler that was in place (which
    raises :class:`Stopped`, ``KeyboardInterrupt``, or is Python's default --
    then the signal is raised again with that default restored). Nested blocks
    hand the signal to the enclosing one. A no-op outside the main thread.
    """
    if not _main_thread():
        yield
        return
    held: list = []

    def hold(signum, frame):
        held.append(signum)

    old = {s: signal.signal(s, hold) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        if held:
            s = held[0]
            h = old[s]
            if callable(h):
                h(s, None)
            elif h == signal.SIG_DFL:
                signal.raise_signal(s)


# --------------------------------------------------------------------------- pool workers
_worker = {"busy": False, "stop": None, "pool": False}


class _Skipped(KeyboardInterrupt):
    """A task queued after a stop signal: not started."""


def _worker_signal(signum, frame):
    first = _worker["stop"] is None
    if first:
        _worker["stop"] = signum
    if first and _worker["busy"]:
        raise Stopped(signum)


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
                if os.getppid() != parent:  # the parent died before the call
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch():
        import time

        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="pf_gym-parent-watch", daemon=True).start()


def worker_init(parent: int) -> None:
    """Set up a pool process forked or spawned by process ``parent`` (see the module docstring)."""
    _die_with_parent(parent)
    _worker.update(busy=False, stop=None, pool=True)
    for s in STOP_SIGNALS:
        signal.signal(s, _worker_signal)


@contextlib.contextmanager
def worker_task():
    """Run one task in a pool process: a stop signal interrupts it once; after a stop, the task is skipped."""
    if _worker["stop"] is not None:
        raise _Skipped("skipped: a stop signal arrived before this task started")
    _worker["busy"] = True
    try:
        yield
    finally:
        _worker["busy"] = False
