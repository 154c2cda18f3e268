"""The side-by-side table of the MPC controllers and the reactive laws, with a progress sweep drawn as a Pareto figure.

    PYTHONPATH=$PWD python experiments/mpc_table.py --out runs/mpc-table [--seeds 32] [--sweep-seeds 32] [--workers 2]
        [--scales 0.8,1,1.2] [--tasks saturated-track,gusty-figure8] [--reuse SUITE_OUT]

Rows: pose-following (the paper's law), pose-following-local, mpcc, dq-mpcc,
pose-tracking and decoupled-pd, on ``saturated-track`` and ``gusty-figure8``,
every controller on the same test seeds (common random numbers), at the
defaults (no tuning). Each run is an ordinary ``pf-gym suite`` run: per scale,
the task files are the shipped ones with their ``[[variants]]`` replaced by
these six (written to ``OUT/tasks/x<scale>/TASK.toml``, so
``pf-gym suite --tasks OUT/tasks/x1/saturated-track.toml`` runs a row again and
``pf-gym rerun OUT/x1/TASK`` compares it bit for bit).

Progress sweep: each controller's own progress target scaled by ``s`` in
``--scales``: the profile θ_vd of pose-following, pose-following-local and
decoupled-pd (× s), pose-tracking's period T (÷ s), and ``v_ref`` of the MPC
controllers (× s). ``s = 1`` is each task's own setting (the table);
the others run on ``--sweep-seeds`` seeds.

``--reuse SUITE_OUT`` takes the ``s = 1`` rows of the controllers a previous
``pf-gym suite`` run already has (same task, same seeds, same variant
definition, checked) from ``SUITE_OUT/TASK/results.json`` instead of running
them again; the others are run.

Writes ``OUT/table.md`` (the table, the sweep, and each row's provenance: the
``results.json`` it came from, its sha256 and the variant definition),
``OUT/table.json`` (the same numbers) and ``OUT/pareto.png`` (contour RMSE
against arrival time, 95 % intervals over the seeds, one line per controller
through its three progress targets).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROWS = ("pose-following", "pose-following-local", "mpcc", "dq-mpcc", "pose-tracking", "decoupled-pd")
TASKS = ("saturated-track", "gusty-figure8")
#: the MPC controllers' default v_ref (baselines.mpcc.mpcc.MPCC)
V_REF = 2.5
PROFILE_OF = ("pose-following", "pose-following-local", "decoupled-pd")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def theta_vd(profile) -> float:
    """The constant θ_vd of a task's profile (a number or a named constant profile such as ``"fast"``)."""
    from baselines.profiles import make_profile

    p = make_profile(profile)
    if not hasattr(p, "v"):
        raise ValueError(f"the profile {profile!r} is not a constant θ_vd; the sweep scales a constant one")
    return float(p.v)


def variants(task, scale: float) -> list[dict]:
    """The six variant tables of ``task`` at progress scale ``scale`` (module docstring); ``scale = 1``: the task's own."""
    by = {v.name: v for v in task.scenario.variants}
    pf, pt = by["pose-following"], by["pose-tracking"]
    one = math.isclose(scale, 1.0)
    out = []
    for name in ROWS:
        if name in PROFILE_OF:
            base = by.get(name, pf)
            prof = base.params["profile"]
            params = dict(base.params) if one else {**base.params, "profile": round(theta_vd(prof) * scale, 6)}
            shown = prof if one and isinstance(prof, str) else f"θ_vd = {params['profile']:g}"
            out.append(dict(name=name, label=f"{name} ({shown})", controller=name, params=params, env=dict(base.env)))
        elif name == "pose-tracking":
            T = float(pt.env["timing_law"]) / scale
            env = dict(pt.env) if one else {**pt.env, "timing_law": round(T, 6)}
            out.append(dict(name=name, label=f"pose-tracking (T = {T:.4g} s)", controller=name, params=dict(pt.params), env=env))
        else:
            params = {} if one else {"v_ref": round(V_REF * scale, 6)}
            out.append(dict(name=name, label=f"{name} (v_ref = {V_REF * scale:g} m/s)", controller=name, params=params, env={}))
    return out


