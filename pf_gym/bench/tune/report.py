"""The files of ``pf-gym tune``: ``tuned.json`` (format :data:`pf_gym.bench.tune.tuned.FORMAT`), ``summary.md``, ``history.png``.

``tuned.json`` holds only what the search determines (no times), so that a
re-run with the same arguments writes the same numbers; the wall time goes to
``summary.md``. Beyond the keys :mod:`pf_gym.bench.tune.tuned` documents, each
controller also records ``label``, ``env`` (its env overrides),
``best_trial``, ``default_params`` (what the factory runs without tuning),
``default_train_score`` and ``default_test_score``; ``test_score`` also holds
``std``, the per-episode ``values`` (in the order start × seed) and
``failed_episodes``. A controller with no completed trial is listed under
``"untuned"`` with its history, never under ``"controllers"``.
"""

from __future__ import annotations

from pathlib import Path

from pf_gym.bench.run import controllers as ctrl_specs
from pf_gym.bench.run import files as io
from pf_gym.bench.run import provenance as prov
from pf_gym.bench.run.plotting import COLORS, figure, save
from pf_gym.bench.tune.study import OBJECTIVE, SAMPLER, ControllerResult, TuneResult
from pf_gym.bench.tune.tuned import CHECKED_KINDS, FORMAT

#: what summary.md and pf-gym tune say of a scenario whose episodes a seed does not change
NOT_SEEDED = (
    "the seed changes nothing in these episodes (no random start or disturbance, no [tune] table): every training "
    "and test seed is the same episode, so the test score is not a held-out score"
)


def _source(spec) -> dict | None:
    """The recorded file of a controller file or model spec (kind, path, sha256), checked when the file is read back
    (:func:`pf_gym.bench.tune.tuned.check_source`); ``None`` for the other kinds."""
    if not isinstance(spec, str):
        return None
    try:
        d = ctrl_specs.describe(spec)
    except (ValueError, ImportError):
        return None
    return {"kind": d["kind"], **d["source"]} if d["kind"] in CHECKED_KINDS and d.get("source") else None


def _controller(res: ControllerResult) -> dict:
    t = res.target
    best = res.best or {}
    return {
        "label": t.label or t.name,
        "spec": t.spec,
        "source": _source(t.spec),
        "fixed_params": prov.plain(t.fixed),
        "env": prov.plain(t.env),
        "space": t.space,
        "best_params": best.get("params"),
        "params": prov.plain({**t.fixed, **best.get("params", {})}),
        "best_train_score": best.get("score"),
        "best_trial": best.get("number"),
        "test_score": res.test.record() if res.test is not None else None,
        "default_params": t.defaults,
        "default_train_score": res.default_train.record() if res.default_train is not None else None,
        "default_test_score": res.default_test.record() if res.default_test is not None else None,
        "failed_trials": sum(h["state"] == "FAIL" for h in res.history),
        "history": res.history,
    }


def document(result: TuneResult, argv=None) -> dict:
    """The ``tuned.json`` of a run (see :mod:`pf_gym.bench.tune.tuned` and the module docstring)."""
    plan = result.plan
    ctrls = {r.target.name: _controller(r) for r in result.results if r.best is not None}
    untuned = {
        r.target.name: {"spec": r.target.spec, "reason": "no trial completed", "history": r.history}
        for r in result.results
        if r.best is None
    }
    return {
        "format": FORMAT,
        "provenance": {**io.provenance(argv), "optuna_version": result.optuna_version},
        "scenario": plan.source,
        "scenario_resolved": prov.scenario_record(plan.scenario),
        "trials": result.trials,
        "trials_per_controller": {r.target.name: len(r.history) for r in result.results},
        "complete": not result.interrupted,
        "sampler": {"name": SAMPLER, "seed": result.seed},
        "train_seeds": list(plan.train_seeds),
        "test_seeds": list(plan.test_seeds),
        "starts": [s.name for s in plan.scenario.starts],
        "tuning_episodes": plan.description,
        "seeds_draw": plan.seeded,
        "objective": OBJECTIVE
        + (
            f"; plus {result.effort_weight:g} s per N·s of control effort int|f| dt + int|tau| dt / (1 m)"
            if result.effort_weight
            else "; control effort free"
        ),
        "effort_weight": result.effort_weight,
        "controllers": ctrls,
        **({"untuned": untuned} if untuned else {}),
    }


