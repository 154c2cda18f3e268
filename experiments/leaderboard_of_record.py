"""The published leaderboard (docs/leaderboard.md, section 3) in one command.

    python experiments/leaderboard_of_record.py --out runs/record [--trials 16] [--train-seeds 16] [--workers 2]
        [--mpc] [--builtins-tuned PATH]

Steps (each a ``pf-gym`` command, printed before it runs, with its wall time and the load average after it):

1. ``tune``: every built-in tuned per task at equal budget on the task's training seeds (``OUT/tuned``; with
   ``--builtins-tuned PATH``, that earlier file of the same budget is used instead);
2. with ``--mpc``: ``tune`` of ``mpcc`` and ``dq-mpcc`` per task at the same budget (``OUT/tuned-mpc``; about an
   hour on 2 cores), in a run of its own so that the reactive laws' file is kept;
3. ``suite --tuned``: the tuned controllers on every task's test seeds (``OUT/tuned-board``: the table of record);
   with ``--mpc`` both tuned files go on one board (``suite`` refuses files of unequal budgets);
4. ``suite``: the same controllers at their defaults (the task's pace, ``kp = kv = 3``, the MPC weights of
   docs/mpc.md) on the same seeds (``OUT/defaults``: the second table);
5. ``suite --tuned --tasks T --controllers learned-theta:MODEL``: the learned θ-policy on each task it was trained
   for, beside the tuned built-ins (``OUT/learned-T``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

BUILTINS = "pose-following,pose-following-local,pose-tracking,decoupled-pd"
MPC = "mpcc,dq-mpcc"
#: the tasks a shipped θ-policy was trained for, and its model
LEARNED = {
    "saturated-track": "pf_gym/data/theta_policy_saturated_track.zip",
    "paper-sine": "pf_gym/data/theta_policy.zip",
}


def _run(args: list) -> float:
    cmd = [sys.executable, "-m", "pf_gym", *args]
    print("$ pf-gym " + " ".join(args), flush=True)
    t0 = time.perf_counter()
    code = subprocess.call(cmd)
    wall = time.perf_counter() - t0
    load = os.getloadavg()
    print(f"  exit {code}, {wall:.0f} s wall, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}", flush=True)
    if code not in (0,):
        raise SystemExit(code)
    return wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="a new folder")
    ap.add_argument("--trials", type=int, default=16, help="trials per controller and task (the same for all)")
    ap.add_argument("--train-seeds", type=int, default=16, help="training seeds per trial")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mpc", action="store_true", help="also tune and run mpcc and dq-mpcc at the same budget (about an hour)")
    ap.add_argument("--builtins-tuned", default=None, help="an earlier OUT/tuned/tuned.json of the same budget: skip step 1")
    a = ap.parse_args(argv)
    out, w = a.out, ["--workers", str(a.workers), "--quiet"]
    budget = ["--task", "all", "--trials", str(a.trials), "--train-seeds", str(a.train_seeds)]
    total = 0.0
    tuned = a.builtins_tuned
    if tuned is None:
        tuned = f"{out}/tuned/tuned.json"
        total += _run(["tune", *budget, "--controllers", BUILTINS, *w, "--out", f"{out}/tuned"])
    files = ["--tuned", tuned]
    controllers = BUILTINS
    if a.mpc:
        total += _run(["tune", *budget, "--controllers", MPC, *w, "--out", f"{out}/tuned-mpc"])
        files += ["--tuned", f"{out}/tuned-mpc/tuned.json"]
        controllers += "," + MPC
    total += _run(["suite", *files, *w, "--out", f"{out}/tuned-board"])
    total += _run(["suite", "--controllers", controllers, *w, "--out", f"{out}/defaults"])
    for task, model in LEARNED.items():
        total += _run(
            [
                "suite",
                "--tasks",
                task,
                "--tuned",
                tuned,
                "--controllers",
                f"learned-theta=learned-theta:{model}",
                *w,
                "--out",
                f"{out}/learned-{task}",
            ]
        )
    print(f"total {total:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