def task_file(task, table: list[dict], path: Path) -> Path:
    """The shipped task file of ``task`` with its ``[[variants]]`` replaced by ``table``."""
    from importlib import resources

    src = Path(task.source)
    if not src.exists():  # a built-in task: its source is the file's name in the package
        src = Path(str(resources.files("pf_gym.bench.suite") / "tasks" / src.name))
    text = src.read_text(encoding="utf-8")
    head = text[: text.index("[[variants]]")].rstrip() + "\n"
    parts = [head]
    for d in table:
        parts.append("\n[[variants]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in d.items() if v != {} or k == "name"))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(parts), encoding="utf-8")
    return path


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _same(a: dict, b) -> bool:
    return a["controller"] == b.controller and dict(a["params"]) == dict(b.params) and dict(a["env"]) == dict(b.env)


def reusable(reuse: Path, task_name: str, table: list[dict], seeds: list) -> dict:
    """``{variant: (rows, bounds, results.json)}`` of ``reuse``'s run of ``task_name`` whose definition and seeds are ours."""
    from pf_gym.bench.run.scenario import from_dict

    res_file = reuse / task_name / "results.json"
    board = reuse / "leaderboard.json"
    if not res_file.exists() or not board.exists():
        return {}
    doc = json.loads(res_file.read_text(encoding="utf-8"))
    lbt = json.loads(board.read_text(encoding="utf-8"))["tasks"].get(task_name, {})
    lb, tb = lbt.get("results", {}), lbt.get("time_optimal_bound")
    sc = from_dict(doc["scenario"]) if "scenario" in doc else None
    got = {}
    for d in table:
        v = next((x for x in sc.variants if x.name == d["name"]), None) if sc is not None else None
        if v is None or not _same(d, v) or d["name"] not in lb:
            continue
        rows = [r for r in doc["rows"] if r["variant"] == d["name"]]
        if [r["seed"] for r in rows] != seeds or any(r.get("status") == "error" for r in rows):
            continue
        got[d["name"]] = (rows, lb[d["name"]]["episode_bound"], res_file, tb)
    return got


def run_scale(tasks: list, scale: float, seeds: int, out: Path, workers: int, reuse: Path | None, log) -> dict:
    """``{task: {variant: {"rows", "bounds", "source", "definition"}}}`` of one progress scale."""
    from pf_gym.bench.suite.catalog import load_task
    from pf_gym.bench.suite.compare import run_suite

    tag = f"x{scale:g}"
    got: dict = {}
    files = []
    for t in tasks:
        table = variants(t, scale)
        test = list(range(t.test.first, t.test.first + seeds))
        old = reusable(reuse, t.name, table, test) if reuse is not None and math.isclose(scale, 1.0) else {}
        got[t.name] = {
            n: {
                "rows": r,
                "bounds": b,
                "source": str(f),
                "sha256": _sha(f),
                "definition": next(d for d in table if d["name"] == n),
                "bound": tb,
            }
            for n, (r, b, f, tb) in old.items()
        }
        todo = [d for d in table if d["name"] not in old]
        if old:
            log(f"{t.name} {tag}: reusing {sorted(old)} from {reuse}")
        if todo:
            files.append((t.name, task_file(t, todo, out / "tasks" / tag / f"{t.name}.toml"), todo))
    if files:
        run_out = out / tag
        t0 = time.perf_counter()
        res = run_suite(
            [str(f) for _, f, _ in files], None, seeds=seeds, out=run_out, figures=False, workers=workers, progress=False
        )
        log(f"{tag}: {sum(len(tr.run.rows) for tr in res.tasks)} episodes in {time.perf_counter() - t0:.0f} s")
        for (name, f, todo), tr in zip(files, res.tasks):
            loaded = load_task(f)
            assert loaded.name == name
            res_file = run_out / name / "results.json"
            for d in todo:
                idx = [i for i, r in enumerate(tr.run.rows) if r["variant"] == d["name"]]
                got[name][d["name"]] = {
                    "rows": [tr.run.rows[i] for i in idx],
                    "bounds": [tr.bounds[i] for i in idx],
                    "source": str(res_file),
                    "sha256": _sha(res_file),
                    "definition": d,
                    "bound": tr.bound.time,
                }
    return got


# --------------------------------------------------------------------------------------------- statistics
def _summary(values) -> dict:
    from pf_gym.stats.summary import summarize

    s = summarize([v for v in values if v is not None])
    half = None if s["ci95_high"] is None else s["ci95_high"] - s["mean"]
    return {"mean": s["mean"], "half": half, "n": s["n"]}


def row_stats(entry: dict) -> dict:
    rows, bounds = entry["rows"], entry["bounds"]
    ct = [r.get("completion_time") for r in rows]
    ratio = [c / b if c is not None and b else None for c, b in zip(ct, bounds)]
    u = [
        (r["int_force"] + r["int_torque"]) if r.get("int_force") is not None and r.get("int_torque") is not None else None
        for r in rows
    ]
    fin = [x for x in ratio if x is not None]

    def col(k):
        return [r.get(k) for r in rows if r.get(k) is not None]

    p50, p99 = col("solve_time_ms_p50"), col("solve_time_ms_p99")
    return {
        "episodes": len(rows),
        "arrived": sum(1 for r in rows if r.get("arrived")),
        "failed": sum(1 for r in rows if r.get("failed")),
        "arrival_time": _summary(ct),
        "ratio": _summary(ratio),
        "ratio_min": min(fin) if fin else None,
        "ratio_max": max(fin) if fin else None,
        "contour_rmse": _summary([r.get("rms_contour_error") for r in rows]),
        "lag_rmse": _summary([r.get("rms_lag_error") for r in rows]),
        "int_u": _summary(u),
        "int_force": _summary([r.get("int_force") for r in rows]),
        "int_torque": _summary([r.get("int_torque") for r in rows]),
        "clip_fraction": _summary([r.get("clip_fraction") for r in rows]),
        "solve_p50": float(np.median(p50)) if p50 else None,
        "solve_p99": float(np.median(p99)) if p99 else None,
        "solve_p99_max": float(np.max(p99)) if p99 else None,
        "solver_failures": int(sum(col("solver_failures"))) if col("solver_failures") else None,
        "tube_slack_max": max(col("tube_slack_max")) if col("tube_slack_max") else None,
        "seeds": [r["seed"] for r in rows],
    }


def _pm(s: dict, fmt="{:.3f}") -> str:
    from pf_gym.stats.summary import format_pm

    return format_pm(s["mean"], s["half"], fmt)


def _cell(x, fmt="{:.2f}"):
    return "–" if x is None else fmt.format(x)


def table_markdown(stats: dict, scale: str) -> str:
    head = (
        "| task | controller | arrived | arrival time [s] | arrival / bound (min–max) | contour RMSE [m] | lag RMSE [m] "
        "| ∫‖f‖+‖τ‖ dt | clipped fraction | solve p50 / p99 [ms] | solver failures |\n" + "|---" * 11 + "|\n"
    )
    lines = []
    for task, by in stats.items():
        for name in ROWS:
            if name not in by.get(scale, {}):
                continue
            s = by[scale][name]
            solve = "–" if s["solve_p50"] is None else f"{s['solve_p50']:.2f} / {s['solve_p99']:.2f}"
            lines.append(
                f"| `{task}` | {s['label']} | {s['arrived']}/{s['episodes']} | {_pm(s['arrival_time'], '{:.2f}')} "
                f"| {_pm(s['ratio'], '{:.3f}')} ({_cell(s['ratio_min'], '{:.3f}')}–{_cell(s['ratio_max'], '{:.3f}')}) "
                f"| {_pm(s['contour_rmse'], '{:.4f}')} | {_pm(s['lag_rmse'], '{:.4f}')} | {_pm(s['int_u'], '{:.2f}')} "
                f"| {_pm(s['clip_fraction'], '{:.3f}')} | {solve} | {_cell(s['solver_failures'], '{}')} |"
            )
    return head + "\n".join(lines) + "\n"


def sweep_markdown(stats: dict) -> str:
    head = (
        "| task | controller | scale | target | arrived | arrival time [s] | contour RMSE [m] | clipped fraction |\n"
        + "|---" * 8
        + "|\n"
    )
    lines = []
    for task, by in stats.items():
        for name in ROWS:
            for scale in sorted(by, key=float):
                s = by[scale].get(name)
                if s is None:
                    continue
                lines.append(
                    f"| `{task}` | {name} | {scale} | {s['label'].split('(', 1)[-1].rstrip(')')} | {s['arrived']}/{s['episodes']} "
                    f"| {_pm(s['arrival_time'], '{:.2f}')} | {_pm(s['contour_rmse'], '{:.4f}')} | {_pm(s['clip_fraction'], '{:.3f}')} |"
                )
    return head + "\n".join(lines) + "\n"


def provenance_markdown(stats: dict) -> str:
    lines = ["| task | controller | scale | record | sha256 | definition |", "|---|---|---|---|---|---|"]
    for task, by in stats.items():
        for scale in sorted(by, key=float):
            for name in ROWS:
                s = by[scale].get(name)
                if s is None:
                    continue
                d = s["definition"]
                spec = {k: d[k] for k in ("controller", "params", "env") if d.get(k)}
                lines.append(
                    f"| `{task}` | {name} | {scale} | `{s['source']}` | `{s['sha256'][:16]}` | `{json.dumps(spec, ensure_ascii=False)}` |"
                )
    return "\n".join(lines) + "\n"


COLOURS = {
    "pose-following": "C0",
    "pose-following-local": "C1",
    "mpcc": "C3",
    "dq-mpcc": "C4",
    "pose-tracking": "C2",
    "decoupled-pd": "C7",
}


def pareto_figure(stats: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(stats), figsize=(6.0 * len(stats), 4.6), squeeze=False)
    for ax, (task, by) in zip(axes[0], stats.items()):
        for name in ROWS:
            pts = [(float(sc), by[sc][name]) for sc in sorted(by, key=float) if name in by[sc]]
            pts = [(sc, s) for sc, s in pts if s["arrival_time"]["mean"] is not None]
            if not pts:
                continue
            x = [s["arrival_time"]["mean"] for _, s in pts]
            y = [s["contour_rmse"]["mean"] for _, s in pts]
            xe = [s["arrival_time"]["half"] or 0.0 for _, s in pts]
            ye = [s["contour_rmse"]["half"] or 0.0 for _, s in pts]
            ax.errorbar(x, y, xerr=xe, yerr=ye, marker="o", ms=4, capsize=2, color=COLOURS[name], label=name, lw=1)
            for (sc, _), xi, yi in zip(pts, x, y):
                ax.annotate(f"×{sc:g}", (xi, yi), textcoords="offset points", xytext=(3, 3), fontsize=7, color=COLOURS[name])
        bound = next(iter(by.values()))
        b = next(iter(bound.values()))["bound"]
        if b:
            ax.axvline(b, ls="--", color="k", lw=0.8, label="time-optimal bound")
        ax.set_yscale("log")
        ax.set_xlabel("arrival time [s] (mean, 95 % CI over the seeds that arrived)")
        ax.set_ylabel("contour RMSE [m] (mean, 95 % CI)")
        ax.set_title(task)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def write(out: Path, stats: dict, bounds: dict, argv, wall: float, partial: bool) -> None:
    """``table.md``, ``table.json`` and ``pareto.png`` of the scales run so far (after each one)."""
    cmd = "python experiments/mpc_table.py " + " ".join(sys.argv[1:] if argv is None else argv)
    fig = pareto_figure(stats, out / "pareto.png")
    md = [
        "# MPC and the reactive laws side by side\n",
        ("**Partial: not every progress scale has run yet.**\n" if partial else "")
        + f"Command: `{cmd}`; wall time {wall / 60:.1f} min; load average at the end {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} CPUs; code {_git()}.\n",
        "Every controller at its defaults (no tuning); mean ± 95 % CI half-width over the seeds "
        "(arrival time and ratio over the episodes that arrived). Time-optimal bounds: "
        + ", ".join(f"`{k}` {v:.2f} s" for k, v in bounds.items())
        + ".\n",
        "## Table (progress scale 1: each task's own setting)\n",
        table_markdown(stats, "1"),
        "\n## Progress sweep\n",
        sweep_markdown(stats),
        f"\n![Pareto]({fig.name})\n",
        "\n## Provenance of each row\n",
        provenance_markdown(stats),
    ]
    (out / "table.md").write_text("\n".join(md), encoding="utf-8")
    clean = {t: {s: {n: {k: v for k, v in st.items()} for n, st in by.items()} for s, by in d.items()} for t, d in stats.items()}
    (out / "table.json").write_text(json.dumps({"command": cmd, "wall_time_s": wall, "tasks": clean}, indent=1, default=str))


def _git() -> str:
    try:
        here = Path(__file__).resolve().parent.parent
        rev = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain"], capture_output=True, text=True).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output folder (new or empty)")
    ap.add_argument("--tasks", default=",".join(TASKS), help=f"comma-separated tasks (default {','.join(TASKS)})")
    ap.add_argument("--seeds", type=int, default=32, help="test seeds of the table (scale 1; default 32)")
    ap.add_argument("--sweep-seeds", type=int, default=32, help="test seeds of the other progress scales (default 32)")
    ap.add_argument("--scales", default="0.8,1,1.2", help="progress scales (default 0.8,1,1.2; must contain 1)")
    ap.add_argument("--workers", type=int, default=1, help="worker processes of each suite run (default 1)")
    ap.add_argument("--reuse", default=None, help="a pf-gym suite output folder whose scale-1 rows to take where they match")
    args = ap.parse_args(argv)
    from pf_gym.bench.suite.catalog import load_task

    try:
        scales = [float(s) for s in args.scales.split(",")]
    except ValueError:
        ap.error(f"--scales must be comma-separated numbers, got {args.scales!r}")
    if not any(math.isclose(s, 1.0) for s in scales) or any(s <= 0 for s in scales):
        ap.error(f"--scales must be positive and contain 1, got {args.scales!r}")
    if args.seeds < 2 or args.sweep_seeds < 2:
        ap.error("--seeds and --sweep-seeds must be at least 2 (for an interval)")
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        ap.error(f"--out {out} exists and is not empty")
    out.mkdir(parents=True, exist_ok=True)
    tasks = [load_task(n) for n in args.tasks.split(",")]
    reuse = Path(args.reuse) if args.reuse else None
    log = lambda m: print(m, flush=True)  # noqa: E731
    log(f"load average {os.getloadavg()}, {os.cpu_count()} CPUs")
    t0 = time.perf_counter()
    stats: dict = {t.name: {} for t in tasks}
    bounds: dict = {}
    ordered = sorted(scales, key=lambda s: (not math.isclose(s, 1.0), s))
    for s in ordered:
        n = args.seeds if math.isclose(s, 1.0) else args.sweep_seeds
        got = run_scale(tasks, s, n, out, args.workers, reuse, log)
        for task, by in got.items():
            key = f"{s:g}"
            stats[task][key] = {}
            for name, e in by.items():
                st = row_stats(e)
                st |= {"label": e["definition"]["label"], "source": e["source"], "sha256": e["sha256"]}
                st |= {"definition": e["definition"], "bound": e["bound"]}
                bounds.setdefault(task, e["bound"])
                stats[task][key][name] = st
        write(out, stats, bounds, argv, time.perf_counter() - t0, partial=s != ordered[-1])
    log(f"wrote {out / 'table.md'}, {out / 'table.json'}, {out / 'pareto.png'} in {(time.perf_counter() - t0) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