def _num(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _params(p: dict, keys) -> str:
    # a built-in's profile None is the task's pace (the env's ``pace`` setting, baselines.profiles.task_pace)
    return ", ".join(f"{k} = {'the task pace' if k == 'profile' and p[k] is None else _num(p[k])}" for k in keys if k in p) or "-"


def _ci(ev: dict | None) -> str:
    if not ev or ev.get("mean") is None:
        return "-" if not ev else f"no value ({ev.get('failure')})"
    if ev.get("ci95_low") is None:
        return f"{ev['mean']:.2f}"
    return f"{ev['mean']:.2f} [{ev['ci95_low']:.2f}, {ev['ci95_high']:.2f}]"


def _seeds(r: range) -> str:
    return f"{r.start}–{r.stop - 1} ({len(r)})" if len(r) > 1 else f"{r.start} (1)"


def table(doc: dict) -> str:
    """The Markdown table "defaults vs tuned (equal budget)" of a tuned.json document."""
    lines = [
        "| controller | default parameters | default: test score [95 % CI] | tuned parameters | best training score "
        "| tuned: test score [95 % CI] | failed trials |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, c in doc["controllers"].items():
        keys = list(c["space"])
        lines.append(
            f"| {c.get('label') or name} | {_params(c['default_params'], keys)} | {_ci(c.get('default_test_score'))} "
            f"| {_params(c['best_params'], keys)} | {c['best_train_score']:.2f} | {_ci(c['test_score'])} | {c['failed_trials']} |"
        )
    for name, c in doc.get("untuned", {}).items():
        lines.append(f"| {name} | - | - | {c['reason']} | - | - | {len(c['history'])} |")
    return "\n".join(lines)


def summary(result: TuneResult, doc: dict) -> str:
    """``summary.md``: protocol, the table, the wall time and the figure."""
    plan = result.plan
    per_trial = len(plan.scenario.starts) * len(plan.train_seeds)
    tune_desc = plan.description
    out = [
        f"# Tuning on {plan.source} (equal budget)",
        "",
        f"- Controllers: {', '.join(r.target.name for r in result.results)}; {result.trials} trials each "
        f"({SAMPLER}, seed {result.seed}, optuna {result.optuna_version})"
        + ("" if not result.interrupted else f"; **interrupted** after {min(doc['trials_per_controller'].values())} trials"),
        f"- Training seeds {_seeds(plan.train_seeds)}, test seeds {_seeds(plan.test_seeds)}, "
        f"{len(plan.scenario.starts)} start(s): {per_trial} episodes per trial.",
        f"- Objective: {doc['objective']}.",
    ]
    if tune_desc:
        out.append(f"- Tuning episodes: {tune_desc}")
    if not plan.seeded:
        out.append(f"- **Warning**: {NOT_SEEDED}")
    out += [
        f"- Wall time: {result.wall_time:.1f} s with {result.workers} worker(s) ({getattr(result, 'backend', 'process')} backend); "
        "each controller's study (its trials): "
        + ", ".join(f"{r.target.name} {r.wall_time:.1f} s" for r in result.results)
        + ". Equal effort is equal trials and episodes, not equal seconds.",
        "",
        table(doc),
        "",
        "![optimisation history](history.png)",
        "",
    ]
    return "\n".join(out)


def history_figure(result: TuneResult, path) -> Path:
    """Score against trial, one colour per controller: every completed trial (dots, left, log scale when failures
    make the range wide) and the best so far (lines; right: the best so far alone, on a linear scale)."""
    fig = figure(10.0, 4.2)
    ax, zoom = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    every, settled = [], []
    for i, res in enumerate(result.results):
        c = COLORS[i % len(COLORS)]
        pts = [(h["number"], h["score"]) for h in res.history if h["score"] is not None]
        if not pts:
            continue
        xs, ys = zip(*pts)
        every += ys
        best = [min(ys[: k + 1]) for k in range(len(ys))]
        settled += best[len(best) // 5 :]  # the best so far after the first fifth of the trials
        ax.scatter(xs, ys, s=10, color=c, alpha=0.45)
        for a in (ax, zoom):
            a.step(xs, best, where="post", color=c, lw=1.8, label=f"{res.target.name} (best {best[-1]:.2f})")
    if every and min(every) > 0 and max(every) / min(every) > 5:
        ax.set_yscale("log")  # failures cost 100 and more: keep the good trials readable
    for a, title in ((ax, "every trial"), (zoom, "best so far")):
        a.set_xlabel("trial")
        a.set_title(title, fontsize=10)
        a.grid(True, alpha=0.3)
    ax.set_ylabel("training score (lower is better)")
    if every:
        zoom.legend(fontsize=8)
        lo, hi = min(settled), max(settled)
        pad = 0.1 * (hi - lo) or 0.05 * abs(hi) or 1.0
        zoom.set_ylim(lo - pad, hi + pad)
    fig.suptitle(f"{result.plan.scenario.name}: {result.trials} trials per controller, TPE seed {result.seed}", fontsize=11)
    return save(fig, Path(path))


def write_outputs(result: TuneResult, out_dir, argv=None) -> tuple[dict, dict]:
    """tuned.json (or tuned.partial.json), summary.md and history.png; a stop signal waits until all are written."""
    from pf_gym.bench.run.signals import deferred

    with deferred():
        return _write_outputs(result, out_dir, argv)


def _write_outputs(result: TuneResult, out_dir, argv=None) -> tuple[dict, dict]:
    """Write ``tuned.json`` (``tuned.partial.json`` for an interrupted run), ``summary.md`` and ``history.png``;
    returns ``({name: path}, the tuned.json document)``."""
    out = Path(out_dir)
    doc = document(result, argv)
    name = "tuned.json" if not result.interrupted else "tuned.partial.json"
    paths = {name: io.write_json(out / name, doc)}
    paths["summary.md"] = io.atomic_write_text(out / "summary.md", summary(result, doc))
    paths["history.png"] = history_figure(result, out / "history.png")
    return paths, doc
