"""``pf-gym``: reproduce the paper's case studies, benchmark and tune controllers, the task suite, Monte-Carlo starts.

    pf-gym reproduce {tracking-vs-following,stability,all,checks}
    pf-gym bench --scenario S [--controllers a,NAME=SPEC,...] [--param NAME.key=value ...] [--seeds N] [--tuned PATH]
    pf-gym montecarlo --starts N [--reference R] [--profile P] [--controller SPEC]
    pf-gym tune --scenario S --controllers SPEC,... --trials N [--train-seeds N|A:B] [--test-seeds N|A:B] [--space NAME.key=low:high[:log]]
    pf-gym suite [--tasks T,...|--list] [--controllers SPEC,...] [--split test|train] [--seeds N] [--tuned PATH]
    pf-gym rerun PATH/results.json [--index K] [--recover]
    pf-gym speed ...
    pf-gym compile [--jobs N]

Common options: ``--out DIR`` (a new or empty folder; default: a new
``runs/<UTC time>``), ``--force`` (reuse a previous run's folder, deleting its
contents), ``--workers K``, ``--seed S``, ``--quiet``. Exit status: 0 on
success, 1 if a paper claim or a design check fails (reproduce), an episode
raised (bench, montecarlo, suite; after everything is saved; ``--keep-going`` makes it
0 unless every episode raised), trials raised or a controller completed none (tune),
or a re-run does not match (rerun), 2 on bad
arguments (every controller spec and parameter, every start and the output
folder are checked before any episode runs), 130 on Ctrl-C, 143 on SIGTERM,
129 on SIGHUP (the finished episodes are saved, and the command says where), 141 when the
reader of its output went away (``pf-gym ... | head``); a full disk or a read-only folder is one line
naming the file (status 1), not a traceback.
Diverged and timed-out episodes are results, not errors.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys

from pf_gym import __version__
from pf_gym.bench.run import signals
from pf_gym.cli import bench, common, montecarlo, precompile, reproduce, rerun, speed, suite, tune
from pf_gym.cli.common import UsageError

#: the subcommands, in the order of ``pf-gym --help``: each module has ``add_parser(sub)`` and ``run_command(args)``
COMMANDS = {
    "reproduce": reproduce,
    "bench": bench,
    "montecarlo": montecarlo,
    "tune": tune,
    "rerun": rerun,
    "suite": suite,
    "speed": speed,
    "compile": precompile,
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="pf-gym", description="Pose-following with dual quaternions: reproduce, benchmark, Monte-Carlo, tune."
    )
    p.add_argument("--version", action="version", version=f"pf-gym {__version__}")
    sub = p.add_subparsers(dest="command", metavar="{" + ",".join(COMMANDS) + "}")
    for module in COMMANDS.values():
        module.add_parser(sub)
    return p


def main(argv=None) -> int:
    """Entry point of the ``pf-gym`` console script; returns the exit status."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv and argv[0] == "speed":
        ns = argparse.Namespace(command="speed", args=argv[1:])
    else:
        try:
            ns = parser.parse_args(argv)
        except SystemExit as e:
            return int(e.code or 0)
    if ns.command is None:
        parser.print_help()
        return 2
    with signals.handle_stops():
        return _run(ns)


def _run(ns) -> int:
    """Run a command under :func:`signals.handle_stops`; the output folders' end state recorded whatever happens."""
    rc, state = 1, "failed"
    try:
        rc = COMMANDS[ns.command].run_command(ns)
        state = "finished"
    except UsageError as e:
        _say(f"pf-gym {ns.command}: error: {e}")
        rc = 2
    except KeyboardInterrupt:
        rc = signals.exit_status()
        _say(f"pf-gym {ns.command}: {signals.reason()}; {_where()}")
    except BrokenPipeError:  # the reader of the output went away (`pf-gym suite --list | head -1`): stop, as Unix tools do
        _silence_stdout()
        rc, state = EXIT_BROKEN_PIPE, "interrupted"
    except OSError as e:
        if e.errno not in WRITE_ERRNOS:
            raise
        _say(f"pf-gym {ns.command}: error: cannot write {e.filename or 'the output'}: {e.strerror}; {_where()}")
        rc = 1
    finally:
        if signals.received() is not None:
            rc = signals.exit_status()
        try:
            common.finish(rc, "interrupted" if rc > 128 else state)
        except OSError as e:
            _say(
                f"pf-gym {ns.command}: error: cannot record the end of the run in {e.filename or 'the output folder'}: {e.strerror}"
            )
    return rc


#: 128 + SIGPIPE, the status of a Unix tool whose output pipe closed
EXIT_BROKEN_PIPE = 141
#: errors of writing the results that end a command with a message instead of a traceback
WRITE_ERRNOS = frozenset(
    getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EROFS", "EIO", "EFBIG", "EACCES", "EPERM") if hasattr(errno, n)
)


def _where() -> str:
    saved = common.saved_in()
    return f"what was saved is in {', '.join(map(str, saved))}" if saved else "nothing was saved"


def _say(message: str) -> None:
    """A message on stderr, unless stderr is gone too."""
    try:
        print(message, file=sys.stderr)
    except (BrokenPipeError, OSError, ValueError):
        pass


def _silence_stdout() -> None:
    """Point stdout at the null device, so that the interpreter's last flush at exit does not fail again."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # no real file descriptor (captured output): nothing to flush
        pass
