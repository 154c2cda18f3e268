"""``pf-gym reproduce``: the paper's two case studies, the claims and the design checks."""

from __future__ import annotations

import functools
import sys
import time

from pf_gym.cli.common import (
    add_common,
    interrupted,
    out_dir,
    overrides,
    run,
    say,
)

STUDIES = ("tracking-vs-following", "stability")


def add_parser(sub) -> None:
    r = sub.add_parser(
        "reproduce",
        help="reproduce the paper's case studies and check its claims",
        description="Run study 1 (tracking-vs-following), study 2 (stability) or both; save results, "
        "figures and the claims check. 'all' also runs the design checks (pf_gym.bench.paper.checks: closed-loop error "
        "dynamics on an anisotropic plant, the tracking baseline's designed convergence, the origin sensitivity of "
        "the paper's law); --max-time and --seed apply to the studies only. With 'all' on two CPUs or more, the design "
        "checks and the figures run in forked processes beside the studies (the same files; --workers 1 or --backend "
        "ray: one process). "
        "Exit status 1 if a claim or check fails.",
    )
    r.add_argument(
        "study",
        choices=(*STUDIES, "all", "checks"),
        help="which study; 'all' runs both and the design checks, 'checks' the design checks only",
    )
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_common(r)


def run_command(args) -> int:
    # With 'all' and no --workers 1: after the first study (its kernels compiled and inherited), a fork runs the
    # design checks and one fork per study draws its figures, on the second core while this process goes on.
    # Not beside a Ray driver (its threads and connections are not for forking).
    on = args.study == "all" and args.workers != 1 and args.backend != "ray"
    beside = {"on": on, "checks": None, "figures": []}
    try:
        return _run(args, beside)
    finally:
        for b in [beside["checks"]] + [f[2] for f in beside["figures"]]:
            if b is not None:
                b.close()


def _run(args, beside) -> int:
    """The studies, then the checks, with the forks of ``beside`` (:func:`run_command`)."""
    from pf_gym.bench.paper import claims as paper_claims
    from pf_gym.bench.paper import files as paper_files
    from pf_gym.bench.paper.checks import CHECK_IDS, design_checks
    from pf_gym.bench.paper.sections import columns_of, study_of
    from pf_gym.bench.run.backends.beside import Beside, NotDone
    from pf_gym.bench.run.files import atomic_write_text, write_json
    from pf_gym.bench.run.results import metrics_table, save_run
    from pf_gym.bench.run.scenario import load_scenario
    from pf_gym.bench.run.signals import deferred

    out = out_dir(args)
    studies = {"all": STUDIES, "checks": ()}.get(args.study, (args.study,))
    all_claims, stopped = [], False
    for name in studies:
        sc = overrides(load_scenario(name), args)
        if stopped:  # not started: its claims are not evaluated
            all_claims += paper_claims.not_evaluated(study_of(sc))
            continue
        try:
            folder = out / name if args.study == "all" else out
            res = run(sc, args, desc=name, save_to=folder)
            stopped = res.interrupted
            cl = paper_claims.not_evaluated(study_of(sc)) if res.interrupted else paper_claims.check(res)
            all_claims += cl
            draw_beside = beside["on"] and not args.no_figures
            save_run(
                res,
                folder,
                figures=False,
                writers=paper_files.paper_writers(cl, not args.no_figures and not draw_beside),
                argv=sys.argv,
                extra={"claims": cl},
                json_rows=True if args.json_rows else None,
            )
            if draw_beside:  # the figures in a fork while the next study runs: the same files, off the critical path
                job = functools.partial(paper_files.study_figures, res, folder)
                beside["figures"].append((res, folder, Beside.start([("figures", job)])))
            if beside["on"] and beside["checks"] is None and not stopped:
                beside["checks"] = Beside.start([(cid, functools.partial(design_checks, only=[cid])) for cid in CHECK_IDS])
            labels = {v.name: v.display for v in sc.variants}
            say(args, f"\n## {name}  ({len(res.rows)} episodes, {res.wall_time:.1f} s)\n")
            say(args, metrics_table(res.rows, columns_of(sc), labels))
        except KeyboardInterrupt:  # a stop signal held while the files were written: they are complete
            stopped = True
    if args.study in ("all", "checks"):
        t0, checks = time.perf_counter(), []
        for cid in CHECK_IDS:
            try:
                if stopped:
                    checks += paper_claims.not_evaluated("design", [cid])
                    continue
                try:
                    checks += beside["checks"].result(cid) if beside["checks"] is not None else design_checks(only=[cid])
                except NotDone:  # it raised beside, or that process died: run it here (its error is raised here)
                    checks += design_checks(only=[cid])
            except KeyboardInterrupt:
                stopped = True
                checks += paper_claims.not_evaluated("design", [cid])
        all_claims += checks
        if not stopped or any(not c.get("interrupted") for c in checks):
            where = (
                f"{sum(c.get('seconds') or 0.0 for c in checks):.1f} s beside the studies"
                if beside["checks"]
                else (f"{time.perf_counter() - t0:.1f} s")
            )
            say(args, f"\n## Design checks  ({len(checks)} checks, {where})")
        with deferred():
            _collect_figures(beside["figures"])
            atomic_write_text(out / "claims.md", "# Claims check\n\n" + paper_claims.claims_markdown(all_claims) + "\n")
            write_json(out / "claims.json", paper_claims.ordered(all_claims))
    say(args, "\n## Claims (what each row tests; the evidence of every row is in claims.md)\n")
    say(args, paper_claims.claims_table(all_claims))
    rows = paper_claims.ordered(all_claims)
    failed = [c["id"] for c in rows if c["passed"] is False]
    skipped = [c["id"] for c in rows if c.get("interrupted")]
    na = [c["id"] for c in rows if c["passed"] is None and not c.get("interrupted")]
    n_ok = len(all_claims) - len(failed) - len(na) - len(skipped)
    say(
        args,
        f"\n{n_ok}/{len(all_claims)} checks pass"
        + (f"; not judged (metric not available): {na}" if na else "")
        + (f"; {paper_claims.NOT_EVALUATED}: {skipped}" if skipped else "")
        + (f"; FAILED: {failed}" if failed else ""),
    )
    say(args, f"results in {out}")
    if stopped:
        return interrupted(out, "the finished episodes and checks are saved")
    return 1 if failed else 0


def _collect_figures(figures) -> None:
    """Wait for each study's figures drawn beside; one that failed there (or whose process died) is drawn here,
    where a failure costs a warning as a writer's does (:func:`pf_gym.bench.run.results.run_writers`)."""
    from pf_gym.bench.paper.files import study_figures
    from pf_gym.bench.run.backends.beside import NotDone
    from pf_gym.bench.run.results import run_writers

    for res, folder, proc in figures:
        try:
            if proc is None:
                raise NotDone("no process beside")
            proc.result("figures")
        except NotDone:
            run_writers((study_figures,), res, folder)
