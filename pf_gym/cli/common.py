"""What every ``pf-gym`` command shares: argument types, the common options, usage errors, running a scenario."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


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
    g.add_argument("--out", type=Path, default=None, help="output directory (default: runs/<UTC timestamp>)")
    g.add_argument("--workers", type=int_at_least("--workers", 1), default=1, help="worker processes (default 1: in-process)")
    g.add_argument(
        "--backend", choices=("process", "ray"), default="process", help="parallel backend (ray: pip install 'pf_gym[ray]')"
    )
    g.add_argument("--address", default=None, help="Ray cluster address (with --backend ray; default: a local instance)")
    g.add_argument("--seed", type=int_at_least("--seed", 0), default=None, help="base seed (episodes use seed, seed+1, ...)")
    g.add_argument("--max-time", type=positive_float("--max-time"), default=None, help="override the episodes' time limit (s)")
    g.add_argument("--quiet", action="store_true", help="no progress bars")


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
    g.add_argument("--keep-going", action="store_true", help="exit 0 even if episodes raised (they are saved as errors)")


class UsageError(Exception):
    """A bad argument: printed with the subcommand's usage, exit status 2."""


def out_dir(args) -> Path:
    from pf_gym.bench.io import default_out_dir

    return args.out if args.out is not None else default_out_dir()


def say(args, *msg):
    print(*msg, flush=True)


def run(sc, args, desc=None, success=None):
    from pf_gym.bench.runner import run_scenario

    try:
        return run_scenario(
            sc,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            progress=not args.quiet,
            success=success,
            desc=desc,
        )
    except ValueError as e:
        raise UsageError(str(e)) from None


def overrides(sc, args, seeds=None):
    try:
        return sc.replace(seed=args.seed, max_time=args.max_time, seeds=seeds)
    except ValueError as e:
        raise UsageError(str(e)) from None


def report_errors(res, args, out) -> int:
    """The exit status of a finished bench/montecarlo run: 1 if episodes raised (0 with --keep-going)."""
    from pf_gym.bench.results import error_summary

    groups = error_summary(res.rows)
    if not groups:
        return 0
    n = sum(len(g["episodes"]) for g in groups)
    print(f"{n} episode(s) raised (saved as status 'error' in {out}):", file=sys.stderr)
    for g in groups:
        idx = g["episodes"]
        shown = ", ".join(map(str, idx[:8])) + (", …" if len(idx) > 8 else "")
        print(f"  {g['variant']}: {len(idx)} episode(s) [{shown}]: {g['failure']}", file=sys.stderr)
    return 0 if args.keep_going else 1
