"""``pf-gym compile``: fill the kernel cache ahead of a run, in parallel processes."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from pf_gym.cli.common import UsageError


def add_parser(sub) -> None:
    s = sub.add_parser(
        "compile",
        help="compile the kernels into the cache ahead of a run",
        description="Compile (or find in the cache) the kernels of the env, the harness, the learning envs and the built-in laws "
        "(pf_gym.bench.run.runner.compile_kernels), split into --jobs parts that run in parallel processes, so that "
        "a first run, a test session or a container image starts warm. The cache is $PF_GYM_CACHE_DIR or "
        "~/.cache/pf_gym, keyed by the package version and its sources. Exit status 1 if a part failed.",
    )
    s.add_argument("--jobs", type=int, default=None, help="parallel processes (default: the number of cores)")
    s.add_argument("--part", default=None, help=argparse.SUPPRESS)  # K/N: one part, in a child process
    s.add_argument("--quiet", action="store_true", help="print nothing but errors")


def _part(text: str) -> tuple[int, int]:
    try:
        k, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise UsageError(f"--part: expected K/N, got {text!r}") from None
    if not 0 <= k < n:
        raise UsageError(f"--part: expected 0 <= K < N, got {text!r}")
    return k, n


def run_command(args) -> int:
    from pf_gym.bench.run.runner import compile_kernels

    if args.part is not None:
        k, n = _part(args.part)
        compile_kernels(k, n, progress=not args.quiet)
        return 0
    jobs = (os.cpu_count() or 1) if args.jobs is None else args.jobs
    if jobs < 1:
        raise UsageError(f"--jobs: expected a positive integer, got {args.jobs}")
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "pf_gym", "compile"] + (["--quiet"] if args.quiet else [])
    children = [subprocess.Popen(cmd + ["--part", f"{k}/{jobs}"]) for k in range(1, jobs)]
    code = 0
    try:
        compile_kernels(0, jobs, progress=not args.quiet)
    except Exception as e:  # noqa: BLE001 - reported, and the children still waited for
        print(f"pf-gym compile: part 0/{jobs} failed: {type(e).__name__}: {e}", file=sys.stderr)
        code = 1
    finally:
        for p in children:
            if p.wait() != 0:
                print(f"pf-gym compile: part {p.args[-1]} exited with {p.returncode}", file=sys.stderr)
                code = 1
    if not args.quiet:
        print(f"kernels ready in {time.perf_counter() - t0:.1f} s ({jobs} process{'es' if jobs > 1 else ''})", flush=True)
    return code
