"""What every ``pf-gym`` command shares: argument types, the common options, usage errors, the output folder,
running a scenario, the messages of an interrupted run.

A command gets, without code of its own: ``--out`` checked, created and
claimed by :func:`out_dir` before any episode (a bad one is a usage error
naming ``--out``; a non-empty one is refused unless ``--force``; the default
``runs/<UTC time>`` is unique); the folder's end state recorded, or the folder
removed if nothing was written in it (:func:`finish`, called by ``main``);
SIGINT / SIGTERM / SIGHUP handled like Ctrl-C with the exit status
``128 + signal`` (``main``, :mod:`pf_gym.bench.run.signals`); ``--workers``
capped at the number of episodes, saying so (:func:`run`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pf_gym.bench.run.backends import STALL_TIMEOUT

#: ``(folder, args)`` claimed by :func:`out_dir` during this command (finished by ``main``)
CLAIMED: list = []


def int_at_least(name, lo):
    """An argparse type: an integer >= ``lo``, else an error naming ``name``."""
    kind = "positive" if lo == 1 else "non-negative"

    def parse(s):
        try:
            v = int(s)
        except ValueError:
            v = lo - 1
        if v < lo:
            raise argparse.ArgumentTypeError(f"{name} must be a {kind} integer, got {s!r}")
        return v

    return parse


def seed_count(name):
    """An argparse type: a count of seeds in [1, :data:`pf_gym.bench.run.scenario.MAX_SEEDS`], checked before anything is
    allocated (a huge count is refused, never expanded into a list)."""
    from pf_gym.bench.run.scenario import MAX_SEEDS

    def parse(s):
        v = int_at_least(name, 1)(s)
        if v > MAX_SEEDS:
            raise argparse.ArgumentTypeError(f"{name} must be at most {MAX_SEEDS:,} seeds per start, got {s!r}")
        return v

    return parse


def seed_spec(name):
    """An argparse type: ``N`` or ``A:B`` (seeds A..B−1) with at most :data:`~pf_gym.bench.run.scenario.MAX_SEEDS` seeds
    and seeds below :data:`~pf_gym.bench.run.scenario.MAX_SEED`; the text is returned unchanged (the study parses it)."""
    from pf_gym.bench.run.scenario import MAX_SEED, MAX_SEEDS

    def parse(s):
        a, sep, b = str(s).strip().partition(":")
        try:
            lo, hi = (int(a), int(b)) if sep else (0, int(a))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected N (a positive count) or A:B (seeds A..B-1), got {s!r}") from None
        if not 0 <= lo < hi:
            raise argparse.ArgumentTypeError(
                f"{name}: expected N (a positive count) or A:B (seeds A..B-1, 0 <= A < B), got {s!r}"
            )
        if hi - lo > MAX_SEEDS or hi > MAX_SEED:
            raise argparse.ArgumentTypeError(f"{name}: at most {MAX_SEEDS:,} seeds, each below 2**62, got {s!r}")
        return s

    return parse


def base_seed(s):
    """An argparse type: ``--seed``, an integer in [0, 2**62]."""
    from pf_gym.bench.run.scenario import MAX_SEED

    v = int_at_least("--seed", 0)(s)
    if v > MAX_SEED:
        raise argparse.ArgumentTypeError(f"--seed must be at most 2**62, got {s!r}")
    return v


def stall_seconds(s):
    """``--stall-timeout``: positive seconds, or 0 for never."""
    try:
        v = float(s)
    except ValueError:
        v = -1.0
    if not (v == 0 or 0 < v < float("inf")):
        raise argparse.ArgumentTypeError(f"--stall-timeout must be a positive number of seconds, or 0 for never; got {s!r}")
    return v


def positive_float(name):
    def parse(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a positive number, got {s!r}") from None
        if not v > 0 or v != v or v == float("inf"):
            raise argparse.ArgumentTypeError(f"{name} must be a positive finite number, got {s!r}")
        return v

    return parse


def add_common(p):
    g = p.add_argument_group("common options")
    g.add_argument("--out", type=Path, default=None, help="output folder, new or empty (default: a new runs/<UTC time>)")
    g.add_argument("--force", action="store_true", help="let --out be a previous run's folder: its contents are deleted first")
    g.add_argument(
        "--workers",
        type=int_at_least("--workers", 1),
        default=None,
        help="worker processes, or Ray tasks at once (default: 1 = in-process; with --backend ray every CPU of the cluster)",
    )
    g.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where the chunks of episodes run: local processes, or a Ray cluster (pip install 'pf_gym[ray]')",
    )
    g.add_argument(
        "--address",
        default=None,
        help="with --backend ray: the cluster to join (e.g. auto, or HOST:6379 of `ray start --head`; default: a new local one)",
    )
    g.add_argument(
        "--retries",
        type=int_at_least("--retries", 0),
        default=2,
        help="times a chunk whose worker died (killed, out of memory, node lost) is run again before its episodes are "
        "recorded as errors (default 2)",
    )
    g.add_argument(
        "--stall-timeout",
        type=stall_seconds,
        default=STALL_TIMEOUT,
        help="seconds a worker process may run without finishing one period of its batch before its chunk is given "
        "up as hung: killed, its episodes recorded as errors, not run again (default %(default)g; 0: never; with "
        "--workers 2 or more; in one process, Ctrl-C stops a hung controller and saves the finished episodes)",
    )
    g.add_argument("--seed", type=base_seed, default=None, help="base seed (episodes use seed, seed+1, ...)")
    g.add_argument("--max-time", type=positive_float("--max-time"), default=None, help="override the episodes' time limit (s)")
    g.add_argument("--quiet", action="store_true", help="no progress bars")
    g.add_argument(
        "--json-rows",
        action="store_true",
        help="also keep every episode's row in results.json (always in episodes.parquet; "
        "runs of at most 2000 episodes keep them in results.json anyway)",
    )
    g.add_argument("--verbose", action="store_true", help="print the traceback (file and line) of an episode that raised")


def add_compare_options(p):
    g = p.add_argument_group("controllers")
    g.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME.key=value",
        help='a controller parameter of variant NAME (repeatable); value as in TOML ([3, 6], true, 0.5, "fast") '
        "or a bare string (fast)",
    )
    g.add_argument(
        "--keep-going",
        action="store_true",
        help="exit 0 even if some episodes raised (saved as errors; not when every episode did)",
    )


class UsageError(Exception):
    """A bad argument: printed with the subcommand's usage, exit status 2."""


