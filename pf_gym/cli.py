"""``pf-gym``: reproduce the paper's case studies, benchmark controllers, Monte-Carlo starts.

    pf-gym reproduce {tracking-vs-following,stability,all,checks}
    pf-gym bench --scenario S [--controllers a,NAME=SPEC,...] [--param NAME.key=value ...] [--seeds N]
    pf-gym montecarlo --starts N [--reference R] [--profile P] [--controller SPEC]
    pf-gym rerun PATH/results.json [--index K]
    pf-gym speed ...

Common options: ``--out DIR`` (default ``runs/<UTC timestamp>``), ``--workers K``,
``--seed S``, ``--quiet``. Exit status: 0 on success, 1 if a paper claim or a design check
fails (reproduce), an episode raised (bench, montecarlo; after everything is saved;
``--keep-going`` makes it 0) or a re-run does not match (rerun), 2 on bad
arguments (every controller spec and parameter is checked before any episode
runs), 130 on Ctrl-C. Diverged and timed-out episodes are results, not errors.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

STUDIES = ("tracking-vs-following", "stability")


def _int_at_least(name, lo):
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


def _positive_float(name):
    def parse(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a positive number, got {s!r}") from None
        if not v > 0 or v != v or v == float("inf"):
            raise argparse.ArgumentTypeError(f"{name} must be a positive finite number, got {s!r}")
        return v

    return parse


def _common(p):
    g = p.add_argument_group("common options")
    g.add_argument("--out", type=Path, default=None, help="output directory (default: runs/<UTC timestamp>)")
    g.add_argument("--workers", type=_int_at_least("--workers", 1), default=1, help="worker processes (default 1: in-process)")
    g.add_argument(
        "--backend", choices=("process", "ray"), default="process", help="parallel backend (ray: pip install 'pf_gym[ray]')"
    )
    g.add_argument("--address", default=None, help="Ray cluster address (with --backend ray; default: a local instance)")
    g.add_argument("--seed", type=_int_at_least("--seed", 0), default=None, help="base seed (episodes use seed, seed+1, ...)")
    g.add_argument("--max-time", type=_positive_float("--max-time"), default=None, help="override the episodes' time limit (s)")
    g.add_argument("--quiet", action="store_true", help="no progress bars")


def _compare_options(p):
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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="pf-gym", description="Pose-following with dual quaternions: reproduce, benchmark, Monte-Carlo."
    )
    sub = p.add_subparsers(dest="command", metavar="{reproduce,bench,montecarlo,rerun,speed}")
    r = sub.add_parser(
        "reproduce",
        help="reproduce the paper's case studies and check its claims",
        description="Run study 1 (tracking-vs-following), study 2 (stability) or both; save results, "
        "figures and the claims check. 'all' also runs the design checks (pf_gym.bench.checks: closed-loop error "
        "dynamics on an anisotropic plant, the tracking baseline's designed convergence, the origin sensitivity of "
        "the paper's law); --max-time and --seed apply to the studies only. Exit status 1 if a claim or check fails.",
    )
    r.add_argument(
        "study",
        choices=(*STUDIES, "all", "checks"),
        help="which study; 'all' runs both and the design checks, 'checks' the design checks only",
    )
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    _common(r)
    b = sub.add_parser(
        "bench", help="run controllers on a scenario", description="Run controllers on a scenario with common random numbers."
    )
    b.add_argument("--scenario", required=True, help="built-in scenario name or path to a .toml file")
    b.add_argument(
        "--controllers",
        default=None,
        help="comma-separated variant names of the scenario, controller specs (pose-following, package.module:attr, "
        "path/to/file.py:attr, an entry-point name, sb3:PATH, learned-theta[:PATH]) or NAME=SPEC (default: all variants)",
    )
    b.add_argument("--seeds", type=_int_at_least("--seeds", 1), default=None, help="episodes per start (default: the scenario's)")
    b.add_argument("--no-figures", action="store_true", help="skip the figures")
    _compare_options(b)
    _common(b)
    m = sub.add_parser(
        "montecarlo",
        help="success rate from random starts",
        description="Random starts from the env's sampler; "
        "success = pose error below --tolerance and θ̇ at the profile before θf. Prints the success rate with a "
        "95%% Wilson interval and saves the failures' seeds (failures.json).",
    )
    m.add_argument("--starts", type=_int_at_least("--starts", 1), required=True, help="number of random starts")
    m.add_argument("--reference", default="spatial", help="reference name (default spatial)")
    m.add_argument("--profile", default="fast", help="velocity profile preset (default fast)")
    m.add_argument("--controller", default="pose-following", help="controller spec (default pose-following)")
    m.add_argument("--radius", type=_positive_float("--radius"), default=3.0, help="start-position ball radius, m (default 3)")
    m.add_argument("--dt", type=_positive_float("--dt"), default=1e-3, help="control period, s (default 1e-3)")
    m.add_argument(
        "--tolerance", type=_positive_float("--tolerance"), default=1e-3, help="pose-error bound (m and rad, default 1e-3)"
    )
    m.add_argument(
        "--theta-dot-tolerance",
        type=_positive_float("--theta-dot-tolerance"),
        default=1e-3,
        help="|θ̇ − θ_vd| bound (default 1e-3)",
    )
    _compare_options(m)
    _common(m)
    rr = sub.add_parser(
        "rerun",
        help="re-run a saved run and compare every number",
        description="Re-run the episodes of a results.json with the same controllers, seeds and env and compare every "
        "per-episode number bit for bit: prints 'match' or a table of differences, and any changed source or "
        "variant that cannot be re-created. Exit status 0 on a match, 1 otherwise.",
    )
    rr.add_argument("results", type=Path, help="path to a results.json (or the folder holding it)")
    rr.add_argument("--index", type=_int_at_least("--index", 0), default=None, help="re-run only the row with this index")
    rr.add_argument(
        "--workers", type=_int_at_least("--workers", 1), default=None, help="worker processes (default: the recorded)"
    )
    rr.add_argument("--quiet", action="store_true", help="no progress bars")
    s = sub.add_parser("speed", help="speed benchmarks (pf_gym.bench.speed)", add_help=False)
    s.add_argument("args", nargs=argparse.REMAINDER)
    return p


class UsageError(Exception):
    """A bad argument: printed with the subcommand's usage, exit status 2."""


