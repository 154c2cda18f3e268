"""``pf-gym bench``: run controllers on a scenario with common random numbers."""

from __future__ import annotations

import sys

from pf_gym.cli.common import (
    UsageError,
    add_common,
    add_compare_options,
    int_at_least,
    interrupted,
    out_dir,
    overrides,
    report_errors,
    run,
    say,
)


def add_parser(sub) -> None:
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
    b.add_argument("--seeds", type=int_at_least("--seeds", 1), default=None, help="episodes per start (default: the scenario's)")
    b.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_compare_options(b)
    add_common(b)


def run_command(args) -> int:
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
    sc = overrides(sc, args, seeds=args.seeds)
    out = out_dir(args)
    res = run(sc, args)
    save_run(res, out, figures=not args.no_figures, argv=sys.argv)
    say(args, f"\n## {sc.name}  ({len(res.rows)} episodes, {res.wall_time:.1f} s)\n")
    labels = {v.name: v.display for v in sc.variants}
    say(args, "Frame-invariant metrics (ranking):\n")
    say(args, metrics_table(res.rows, "compare", labels))
    say(args, f"\n{sc.kind} metrics (the paper's ∫‖p_e‖dt is not frame-invariant):\n")
    say(args, metrics_table(res.rows, sc.kind, labels))
    for r in res.rows:
        if r["failed"] and r["status"] != "error":
            say(args, f"failed: {r['variant']} start {r['start']} seed {r['seed']}: {r['status']} ({r['failure']})")
    say(args, f"results in {out}")
    if res.interrupted:
        return interrupted(out)
    return report_errors(res, args, out)