def out_dir(args) -> Path:
    """The run's output folder, checked, created and claimed now (before any episode): ``--out`` or a new default.

    A usage error names ``--out`` if the folder cannot be used (a file, below a
    file, not creatable or writable, not empty without ``--force``, in use by
    another run); see :func:`pf_gym.bench.run.files.claim_out_dir`. Calling it again
    with the same ``args`` returns the same folder.
    """
    from pf_gym.bench.run import files as io

    if hasattr(args, "backend"):
        check_backend(args)  # also before any episode (and before the folder is made): a usage error
    given = getattr(args, "out", None)
    for path, owner in CLAIMED:
        if owner is args:
            return path
    try:
        if given is None:
            path = io.default_out_dir(argv=sys.argv)
        else:
            path = io.claim_out_dir(given, force=bool(getattr(args, "force", False)), argv=sys.argv)
    except io.OutDirError as e:
        raise UsageError(f"--out: {e}" if given is not None else f"the default output folder: {e} (give --out)") from None
    CLAIMED.append((path, args))
    return path


def finish(exit_status: int, state: str) -> None:
    """Record the end of the command in every folder it claimed (``main`` calls it; see :func:`pf_gym.bench.run.files.finish_out_dir`)."""
    from pf_gym.bench.run import files as io
    from pf_gym.bench.run.signals import deferred

    with deferred():
        while CLAIMED:
            path, _ = CLAIMED.pop()
            io.finish_out_dir(path, state, exit_status)