def _out_dir(args) -> Path:
    from pf_gym.bench.io import default_out_dir

    return args.out if args.out is not None else default_out_dir()


def _say(args, *msg):
    print(*msg, flush=True)


def _run(sc, args, desc=None, success=None):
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


def _overrides(sc, args, seeds=None):
    try:
        return sc.replace(seed=args.seed, max_time=args.max_time, seeds=seeds)
    except ValueError as e:
        raise UsageError(str(e)) from None


def cmd_reproduce(args) -> int:
    from pf_gym.bench import claims as C
    from pf_gym.bench.checks import design_checks
    from pf_gym.bench.io import atomic_write_text, write_json
    from pf_gym.bench.report import metrics_table
    from pf_gym.bench.results import save_run
    from pf_gym.bench.scenarios import load_scenario

    out = _out_dir(args)
    studies = {"all": STUDIES, "checks": ()}.get(args.study, (args.study,))
    all_claims, interrupted = [], False
    for name in studies:
        sc = _overrides(load_scenario(name), args)
        res = _run(sc, args, desc=name)
        cl = C.check(res)
        d = out / name if args.study == "all" else out
        save_run(res, d, claims=cl, figures=not args.no_figures, argv=sys.argv)
        labels = {v.name: v.display for v in sc.variants}
        _say(args, f"\n## {name}  ({len(res.rows)} episodes, {res.wall_time:.1f} s)\n")
        _say(args, metrics_table(res.rows, sc.kind, labels))
        all_claims += cl
        interrupted |= res.interrupted
        if res.interrupted:
            break
    if args.study in ("all", "checks") and not interrupted:
        t0 = time.perf_counter()
        try:
            checks = design_checks()
        except KeyboardInterrupt:
            checks, interrupted = [], True
        all_claims += checks
        _say(args, f"\n## Design checks  ({len(checks)} checks, {time.perf_counter() - t0:.1f} s)")
    if args.study in ("all", "checks"):
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "claims.md", "# Claims check\n\n" + C.claims_markdown(all_claims) + "\n")
        write_json(out / "claims.json", C.ordered(all_claims))
    _say(args, "\n## Claims (what each row tests; the evidence of every row is in claims.md)\n")
    _say(args, C.claims_table(all_claims))
    failed = [c["id"] for c in C.ordered(all_claims) if c["passed"] is False]
    na = [c["id"] for c in C.ordered(all_claims) if c["passed"] is None]
    n_ok = len(all_claims) - len(failed) - len(na)
    _say(
        args,
        f"\n{n_ok}/{len(all_claims)} checks pass"
        + (f"; not judged (metric not available): {na}" if na else "")
        + (f"; FAILED: {failed}" if failed else ""),
    )
    _say(args, f"results in {out}")
    if interrupted:
        print(f"interrupted: the finished episodes are saved in {out}", file=sys.stderr)
        return 130
    return 1 if failed else 0


def _report_errors(res, args, out) -> int:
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


