"""Figures of the suite, drawn from the leaderboard data (:mod:`pf_gym.bench.leaderboard`).

* ``pareto-TASK.png`` -- per task, arrival time against integrated contour error,
  one marker per episode and one colour per controller (failed episodes as ×
  at the time they ended), the time-optimal bound as a dashed line, each
  controller's mean over its arrived episodes as a large marker;
* ``ranks.png`` -- the rank of every controller on every task and its mean rank
  (the heat map of the leaderboard; lower is better).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pf_gym.bench.figures import COLORS, _figure, _save


def pareto(board: dict, task: str, path: Path) -> Path:
    t = board["tasks"][task]
    fig = _figure(6.4, 4.4)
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
    return _save(fig, path)


def rank_heatmap(board: dict, path: Path) -> Path:
    tasks = list(board["tasks"])
    names = list(board["overall"])
    m = np.full((len(names), len(tasks) + 1), np.nan)
    for i, v in enumerate(names):
        for j, task in enumerate(tasks):
            r = board["tasks"][task]["results"].get(v)
            m[i, j] = np.nan if r is None else r["rank"]
        m[i, -1] = board["overall"][v]["mean_rank"]
    fig = _figure(1.2 + 1.1 * (len(tasks) + 1), 1.0 + 0.45 * len(names))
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
    return _save(fig, path)


def make_figures(board: dict, out_dir) -> list[Path]:
    """Every suite figure into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [pareto(board, task, out / f"pareto-{task}.png") for task in board["tasks"]]
    if board["overall"]:
        paths.append(rank_heatmap(board, out / "ranks.png"))
    return paths
