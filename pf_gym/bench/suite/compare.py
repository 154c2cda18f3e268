"""The task suite: run a list of tasks for a list of controllers and write the leaderboard.

:func:`run_suite` is the Python API (``pf-gym suite`` is a thin layer over it)::

    from pf_gym.bench.suite.compare import run_suite
    res = run_suite(["saturated-track"], ["pose-following", ("mine", MyController)], split="train", seeds=8)
    res.tasks[0].run.rows          # the harness's per-episode rows (pf_gym.bench.run.runner.RunResult)

Per task, every controller runs the same episodes -- the task's starts with
the seeds of the split (common random numbers) -- as one scenario through
:func:`pf_gym.bench.run.runner.run_scenario` (in-process, ``workers`` processes,
or Ray), so the rows, their provenance, errors and Ctrl-C behave exactly as in
``pf-gym bench``. Each task's results are saved as a harness run in
``OUT/TASK/`` (``pf-gym rerun OUT/TASK`` re-runs them); ``leaderboard.md``,
``leaderboard.json`` (:mod:`pf_gym.bench.suite.leaderboard`) and the figures
(:mod:`pf_gym.bench.suite.leaderboard`) go to ``OUT``.

Controllers (``controllers``): ``None`` runs the tasks' own variants (the
built-ins as each task configures them). Otherwise a comma-separated string or
a list of entries: a task variant's name (``pose-tracking``: with the task's
``timing_law``), a controller spec, ``NAME=SPEC``, or a ``(name, controller)``
pair whose controller is a spec, a class, a factory or an object. A controller
given by spec inherits the env settings (not the parameters) of the task's
variant with the same spec, so ``tracking-stiff=pose-tracking`` runs with the
task's T. ``tuned`` (a ``tuned.json`` path, :func:`pf_gym.bench.tune.tuned.load_tuned`,
or a list of them tuned at equal effort: :func:`pf_gym.bench.tune.tuned.check_equal_budgets`)
adds its controllers under their labels, each with the task's parameters of
that controller updated by the tuned ones, and replaces an entry of the same
name; their provenance records ``tuned_from``. ``params`` are
``{name: {key: value}}`` (``--param NAME.key=value``), applied last.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from pf_gym.bench.run import controllers as specs
from pf_gym.bench.run import files as io
from pf_gym.bench.run.journal import FILE as JOURNAL
from pf_gym.bench.run.runner import RunOptions
from pf_gym.bench.run.scenario import Scenario, select_variants, variant_dict, with_params
from pf_gym.bench.suite.bounds import TaskBound, check_bounds, episode_bounds, task_bound
from pf_gym.bench.suite.catalog import SPLITS, Task, load_tasks
from pf_gym.bench.suite.leaderboard import leaderboard, leaderboard_markdown


@dataclass
class TaskResult:
    """One task's run: the harness's :class:`~pf_gym.bench.run.runner.RunResult`, the bound and its check."""

    task: Task
    scenario: Scenario
    run: object
    bound: TaskBound
    bounds: list  #: per row, the bound from its start θ
    check: dict  #: :func:`pf_gym.bench.suite.bounds.check_bounds`
    out: Path | None = None


@dataclass
class SuiteResult:
    tasks: list = field(default_factory=list)
    leaderboard: dict = field(default_factory=dict)
    wall_time: float = 0.0
    interrupted: bool = False
    out: Path | None = None
    paths: dict = field(default_factory=dict)

    def errors(self) -> int:
        """How many episodes raised, over all tasks."""
        return sum(len(t.run.errors()) for t in self.tasks)


@dataclass
class Prepared:
    """A task ready to run: its scenario (the split's seeds, the chosen variants) and which variants were tuned."""

    task: Task
    scenario: Scenario
    split: str
    tuned_from: dict
    modified: dict


def _entries(controllers) -> list:
    if controllers is None:
        return []
    if isinstance(controllers, str):
        return [controllers]
    if isinstance(controllers, dict):
        return list(controllers.items())
    out = list(controllers)
    if not out:
        raise ValueError("controllers: give at least one")
    return out


def suite_variants(task: Task, controllers=None, params: dict | None = None, tuned: dict | None = None) -> tuple[list, dict]:
    """The variant tables of ``task`` for ``controllers`` / ``tuned`` / ``params`` (module docstring), and
    ``{variant: tuned_from}``."""
    sc = task.scenario
    by_name = {v.name: v for v in sc.variants}
    by_spec: dict = {}
    for v in sc.variants:
        if specs.is_spec(v.controller):
            by_spec.setdefault(v.controller, v)
    if controllers is None:
        tables = [] if tuned else [variant_dict(v) for v in sc.variants]
    else:
        tables = []
        for item in _entries(controllers):
            if isinstance(item, str):
                tables += select_variants(sc, item, {})
            elif isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
                tables.append({"name": item[0], "controller": item[1]})
            else:
                raise ValueError(f"controllers: expected a name, a spec, NAME=SPEC or a (name, controller) pair, got {item!r}")
    for d in tables:
        if "env" not in d and specs.is_spec(d["controller"]) and d["controller"] in by_spec:
            d["env"] = dict(by_spec[d["controller"]].env)
    tuned_from = {}
    for label, t in (tuned or {}).items():
        base = by_name.get(label)
        if base is None or base.controller != t["spec"]:
            base = by_spec.get(t["spec"])
        d = {
            "name": label,
            "label": f"{label} (tuned)",
            "controller": t["spec"],
            "params": {**(dict(base.params) if base else {}), **t["params"]},
            "env": dict(base.env) if base else {},
        }
        names = [x["name"] for x in tables]
        if label in names:
            tables[names.index(label)] = d
        else:
            tables.append(d)
        tuned_from[label] = t["tuned_from"]
    if not tables:
        raise ValueError("no controllers to run")
    names = [d["name"] for d in tables]
    if len(set(names)) != len(names):
        raise ValueError(f"controllers: repeated name(s) in {names}")
    return with_params(tables, dict(params or {})), tuned_from


def prepare(
    tasks=None,
    controllers=None,
    *,
    params: dict | None = None,
    tuned=None,
    seeds: int | None = None,
    split: str = "test",
    max_time: float | None = None,
    allow_changed: bool = False,
) -> list[Prepared]:
    """Validate everything before any episode runs: the tasks, the controllers (each loaded and constructed once
    per task), the tuned file, the seeds. A ``ValueError`` names the problem. A tuned file's controller file or model
    whose recorded sha256 differs is refused unless ``allow_changed`` (:func:`pf_gym.bench.tune.tuned.check_source`)."""
    from pf_gym.bench.run.runner import check_starts
    from pf_gym.bench.tune.tuned import check_equal_budgets, load_tuned, merge_labels

    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    task_list = load_tasks(tasks)
    by_task = None
    if tuned is not None and not isinstance(tuned, dict):
        paths = [tuned] if isinstance(tuned, (str, Path)) else list(tuned)
        if not paths:
            raise ValueError("--tuned: no file given")
        check_equal_budgets(paths)
        by_task = load_tuned_tasks(paths, task_list, allow_changed)
        tuned = None if by_task is not None else merge_labels([(p, load_tuned(p, allow_changed)) for p in paths])
    scoped, params = split_params(params, [t.name for t in task_list])
    out = []
    for t in task_list:
        try:
            task_params = {**{k: dict(v) for k, v in (params or {}).items()}}
            for name, kv in scoped.get(t.name, {}).items():
                task_params[name] = {**task_params.get(name, {}), **kv}
            variants, tuned_from = suite_variants(t, controllers, task_params, tuned if by_task is None else by_task[t.name])
            sc = t.make_scenario(split, seeds, variants=variants, max_time=max_time)
            check_starts(sc)  # every start of every task, before the first task runs
        except ValueError as e:
            msg = str(e)
            raise ValueError(msg if msg.startswith(f"task {t.name!r}") else f"task {t.name!r}: {msg}") from None
        modified = {"max_time": max_time} if max_time is not None else {}
        out.append(Prepared(t, sc, split, tuned_from, modified))
    known = {v.name for p in out for v in p.scenario.variants}
    unknown = sorted(set(params or {}) - known)
    if unknown:
        raise ValueError(f"--param: unknown variant(s) {unknown}")
    return out


def split_params(params: dict | None, tasks: list) -> tuple[dict, dict]:
    """``({task: {variant: {key: value}}}, {variant: {...}})``: ``--param TASK:NAME.key=value`` applies on TASK only.

    A scoped name whose task is not run is a ``ValueError`` naming it."""
    scoped: dict = {}
    plain: dict = {}
    for name, kv in (params or {}).items():
        task, sep, variant = name.partition(":")
        if not sep:
            plain[name] = kv
            continue
        if not task or not variant:
            raise ValueError(f"--param {name}.…: expected TASK:NAME.key=value")
        if task not in tasks:
            raise ValueError(f"--param {name}.…: task {task!r} is not run; the tasks: {tasks}")
        scoped.setdefault(task, {})[variant] = dict(kv)
    return scoped, plain


def load_tuned_tasks(paths: list, tasks: list, allow_changed: bool = False) -> dict | None:
    """``{task: tuned controllers}`` of the per-task tuned files ``paths`` (``pf-gym tune --task``) merged (one label
    in two files is refused), checked against ``tasks``; ``None`` for files of another kind (a single study's
    ``tuned.json``). Whether several files were tuned at equal effort is checked by
    :func:`pf_gym.bench.tune.tuned.check_equal_budgets`."""
    from pf_gym.bench.tune.tuned import check_complete, is_task_file, load_task_tuned, merge_labels

    if not is_task_file(paths[0]):
        for p in paths:
            check_complete(p)
        return None
    expected = {t.name: (t.train.first, t.train.stop, t.seeds("test")) for t in tasks}
    loaded = [(p, load_task_tuned(p, expected, allow_changed)) for p in paths]
    return {t.name: merge_labels([(p, d[t.name]) for p, d in loaded]) for t in tasks}


def run_prepared(
    prepared: list,
    *,
    options: RunOptions | None = None,
    out=None,
    figures: bool = True,
    argv=None,
    on_task=None,
    **run_options,
) -> SuiteResult:
    """Run prepared tasks in order (see :func:`run_suite`); ``on_task(TaskResult)`` after each. How they run:
    ``options`` (a :class:`~pf_gym.bench.run.runner.RunOptions`), or its fields as keywords."""
    from pf_gym.bench.run.results import save_run
    from pf_gym.bench.run.runner import run_scenario

    options = _options(options, run_options)
    workers, backend = options.workers, options.backend
    t0 = time.perf_counter()
    out = Path(out) if out is not None else None
    result = SuiteResult(out=out)
    if (workers or 1) > 1 and backend == "process" and prepared:
        _warm_up(prepared)
    for p in prepared:
        journal = None if out is None else out / p.task.name / JOURNAL
        res = run_scenario(p.scenario, **options.keywords(), desc=p.task.name, journal=journal)
        for name, info in p.tuned_from.items():
            if name in res.controllers:
                res.controllers[name] = {**res.controllers[name], "tuned_from": info}
        bound = task_bound(p.task.scenario)
        bounds = episode_bounds(bound, res.rows)
        tr = TaskResult(p.task, p.scenario, res, bound, bounds, check_bounds(res.rows, bounds))
        result.tasks.append(tr)
        if out is not None:
            tr.out = out / p.task.name
            extra = {
                "suite": {
                    "task": p.task.name,
                    "source": p.task.source,
                    "split": p.split,
                    **bound.record(),
                    "episode_bounds": bounds,
                    "arrival_vs_bound": tr.check,
                    "tuned_from": p.tuned_from,
                    "modified": p.modified,
                }
            }
            save_run(res, tr.out, figures=figures, argv=argv, extra=extra)
        result.leaderboard = board_of(result, prepared, argv)
        if out is not None:
            result.paths.update(write_leaderboard(result.leaderboard, out))
        if on_task is not None:
            on_task(tr)
        if res.interrupted:
            result.interrupted = True
            break
    result.wall_time = time.perf_counter() - t0
    result.leaderboard = board_of(result, prepared, argv, wall_time=result.wall_time)
    if out is not None:
        result.paths.update(write_leaderboard(result.leaderboard, out))
        if figures and result.tasks:
            result.paths.update(write_figures(result.leaderboard, out))
            result.paths.update(write_html(result.leaderboard, out))
    return result


def _warm_up(prepared: list) -> None:
    """Compile (or load) the kernels in this process before the pools fork, so that no worker loads them again.

    Every task's batch has the same array types, so one variant of each controller, one seed and three periods do.
    """
    from pf_gym.bench.run.runner import run_scenario

    seen = set()
    for p in prepared:
        todo = [v for v in p.scenario.variants if repr(v.controller) not in seen]
        if not todo:
            continue
        seen.update(repr(v.controller) for v in todo)
        dt = float(p.scenario.env.get("dt", 1e-3))
        sc = p.scenario.replace(seeds=1, max_time=3 * dt, variants=[variant_dict(v) for v in todo])
        run_scenario(sc, progress=False)


def run_suite(
    tasks=None,
    controllers=None,
    *,
    params: dict | None = None,
    tuned=None,
    seeds: int | None = None,
    split: str = "test",
    max_time: float | None = None,
    allow_changed: bool = False,
    options: RunOptions | None = None,
    out=None,
    figures: bool = True,
    argv=None,
    on_task=None,
    **run_options,
) -> SuiteResult:
    """Run ``tasks`` (default: all seven built-ins) for ``controllers`` (module docstring) on ``seeds`` seeds of
    ``split`` (default: the task's test seeds); with ``out``, save every task's run and the leaderboard there.
    How it runs: ``options`` (:class:`~pf_gym.bench.run.runner.RunOptions`) or its fields as keywords
    (``workers``, ``backend``, ``address``, ``retries``, ``progress``)."""
    options = _options(options, run_options)  # checked before any task is prepared
    prepared = prepare(
        tasks, controllers, params=params, tuned=tuned, seeds=seeds, split=split, max_time=max_time, allow_changed=allow_changed
    )
    return run_prepared(prepared, options=options, out=out, figures=figures, argv=argv, on_task=on_task)


def _options(options, keywords: dict) -> RunOptions:
    if options is not None and keywords:
        raise TypeError(f"give either options or its fields as keywords, not both: {sorted(keywords)}")
    try:
        return options if options is not None else RunOptions(**keywords)
    except TypeError as e:
        raise TypeError(f"unknown keyword(s) {sorted(set(keywords) - set(RunOptions.__dataclass_fields__))}: {e}") from None


def task_settings(env: dict) -> dict:
    """The task settings of a task's ``[env]`` table (:meth:`pf_gym.envs.config.TaskConfig.settings`), defaults filled in:
    the pace, the limits, gravity, the delay, the radii and the time limit every controller of the task meets."""
    import dataclasses

    from pf_gym.envs.config import SETTING_KEYS, TaskConfig

    defaults = {f.name: f.default for f in dataclasses.fields(TaskConfig) if f.init}
    return {k: env.get(k, defaults[k]) for k in SETTING_KEYS}


def board_of(result: SuiteResult, prepared: list, argv=None, wall_time: float | None = None) -> dict:
    """The leaderboard data of the tasks run so far (:func:`pf_gym.bench.suite.leaderboard.leaderboard`)."""
    entries = []
    for tr in result.tasks:
        sc = tr.scenario
        entries.append(
            {
                "task": tr.task.name,
                "bound": tr.bound.record(),
                "rows": tr.run.rows,
                "bounds": tr.bounds,
                "check": tr.check,
                "variants": [v.name for v in sc.variants],
                "labels": {v.name: v.display for v in sc.variants},
                "envs": {
                    v.name: {k: x for k, x in dict(v.env).items() if isinstance(x, (int, float, str, bool))} for v in sc.variants
                },
                "controllers": tr.run.controllers,
                "task_settings": task_settings(sc.env),
                "modified": next((p.modified for p in prepared if p.task.name == tr.task.name), {}),
            }
        )
    meta = {
        "split": prepared[0].split if prepared else "test",
        "provenance": io.provenance(argv),
        "run": {
            "tasks_run": [tr.task.name for tr in result.tasks],
            "tasks_planned": [p.task.name for p in prepared],
            "interrupted": result.interrupted,
            "wall_time_s": wall_time,
            "episodes": sum(len(tr.run.rows) for tr in result.tasks),
        },
    }
    return leaderboard(entries, meta=meta)


def write_leaderboard(board: dict, out) -> dict:
    """``leaderboard.json`` and ``leaderboard.md`` into ``out``; a stop signal waits until both are written."""
    from pf_gym.bench.run.signals import deferred

    with deferred():
        return _write_leaderboard(board, out)


def _write_leaderboard(board: dict, out) -> dict:
    out = Path(out)
    return {
        "leaderboard.json": io.write_json(out / "leaderboard.json", board),
        "leaderboard.md": io.atomic_write_text(out / "leaderboard.md", leaderboard_markdown(board)),
        **write_html(board, out),
    }


def write_html(board: dict, out) -> dict:
    """``leaderboard.html`` (:mod:`pf_gym.bench.suite.html`) with the figures now in ``out/figures``."""
    from pf_gym.bench.suite.html import leaderboard_html

    out = Path(out)
    return {"leaderboard.html": io.atomic_write_text(out / "leaderboard.html", leaderboard_html(board, out))}


def write_figures(board: dict, out) -> dict:
    """The Pareto plot of every task and the rank heat map (a failing figure costs a warning, never the results)."""

    from pf_gym.bench.suite.leaderboard import make_figures

    paths = {}
    try:
        for p in make_figures(board, Path(out) / "figures"):
            paths[f"figures/{p.name}"] = p
    except Exception as e:
        warnings.warn(f"suite figures not written: {type(e).__name__}: {e}", stacklevel=2)
    return paths