def saved_in() -> list:
    """The folders claimed by this command that hold results (for messages)."""
    from pf_gym.bench.run.files import MARKER

    out = []
    for path, _ in CLAIMED:
        try:
            if any(p.name != MARKER for p in Path(path).iterdir()):
                out.append(path)
        except OSError:
            pass
    return out


def interrupted(out, what: str = "the finished episodes are saved") -> int:
    """Say that the run was stopped and where its results are; returns the exit status (130, 143 or 129)."""
    from pf_gym.bench.run import signals

    print(f"{signals.reason()}: {what} in {out}", file=sys.stderr, flush=True)
    return signals.exit_status()


def say(args, *msg):
    print(*msg, flush=True)


def check_backend(args) -> None:
    """``--backend`` / ``--address`` / ``--workers`` consistent and Ray importable when asked for: a usage error otherwise."""
    if getattr(args, "address", None) is not None and args.backend != "ray":
        raise UsageError(f"--address {args.address!r} is the address of a Ray cluster: give it with --backend ray")
    if args.backend == "ray":
        from pf_gym.bench.run.backends.ray_cluster import available, check_address

        if not available():
            raise UsageError("--backend ray needs Ray: pip install 'pf_gym[ray]'")
        try:
            check_address(getattr(args, "address", None))
        except ValueError as e:
            raise UsageError(str(e)) from None


def backend_options(args) -> dict:
    """The keywords of :func:`pf_gym.bench.run.runner.run_scenario` the common options give."""
    return {
        "workers": args.workers,
        "backend": args.backend,
        "address": args.address,
        "retries": args.retries,
        "stall_timeout": args.stall_timeout or None,
    }


def run(sc, args, desc=None, success=None, save_to=None):
    """Run scenario ``sc`` with the common options (``--workers`` capped at the number of episodes, saying so).

    ``save_to``: the folder the run's files will be saved in (default: ``--out``); its journal is written there as
    the chunks arrive (:mod:`pf_gym.bench.run.journal`).
    """
    from pf_gym.bench.run.journal import FILE
    from pf_gym.bench.run.runner import capped_workers, run_scenario

    check_backend(args)
    if args.workers is not None:
        n = capped_workers(sc, args.workers)
        if n < args.workers:
            print(f"--workers {args.workers}: using {n}, the number of episodes", file=sys.stderr, flush=True)
    folder = Path(save_to) if save_to is not None else out_dir(args)
    try:
        return run_scenario(
            sc, **backend_options(args), progress=not args.quiet, success=success, desc=desc, journal=folder / FILE
        )
    except ValueError as e:
        raise UsageError(str(e)) from None


def overrides(sc, args, seeds=None):
    try:
        return sc.replace(seed=args.seed, max_time=args.max_time, seeds=seeds)
    except ValueError as e:
        raise UsageError(str(e)) from None


def report_errors(res, args, out) -> int:
    """The exit status of a finished bench/montecarlo run: 1 if episodes raised (0 with --keep-going), 1 if all did."""
    from pf_gym.bench.run.results import error_summary

    groups = error_summary(res.rows)
    if not groups:
        return 0
    n = sum(len(g["episodes"]) for g in groups)
    print(f"{n} episode(s) raised (saved as status 'error' in {out}):", file=sys.stderr)
    for g in groups:
        idx = g["episodes"]
        shown = ", ".join(map(str, idx[:8])) + (", …" if len(idx) > 8 else "")
        print(f"  {g['variant']}: {len(idx)} episode(s) [{shown}]: {g['failure']}", file=sys.stderr)
        if getattr(args, "verbose", False):
            tb = next((r.get("traceback") for r in res.rows if r.get("index") in idx and r.get("traceback")), None)
            if tb:
                print("    " + tb.rstrip().replace("\n", "\n    "), file=sys.stderr)
    if not getattr(args, "verbose", False) and any(r.get("traceback") for r in res.rows):
        print("  (--verbose prints their tracebacks; they are also in results.json)", file=sys.stderr)
    if n == len(res.rows):
        print("every episode raised: nothing was measured (exit status 1 even with --keep-going)", file=sys.stderr)
        return 1
    return 0 if args.keep_going else 1
