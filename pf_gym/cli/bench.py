"""``pf-gym bench``: run controllers on a scenario with common random numbers."""

from __future__ import annotations

import sys

from pf_gym.cli.common import (
    UsageError,
    add_common,
    add_compare_options,
    interrupted,
    out_dir,
    overrides,
    report_errors,
    run,
    say,
    seed_count,
)


def add_parser(sub) -> None:
    b = sub.add_parser(
        "bench", help="run controllers on a scenario", description="Run controllers on a scenario with common random numbers."
    )
    b.add_argument(
        "--scenario", default=None, help="built-in scenario name or path to a .toml file (with --tuned: default the file's own)"
    )
    b.add_argument(
        "--controllers",
        default=None,
        help="comma-separated variant names of the scenario, controller specs (pose-following, package.module:attr, "
        "path/to/file.py:attr, an entry-point name, sb3:PATH, learned-theta[:PATH]) or NAME=SPEC (default: all variants); "
        "a spec meets the env the scenario gives that spec (pose-tracking on study 1: its timing law)",
    )
    b.add_argument("--seeds", type=seed_count("--seeds"), default=None, help="episodes per start (default: the scenario's)")
    b.add_argument("--no-figures", action="store_true", help="skip the figures")
    b.add_argument(
        "--tuned",
        default=None,
        metavar="PATH",
        help="run the controllers of a tuned.json (pf-gym tune) as variants tuned:LABEL, before any --controllers; "
        "without --scenario on the scenario and test seeds they were tuned on, where the test scores must be reproduced "
        "(exit status 1 if not)",
    )
    b.add_argument(
        "--allow-changed",
        action="store_true",
        help="with --tuned: run a controller file or model even if its sha256 differs from the one tuned.json recorded "
        "(loading it runs code; refused by default)",
    )
    add_compare_options(b)
    add_common(b)


def run_command(args) -> int:
    from pf_gym.bench.run.results import metrics_table, save_run
    from pf_gym.bench.run.scenario import load_scenario, parse_params, select_variants, with_scenario_env

    if args.scenario is None and args.tuned is None:
        raise UsageError("--scenario is required (or --tuned PATH: the scenario the controllers were tuned on)")
    origin = {}
    try:
        sc = load_scenario(args.scenario) if args.scenario is not None else None
    except ValueError as e:
        raise UsageError(f"--scenario: {e}") from None
    try:
        params = parse_params(args.param)
        if args.tuned is not None:
            sc, origin = _with_tuned(sc, args, params)
        elif args.controllers is not None or params:
            # every spec loaded, constructed once; a bare spec meets the env the scenario gives it (pose-tracking: T)
            sc = sc.replace(variants=with_scenario_env(sc, select_variants(sc, args.controllers, params)))
    except ValueError as e:
        raise UsageError(str(e)) from None
    sc = overrides(sc, args, seeds=args.seeds)
    out = out_dir(args)
    res = run(sc, args)
    extra = None
    if origin:
        for name, where in origin.items():
            res.controllers[name] = {**res.controllers[name], "tuned_from": where}  # provenance: the parameters' file
        extra = {"tuned": _tuned_check(res, args, origin)}
    save_run(res, out, figures=not args.no_figures, argv=sys.argv, extra=extra, json_rows=True if args.json_rows else None)
    say(args, f"\n## {sc.name}  ({len(res.rows)} episodes, {res.wall_time:.1f} s)\n")
    labels = {v.name: v.display for v in sc.variants}
    say(args, "Frame-invariant metrics (ranking):\n")
    say(args, metrics_table(res.rows, "compare", labels))
    say(args, "\nThe paper's metrics (its ∫‖p_e‖dt is not frame-invariant):\n")
    say(args, metrics_table(res.rows, "generic", labels))
    for r in res.rows:
        if r["failed"] and r["status"] != "error":
            say(args, f"failed: {r['variant']} start {r['start']} seed {r['seed']}: {r['status']} ({r['failure']})")
    if extra:
        say(args, "\n" + extra["tuned"]["text"])
    say(args, f"results in {out}")
    if res.interrupted:
        return interrupted(out)
    status = report_errors(res, args, out)
    differ = [n for n, c in (extra or {}).get("tuned", {}).get("controllers", {}).items() if c["reproduced"] is False]
    if differ:
        print(f"{differ}: the tuning scores differ from the test scores in {args.tuned} (code or data changed?)", file=sys.stderr)
        return 1
    return status


def _with_tuned(sc, args, params):
    """The scenario of ``bench --tuned``: the tuned variants, then any --controllers; ``{name: tuned_from}``."""
    from pf_gym.bench.run.scenario import select_variants, with_scenario_env
    from pf_gym.bench.tune import tuned as tuned_file

    own = sc is None
    if own:
        sc = tuned_file.tuned_scenario(args.tuned)
    variants, origin = tuned_file.tuned_variants(args.tuned, sc, from_file=own, allow_changed=args.allow_changed)
    bad = sorted(set(params) & set(origin))
    if bad:
        raise ValueError(f"--param: {bad} are tuned; their parameters come from {args.tuned} (bench the spec to change them)")
    others = (
        with_scenario_env(sc, select_variants(sc, args.controllers, params)) if args.controllers is not None or params else []
    )
    return sc.replace(variants=variants + others), origin


def _tuned_check(res, args, origin) -> dict:
    """Per tuned variant the tuning score of this run against the file's test score (equal on its own scenario and seeds)."""
    from pf_gym.bench.tune import tuned as tuned_file

    recorded = tuned_file.recorded_test_scores(args.tuned)
    own = args.scenario is None and args.seed is None and args.seeds is None and args.max_time is None
    by = res.by_variant()
    out, lines = {}, [f"Tuning score (pf_gym.bench.tune.tuned) of the tuned controllers; parameters from {args.tuned}:"]
    for name in origin:
        ev = tuned_file.Evaluation.of(by.get(name, []))
        rec = recorded.get(name) or {}
        same = own and rec.get("values") is not None  # the file's scenario and test seeds, and a test score to compare
        match = same and ev.values == rec["values"]
        out[name] = {"run": ev.record(), "tuned_json_test_score": rec.get("mean"), "reproduced": match if same else None}
        s = ev.summary
        got = "no value (" + str(ev.failure) + ")" if ev.failure else f"{s['mean']:.4f}"
        if same:
            note = ("reproduces" if match else "DIFFERS FROM") + f" the test score of tuned.json, {rec.get('mean')}"
        else:
            note = f"not the tuning's scenario and test seeds, or no test score; tuned.json test score {rec.get('mean')}"
        lines.append(f"  {name}: {got} ({note})")
    return {"file": str(args.tuned), "controllers": out, "text": "\n".join(lines)}
