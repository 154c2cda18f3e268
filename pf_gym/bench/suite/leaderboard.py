"""The suite's leaderboard: per task and controller the score, the arrival ratio to the time-optimal bound,
the integrated contour error, the failures and the saturation; ranks per task and overall.

:func:`leaderboard` builds the data of ``leaderboard.json``::

    {"tasks": {TASK: {"time_optimal_bound": seconds | null,
                      "results": {NAME: {"score": {"mean", "ci95_low", "ci95_high", "n"},
                                         "completion_time": [per episode, null if not arrived],
                                         "saturation_fraction": [per episode],
                                         "arrival_ratio": [...], "int_contour_error": [...], ...}}}},
     "overall": {NAME: {"mean_rank", "ranks": {TASK: rank}}}, "checks": {...}, "settings": {TASK: the task settings}, ...}

Per task the controllers are ranked by mean score (lower is better; ties share
the mean of their places); a controller with episodes that raised ranks after
every controller without (its score is over the other episodes), one without a
score last. The overall rank is the mean rank over the tasks it ran.
The score is the harness's composite score (:mod:`pf_gym.model.score`), its
interval mean ± t₀.₉₇₅ s/√n over the episodes (:func:`pf_gym.stats.summarize`;
none for a single episode). :func:`leaderboard_markdown` renders it.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from pf_gym.bench.run.plotting import COLORS, figure, save
from pf_gym.bench.suite import record
from pf_gym.bench.suite.bounds import arrival_ratio
from pf_gym.stats import PM_NOTE, format_summary, summarize

#: per-episode lists of a controller's results, and the row field each comes from
EPISODE_FIELDS = {
    "completion_time": "completion_time",
    "saturation_fraction": "clip_fraction",
    "int_contour_error": "int_contour_error",
    "max_contour_error": "max_contour_error",
    "duration": "duration",
    "seeds": "seed",
    "starts": "start",
    "episode_failed": "failed",
    "episode_arrived": "arrived",
    "episode_status": "status",
    "int_force": "int_force",
    "int_torque": "int_torque",
}


def _stats(values, keys=("mean", "ci95_low", "ci95_high", "n")) -> dict:
    s = summarize(values)
    return {k: s[k] for k in keys}


def controller_result(rows: list, bounds: list) -> dict:
    """The results of one controller on one task from its rows (and each row's bound)."""
    ok = [r for r in rows if r.get("status") != "error"]
    ratios = [arrival_ratio(r, b) for r, b in zip(rows, bounds)]
    fails = [r for r in rows if r.get("failed") and r.get("status") != "error"]
    sat = [r.get("clip_fraction") for r in ok]
    out = {
        "score": _stats([r.get("score") for r in ok], ("mean", "ci95_low", "ci95_high")),
        **{k: [r.get(f) for r in rows] for k, f in EPISODE_FIELDS.items()},
        "arrival_ratio": ratios,
        "episode_bound": bounds,
        "episodes": len(rows),
        "arrived": sum(bool(r.get("arrived")) for r in rows),
        "failures": len(fails),
        "failure_reasons": dict(Counter(r.get("failure") or r.get("status") for r in fails)),
        "errors": len(rows) - len(ok),
        "summary": {
            "arrival_ratio": _stats(ratios),
            "int_contour_error": _stats([r.get("int_contour_error") for r in ok]),
            "saturation_fraction": {"mean": _mean(sat), "max": max((v for v in sat if v is not None), default=None)},
            "saturated_episodes": sum(1 for v in sat if v),
        },
    }
    return out


def _mean(values):
    v = [x for x in values if x is not None]
    return sum(v) / len(v) if v else None


def ranks(means: dict, errors: dict | None = None) -> dict:
    """Ranks 1..n by ascending mean (ties: the mean of their places); a controller with episodes that raised
    (``errors[name] > 0``) after every one without, and ``None`` means last."""
    errors = errors or {}

    def key(kv):
        return (bool(errors.get(kv[0])), kv[1] is None, kv[1] if kv[1] is not None else 0.0)

    items = sorted(means.items(), key=key)
    out, i = {}, 0
    while i < len(items):
        j = i
        while j + 1 < len(items) and key(items[j + 1]) == key(items[i]):
            j += 1
        for k in range(i, j + 1):
            out[items[k][0]] = (i + j) / 2 + 1
        i = j + 1
    return out


def leaderboard(entries: list, *, meta: dict | None = None) -> dict:
    """The leaderboard of ``entries``: per task ``{"task", "bound" (TaskBound record), "rows", "bounds", "check",
    "variants": [names in order], "labels", "controllers": {name: provenance}, "modified": {...}}``."""
    tasks, overall, checks, settings = {}, {}, {}, {}
    names: list = []
    for e in entries:
        by = {}
        for r, b in zip(e["rows"], e["bounds"]):
            by.setdefault(r["variant"], ([], []))
            by[r["variant"]][0].append(r)
            by[r["variant"]][1].append(b)
        results = {}
        for v in e["variants"]:
            rows, bnds = by.get(v, ([], []))
            res = {"label": e["labels"].get(v, v), **controller_result(rows, bnds)}
            prov = e.get("controllers", {}).get(v) or {}
            res["controller"] = {k: prov[k] for k in ("spec", "params", "tuned_from") if k in prov}
            if e.get("envs", {}).get(v):
                res["controller"]["env"] = e["envs"][v]
            res["settings"] = settings_text(res["controller"], e.get("task_settings"))
            results[v] = res
            if v not in names:
                names.append(v)
        rk = ranks({v: results[v]["score"]["mean"] for v in results}, {v: results[v]["errors"] for v in results})
        for v in results:
            results[v]["rank"] = rk[v]
            overall.setdefault(v, {})[e["task"]] = rk[v]
        tasks[e["task"]] = {"time_optimal_bound": e["bound"]["time_optimal_bound"], "results": results}
        if e.get("task_settings"):
            settings[e["task"]] = dict(e["task_settings"])
        checks[e["task"]] = {
            "bound": e["bound"],
            "arrival_vs_bound": e["check"],
            **({"modified": e["modified"]} if e.get("modified") else {}),
        }
    over = {v: {"mean_rank": sum(r.values()) / len(r), "ranks": r} for v, r in overall.items()}
    order = sorted(over, key=lambda v: (over[v]["mean_rank"], names.index(v)))
    meta = dict(meta or {})
    return {
        "tasks": tasks,
        "overall": {v: over[v] for v in order},
        "checks": checks,
        **({"settings": settings} if settings else {}),
        "record": record.statistics(tasks, split=meta.get("split", "test")) if tasks else {},
        **meta,
    }


#: the built-ins that run at the task's pace (``pace``) when given no ``profile`` (:func:`baselines.profiles.task_pace`)
PACE_READERS = ("pose-following", "pose-following-local", "decoupled-pd")


def settings_text(controller: dict, task: dict | None = None) -> str:
    """The settings a row ran with, in one cell: the spec, its parameters and env overrides, tuned or not; for a
    built-in that reads the task's pace and was given no profile, ``profile=PACE (task pace)``."""
    parts = [str(controller.get("spec", "?"))]
    params = dict(controller.get("params") or {})
    env = {k: v for k, v in (controller.get("env") or {}).items() if not str(k).startswith("_")}
    pace = (task or {}).get("pace")
    if controller.get("spec") in PACE_READERS and params.get("profile") is None and "timing_law" not in env:
        params["profile"] = f"{_short(pace) if pace is not None else 'fast'} (task pace)"
    if params:
        parts.append(", ".join(f"{k}={_short(v)}" for k, v in sorted(params.items())))
    if env:
        parts.append("env " + ", ".join(f"{k}={_short(v)}" for k, v in sorted(env.items())))
    if controller.get("tuned_from"):
        parts.append("tuned")
    return "; ".join(parts)


def _short(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


# --------------------------------------------------------------------------- Markdown
def _f(x, nd=2) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def _score(s: dict) -> str:
    return format_summary(s, "{:.2f}")


def _ratio(res: dict) -> str:
    s = res["summary"]["arrival_ratio"]
    if s["mean"] is None:
        return "–"
    lo = min(r for r in res["arrival_ratio"] if r is not None)
    return f"{s['mean']:.2f} (min {lo:.2f})"


def _failures(res: dict) -> str:
    n = res["episodes"]
    text = f"{res['failures']}/{n}"
    if res["failure_reasons"]:
        text += " (" + ", ".join(f"{k}: {v}" for k, v in sorted(res["failure_reasons"].items())) + ")"
    if res["errors"]:
        text += f"; {res['errors']} raised"
    return text


def _sat(res: dict) -> str:
    s = res["summary"]
    if s["saturation_fraction"]["mean"] is None:
        return "–"
    return f"{s['saturation_fraction']['mean']:.3f} ({s['saturated_episodes']}/{res['episodes'] - res['errors']})"


def task_table(board: dict) -> str:
    """One table, a row per task and controller (the README's leaderboard)."""
    lines = [
        "| task | controller | score (mean ± 95 % CI) | arrival / bound (mean, min) | ∫contour dt [m·s] | failures | "
        "saturation (mean, episodes) | rank | settings |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for task, t in board["tasks"].items():
        bound = t["time_optimal_bound"]
        tname = f"`{task}` ({_f(bound)} s)" if bound is not None else f"`{task}` (no bound)"
        if board.get("settings", {}).get(task):
            tname += f"<br>{task_settings_text(board['settings'][task])}"
        for res in sorted(t["results"].values(), key=lambda r: r["rank"]):
            ice = res["summary"]["int_contour_error"]["mean"]
            lines.append(
                f"| {tname} | {res['label']} | {_score(res['score'])} | {_ratio(res)} | {_f(ice, 3)} | "
                f"{_failures(res)} | {_sat(res)} | {_f(res['rank'], 1)} | {res.get('settings', '–')} |"
            )
            tname = ""
    return "\n".join(lines)


def task_settings_text(settings: dict) -> str:
    """A task's settings in one cell: the pace, the boxes and norm limits, gravity, the delay (what every row meets)."""
    s = settings
    parts = [f"pace {_short(s['pace'])}" if s.get("pace") is not None else "pace unset"]
    parts.append(f"±{_short(s['force_limit'])} N / ±{_short(s['torque_limit'])} N·m")
    for key, unit, sym in (("force_norm_limit", "N", "‖f‖"), ("torque_norm_limit", "N·m", "‖τ‖")):
        if s.get(key) is not None:
            parts.append(f"{sym} ≤ {_short(s[key])} {unit}")
    if s.get("gravity") is not None:
        parts.append(f"g {_short(s['gravity'])}")
    if s.get("action_delay"):
        parts.append(f"delay {s['action_delay']}")
    return ", ".join(parts)


def overall_table(board: dict) -> str:
    tasks = list(board["tasks"])
    lines = ["| place | controller | mean rank | " + " | ".join(tasks) + " |", "|---|---|---|" + "---|" * len(tasks)]
    for i, (v, o) in enumerate(board["overall"].items(), 1):
        cells = [_f(o["ranks"].get(t), 1) for t in tasks]
        lines.append(f"| {i} | {v} | {o['mean_rank']:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def checks_markdown(board: dict) -> str:
    out = []
    for task, c in board["checks"].items():
        b, a = c["bound"], c["arrival_vs_bound"]
        bound = f"{b['time_optimal_bound']:.2f} s" if b["time_optimal_bound"] is not None else f"none ({b.get('reason', '')})"
        used = "; ".join(b["constraints"]) or "–"
        status = (
            "passed" if a["passed"] else f"FAILED: {len(a['violations'])} arrival(s) more than {a['margin']:.0%} under the bound"
        )
        low = f", lowest ratio {a['min_ratio']:.3f}" if a["min_ratio"] is not None else ""
        line = f"- `{task}`: bound {bound} ({used}; {'; '.join(b['notes'])}); {a['checked']} arrivals checked{low}: {status}"
        if c.get("modified"):
            line += f" (task modified: {c['modified']})"
        out.append(line)
        for viol in a["violations"][:5]:
            out.append(f"  - {viol['variant']} start {viol['start']} seed {viol['seed']}: ratio {viol['ratio']:.3f}")
    return "\n".join(out)


def leaderboard_markdown(board: dict) -> str:
    """``leaderboard.md``: the overall ranking, the per-task table, the bound checks and what was run."""
    p = board.get("provenance", {})
    head = [
        "# Leaderboard",
        "",
        f"pf_gym {p.get('pf_gym_version', '?')}, commit {p.get('git_commit') or 'unknown'}; "
        f"{board.get('split', 'test')} seeds; command: `{' '.join(p.get('argv', [])) or '(Python)'}`.",
        "Score = completion time + 10·∫d⊥dt + 100·failed (s; lower is better; a failed episode counts its time "
        "limit); arrival / bound = arrival time over the time-optimal traversal from the episode's start; "
        "saturation = fraction of control periods with a clipped action. Per-episode rows: `TASK/results.json` "
        f"(`pf-gym rerun TASK/results.json`). {PM_NOTE}.",
        "",
    ]
    run = board.get("run", {})
    if run.get("interrupted") or run.get("tasks_run", []) != run.get("tasks_planned", run.get("tasks_run", [])):
        head += [
            f"**Incomplete**{' (interrupted)' if run.get('interrupted') else ''}: tasks run {run.get('tasks_run')} of "
            f"{run.get('tasks_planned')} (the last one may hold only the episodes that finished).",
            "",
        ]
    head += [
        record.record_markdown(board),
        "## Overall (mean rank over the tasks, composite score)",
        "",
        overall_table(board),
        "",
        "## Per task",
        "",
        task_table(board),
        "",
        "## Time-optimal bounds and the arrival check",
        "",
        checks_markdown(board),
        "",
    ]
    return "\n".join(head)


# ----------------------------------------------------------------------------------------------------
# Figures of the suite, drawn from the leaderboard data (:mod:`pf_gym.bench.suite.leaderboard`).
#
# * ``pareto-TASK.png`` -- per task, arrival time against integrated contour error,
#   one marker per episode and one colour per controller (failed episodes as ×
#   at the time they ended), the time-optimal bound as a dashed line, each
#   controller's mean over its arrived episodes as a large marker;
# * ``ranks.png`` -- the rank of every controller on every task and its mean rank
#   (the heat map of the leaderboard; lower is better).


def pareto(board: dict, task: str, path: Path) -> Path:
    t = board["tasks"][task]
    fig = figure(6.4, 4.4)
    ax = fig.add_subplot(111)
    for k, res in enumerate(t["results"].values()):
        c = COLORS[k % len(COLORS)]
        arr = [(ct, ic) for ct, ic in zip(res["completion_time"], res["int_contour_error"]) if ct is not None and ic is not None]
        fail = [
            (d, ic)
            for ct, ic, d in zip(res["completion_time"], res["int_contour_error"], res["duration"])
            if ct is None and ic is not None and d is not None
        ]
        if arr:
            a = np.array(arr)
            ax.scatter(a[:, 0], a[:, 1], s=14, color=c, alpha=0.6, label=f"{res['label']} ({len(arr)} arrived)")
            ax.scatter([a[:, 0].mean()], [a[:, 1].mean()], s=120, color=c, edgecolors="black", zorder=3)
        if fail:
            f = np.array(fail)
            ax.scatter(f[:, 0], f[:, 1], s=22, color=c, marker="x", label=f"{res['label']}: {len(fail)} failed (at their end)")
    bound = t["time_optimal_bound"]
    if bound is not None:
        ax.axvline(bound, color="black", linestyle="--", linewidth=1.0, label=f"time-optimal bound {bound:.2f} s")
    ax.set_xlabel("arrival time [s]")
    ax.set_ylabel("∫ contour error dt [m·s]")
    ax.set_title(f"{task}: time against deviation (one marker per episode; large: mean of arrived)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return save(fig, path)


def rank_heatmap(board: dict, path: Path) -> Path:
    tasks = list(board["tasks"])
    names = list(board["overall"])
    m = np.full((len(names), len(tasks) + 1), np.nan)
    for i, v in enumerate(names):
        for j, task in enumerate(tasks):
            r = board["tasks"][task]["results"].get(v)
            m[i, j] = np.nan if r is None else r["rank"]
        m[i, -1] = board["overall"][v]["mean_rank"]
    fig = figure(1.2 + 1.1 * (len(tasks) + 1), 1.0 + 0.45 * len(names))
    ax = fig.add_subplot(111)
    im = ax.imshow(m, cmap="RdYlGn_r", vmin=1, vmax=max(2, len(names)), aspect="auto")
    for i, v in enumerate(names):
        for j in range(len(tasks) + 1):
            if np.isfinite(m[i, j]):
                score = None if j == len(tasks) else board["tasks"][tasks[j]]["results"][v]["score"]["mean"]
                text = (
                    f"{m[i, j]:.1f}" if j == len(tasks) else f"{m[i, j]:g}\n{score:.1f}" if score is not None else f"{m[i, j]:g}"
                )
                ax.text(j, i, text, ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(tasks) + 1), [*tasks, "mean rank"], rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(names)), names, fontsize=8)
    ax.set_title("rank per task (cell: rank, mean score; lower is better)", fontsize=9)
    fig.colorbar(im, ax=ax, shrink=0.8, label="rank")
    return save(fig, path)


def make_figures(board: dict, out_dir) -> list[Path]:
    """Every suite figure into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [pareto(board, task, out / f"pareto-{task}.png") for task in board["tasks"]]
    if board["overall"]:
        paths.append(rank_heatmap(board, out / "ranks.png"))
    paths += record.record_figures(board, out)
    return paths
