"""``pf-gym suite``: the named tasks for a list of controllers, a leaderboard, Pareto plots and a rank heat map."""

from __future__ import annotations

import sys

from pf_gym.cli.common import (
    UsageError,
    add_common,
    add_compare_options,
    backend_options,
    interrupted,
    out_dir,
    report_errors,
    say,
    seed_count,
)


def add_parser(sub) -> None:
    s = sub.add_parser(
        "suite",
        help="run the task suite and write a leaderboard",
        description="Run the test seeds of every task (pf_gym/bench/tasks/*.toml) for every controller with common "
        "random numbers; write leaderboard.md, leaderboard.json, a Pareto plot per task and a rank heat map into --out, "
        "and each task's results as a harness run in --out/TASK (pf-gym rerun --out/TASK). Exit status 1 if an episode "
        "raised (after everything is saved; --keep-going: 0), 2 on bad arguments, 130 on Ctrl-C, 143 on SIGTERM, 129 on SIGHUP (the finished tasks are saved).",
    )
    s.add_argument("--list", action="store_true", help="print the tasks, one a line, and exit")
    s.add_argument("--tasks", default=None, help="comma-separated task names or task files (default: all)")
    s.add_argument(
        "--controllers",
        default=None,
        help="comma-separated task variant names (pose-following, pose-tracking, decoupled-pd: as each task configures "
        "them), controller specs or NAME=SPEC (default: the tasks' variants)",
    )
    s.add_argument("--seeds", type=seed_count("--seeds"), default=None, help="seeds per start (default: the task's, 32)")
    s.add_argument("--split", choices=("test", "train"), default="test", help="which fixed seeds to run (default test)")
    s.add_argument(
        "--tuned",
        action="append",
        default=None,
        help="a tuned.json (pf-gym tune): run its controllers with its parameters; a file of pf-gym tune --task is read "
        "per task (checked: format, completeness, the task's seeds); repeat it to put controllers tuned in separate runs "
        "on one board (refused unless tuned at equal effort: trials, sampler, training seeds, effort weight); "
        "--param TASK:NAME.key=value applies on TASK only",
    )
    s.add_argument(
        "--allow-changed",
        action="store_true",
        help="with --tuned: run a controller file or model even if its sha256 differs from the one tuned.json recorded "
        "(loading it runs code; refused by default)",
    )
    s.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_compare_options(s)
    add_common(s)


def list_tasks() -> str:
    from pf_gym.bench.suite.catalog import task_summaries

    rows = task_summaries()
    w = max(len(n) for n, _ in rows)
    return "\n".join(f"{n:<{w}}  {summary}" for n, summary in rows)


def run_command(args) -> int:
    if args.list:
        print(list_tasks(), flush=True)
        return 0
    if args.seed is not None:
        raise UsageError("--seed: a task's seeds are fixed (its train and test seeds); use --split and --seeds")
    from pf_gym.bench.run.scenario import parse_params
    from pf_gym.bench.suite.compare import prepare, run_prepared
    from pf_gym.bench.suite.leaderboard import checks_markdown, overall_table, task_table

    try:
        params = parse_params(args.param)
        prepared = prepare(
            args.tasks,
            args.controllers,
            params=params,
            tuned=args.tuned,
            seeds=args.seeds,
            split=args.split,
            max_time=args.max_time,
            allow_changed=args.allow_changed,
        )
    except ValueError as e:
        raise UsageError(str(e)) from None
    out = out_dir(args)

    def done(tr):
        res = tr.run
        say(
            args,
            f"{tr.task.name}: {len(res.rows)} episodes in {res.wall_time:.1f} s" + (" (interrupted)" if res.interrupted else ""),
        )

    try:
        result = run_prepared(
            prepared,
            **backend_options(args),
            progress=not args.quiet,
            out=out,
            figures=not args.no_figures,
            argv=sys.argv,
            on_task=done,
        )
    except ValueError as e:  # e.g. --backend ray without Ray
        raise UsageError(str(e)) from None
    board = result.leaderboard
    say(args, f"\n## Leaderboard ({len(result.tasks)} tasks, {result.wall_time:.1f} s)\n")
    say(args, overall_table(board) + "\n")
    say(args, task_table(board) + "\n")
    say(args, "Time-optimal bounds and the arrival check:\n")
    say(args, checks_markdown(board))
    say(args, f"\nresults in {out}")
    if result.interrupted:
        return interrupted(out, "the finished tasks and episodes are saved")
    status = 0
    for tr in result.tasks:
        status = max(status, report_errors(tr.run, args, tr.out))
    return status