def cmd_bench(args) -> int:
    from pf_gym.bench.report import metrics_table
    from pf_gym.bench.results import save_run
    from pf_gym.bench.scenarios import load_scenario

    try:
        sc = load_scenario(args.scenario)
    except ValueError as e:
        raise UsageError(f"--scenario: {e}") from None
    from pf_gym.bench.selection import parse_params, select_variants

    try:
        params = parse_params(args.param)
        if args.controllers is not None or params:
            sc = sc.replace(variants=select_variants(sc, args.controllers, params))  # every spec loaded, constructed once
    except ValueError as e:
        raise UsageError(str(e)) from None
    sc = _overrides(sc, args, seeds=args.seeds)
    out = _out_dir(args)
    res = _run(sc, args)
    save_run(res, out, figures=not args.no_figures, argv=sys.argv)
    _say(args, f"\n## {sc.name}  ({len(res.rows)} episodes, {res.wall_time:.1f} s)\n")
    labels = {v.name: v.display for v in sc.variants}
    _say(args, "Frame-invariant metrics (ranking):\n")
    _say(args, metrics_table(res.rows, "compare", labels))
    _say(args, f"\n{sc.kind} metrics (the paper's ∫‖p_e‖dt is not frame-invariant):\n")
    _say(args, metrics_table(res.rows, sc.kind, labels))
    for r in res.rows:
        if r["failed"] and r["status"] != "error":
            _say(args, f"failed: {r['variant']} start {r['start']} seed {r['seed']}: {r['status']} ({r['failure']})")
    _say(args, f"results in {out}")
    if res.interrupted:
        print(f"interrupted: the finished episodes are saved in {out}", file=sys.stderr)
        return 130
    return _report_errors(res, args, out)


def cmd_montecarlo(args) -> int:
    from pf_gym.bench import montecarlo as MC
    from pf_gym.bench.io import write_json
    from pf_gym.bench.results import save_run

    try:
        sc = MC.montecarlo_scenario(
            args.starts,
            reference=args.reference,
            profile=args.profile,
            controller=args.controller,
            seed=0 if args.seed is None else args.seed,
            radius=args.radius,
            dt=args.dt,
            max_time=args.max_time or 120.0,
            params=_montecarlo_params(args),
        )
    except ValueError as e:
        raise UsageError(str(e)) from None
    out = _out_dir(args)
    res = _run(sc, args, desc="montecarlo", success=(args.tolerance, args.tolerance, args.theta_dot_tolerance))
    summary = MC.summarize(res, args.tolerance, args.theta_dot_tolerance)
    save_run(res, out, figures=False, argv=sys.argv, extra={"montecarlo": {k: v for k, v in summary.items() if k != "failures"}})
    write_json(out / "failures.json", summary["failures"])
    if not summary["starts"]:
        print(f"interrupted before any start finished; nothing to report in {out}", file=sys.stderr)
        return 130
    lo, hi = summary["wilson95"]
    _say(
        args,
        f"\nmontecarlo: {summary['successes']}/{summary['starts']} starts converge "
        f"(‖p_e‖, φ_e < {args.tolerance:g} and |θ̇ − θ_vd| < {args.theta_dot_tolerance:g} before θf)",
    )
    med = summary["median_time_to_success"]
    _say(
        args,
        f"success rate {summary['success_rate']:.4f}, 95% Wilson interval [{lo:.4f}, {hi:.4f}]; median time to success "
        + ("n/a" if med is None else f"{med:.2f} s")
        + f"; {res.wall_time:.1f} s wall",
    )
    _say(args, f"{len(summary['failures'])} failures' seeds in {out / 'failures.json'}")
    if res.interrupted:
        print(f"interrupted: the finished episodes are saved in {out}", file=sys.stderr)
        return 130
    return _report_errors(res, args, out)


def _montecarlo_params(args) -> dict:
    from pf_gym.bench.selection import parse_params

    try:
        params = parse_params(args.param)
    except ValueError as e:
        raise UsageError(str(e)) from None
    unknown = sorted(set(params) - {args.controller})
    if unknown:
        raise UsageError(f"--param: unknown variant(s) {unknown}; the run's only variant is {args.controller!r}")
    return params.get(args.controller, {})


def cmd_rerun(args) -> int:
    from pf_gym.bench.rerun import rerun_run

    path = args.results / "results.json" if args.results.is_dir() else args.results
    try:
        report = rerun_run(path, args.index, workers=args.workers, progress=not args.quiet)
    except ValueError as e:
        raise UsageError(str(e)) from None
    print(report.text() or "nothing to re-run", flush=True)
    return 0 if report.match else 1


def cmd_speed(args) -> int:
    try:
        from pf_gym.bench import speed
    except ModuleNotFoundError:
        print("pf-gym speed: pf_gym.bench.speed is not available in this installation", file=sys.stderr)
        return 2
    rc = speed.main(args.args)
    return int(rc or 0)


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
    cmds = {"reproduce": cmd_reproduce, "bench": cmd_bench, "montecarlo": cmd_montecarlo, "rerun": cmd_rerun, "speed": cmd_speed}
    try:
        return cmds[ns.command](ns)
    except UsageError as e:
        print(f"pf-gym {ns.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
