"""The published leaderboard (docs/leaderboard.md, section 3) in one command.

    python experiments/leaderboard_of_record.py --out runs/record [--trials 16] [--train-seeds 16] [--workers 2] [--mpc]

Steps (each a ``pf-gym`` command, printed before it runs, with its wall time and the load average after it):

1. ``tune``: every built-in tuned per task at equal budget on the task's training seeds (``OUT/tuned``);
2. ``suite --tuned``: the tuned built-ins on every task's test seeds (``OUT/tuned-board``: the table of record);
3. ``suite``: the built-ins at their defaults (the task's pace, ``kp = kv = 3``) on the same seeds
   (``OUT/defaults``: the second table);
4. ``suite --tuned --tasks T --controllers learned-theta:MODEL``: the learned θ-policy on each task it was trained
   for, beside the tuned built-ins (``OUT/learned-T``);
5. with ``--mpc``: ``suite --controllers mpcc,dq-mpcc`` at their defaults (``OUT/mpc``; hours on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

BUILTINS = "pose-following,pose-following-local,pose-tracking,decoupled-pd"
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
    ap.add_argument("--mpc", action="store_true", help="also run mpcc and dq-mpcc at their defaults (hours on 2 cores)")
    a = ap.parse_args(argv)
    out, w = a.out, ["--workers", str(a.workers), "--quiet"]
    tuned = f"{out}/tuned/tuned.json"
    total = _run(
        ["tune", "--task", "all", "--trials", str(a.trials), "--train-seeds", str(a.train_seeds), "--controllers", BUILTINS]
        + w
        + ["--out", f"{out}/tuned"]
    )
    total += _run(["suite", "--tuned", tuned, *w, "--out", f"{out}/tuned-board"])
    total += _run(["suite", "--controllers", BUILTINS, *w, "--out", f"{out}/defaults"])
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
    if a.mpc:
        total += _run(["suite", "--controllers", "mpcc,dq-mpcc", *w, "--out", f"{out}/mpc"])
    print(f"total {total:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
