"""The named tasks of the suite (``pf-gym suite``): scenario files with fixed training and test seeds.

A task is a scenario file (the format of :mod:`pf_gym.bench.run.scenario`) in
``pf_gym/bench/tasks/`` with one more table::

    [task]
    summary = "..."                               # one line (pf-gym suite --list)
    why = "..."                                   # what it tests and why these parameters (the README table)
    train_seeds = { first = 0, count = 1000 }     # the seeds a method may tune or train on
    test_seeds = { first = 1000000, count = 32 }  # the held-out seeds the leaderboard reports

The two ranges are disjoint; the ``[run]`` table sets no ``seeds``/``seed`` (the
split does) and a start the seed does not change runs once (``seeds = 1`` in its
``[[starts]]`` table). The task's pace is a setting of its ``[env]`` (``pace``,
:meth:`pf_gym.envs.config.TaskConfig.settings`): the built-ins that drive θ run at it
when given no ``profile``, and any controller can read it from its env. The
variants of a task are the built-in controllers as the task configures them
(pose-tracking's ``timing_law`` T); :mod:`pf_gym.bench.suite.compare` selects among them or adds others.
:func:`load_task` takes a built-in name or a path; every key is validated on
load (a ``ValueError`` naming the file, the table and the key).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from pf_gym.bench.run import schema as tables
from pf_gym.bench.run.scenario import Scenario, anchor_paths, from_dict, read_toml
from pf_gym.envs.config import DEFAULT_ARRIVAL_RADIUS

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


#: the built-in tasks, in the order of the README table and of ``pf-gym suite --list``
TASK_ORDER = (
    "paper-sine",
    "paper-spatial",
    "saturated-track",
    "gusty-figure8",
    "model-mismatch",
    "noisy-delayed",
    "gravity-climb",
)
SPLITS = ("test", "train")
TASK_KEYS = ("summary", "why", "train_seeds", "test_seeds")


@dataclass(frozen=True)
class SeedRange:
    """Seeds ``first, first + 1, …, first + count − 1``."""

    first: int
    count: int

    @property
    def stop(self) -> int:
        return self.first + self.count

    def seeds(self, n: int | None = None) -> list[int]:
        return list(range(self.first, self.first + (self.count if n is None else n)))


@dataclass(frozen=True)
class Task:
    """A validated task (module docstring): its scenario (test seeds), seed ranges and texts."""

    name: str
    summary: str
    why: str
    scenario: Scenario
    train: SeedRange
    test: SeedRange
    source: str

    def seeds(self, split: str = "test", n: int | None = None) -> list[int]:
        """The first ``n`` seeds of ``split`` (default: all of the range); a ``ValueError`` if they would reach the other split."""
        if split not in SPLITS:
            raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ValueError(f"seeds must be a positive integer, got {n!r}")
        rng = self.test if split == "test" else self.train
        if split == "train" and n is not None and n > rng.count:
            raise ValueError(f"task {self.name!r} has {rng.count} training seeds ({rng.first}..{rng.stop - 1}), asked for {n}")
        seeds = rng.seeds(n)
        other = self.train if split == "test" else self.test
        if seeds[0] < other.stop and other.first <= seeds[-1]:
            raise ValueError(
                f"task {self.name!r}: {len(seeds)} {split} seeds ({seeds[0]}..{seeds[-1]}) would overlap the "
                f"{'training' if split == 'test' else 'test'} seeds {other.first}..{other.stop - 1}"
            )
        return seeds

    def make_scenario(
        self,
        split: str = "test",
        seeds: int | None = None,
        variants=None,
        max_time: float | None = None,
        record_every: int | None = None,
    ) -> Scenario:
        """The task's scenario on ``seeds`` seeds of ``split``, with other ``variants`` (tables) if given."""
        s = self.seeds(split, seeds)
        return self.scenario.replace(seeds=len(s), seed=s[0], variants=variants, max_time=max_time, record_every=record_every)

    @property
    def variant_names(self) -> list[str]:
        return [v.name for v in self.scenario.variants]


def task_names() -> list[str]:
    """Names of the tasks shipped in ``pf_gym/bench/tasks/`` (:data:`TASK_ORDER` first)."""
    root = resources.files("pf_gym.bench.suite") / "tasks"
    found = sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))
    return [n for n in TASK_ORDER if n in found] + [n for n in found if n not in TASK_ORDER]


def _seed_range(value, where: str) -> SeedRange:
    d = dict(tables.table(value, where))
    tables.unknown(d, ("first", "count"), where)
    for key, lo in (("first", 0), ("count", 1)):
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"{where} {key} must be an integer >= {lo}, got {v!r}")
    return SeedRange(d["first"], d["count"])


def task_from_dict(data: dict, source: str) -> Task:
    """Validate the parsed TOML of a task file (module docstring)."""
    data = dict(tables.table(data, source))
    meta = dict(tables.table(data.pop("task", None) if "task" in data else None, f"{source} [task]"))
    tables.unknown(meta, TASK_KEYS, f"{source} [task]")
    for key in ("summary", "why"):
        v = meta.get(key)
        if not isinstance(v, str) or not v.strip():
            raise ValueError(f"{source} [task] {key} must be a non-empty string, got {v!r}")
    if "\n" in meta["summary"].strip():
        raise ValueError(f"{source} [task] summary must be one line")
    train = _seed_range(meta.get("train_seeds"), f"{source} [task] train_seeds")
    test = _seed_range(meta.get("test_seeds"), f"{source} [task] test_seeds")
    if train.first < test.stop and test.first < train.stop:
        raise ValueError(f"{source} [task]: train_seeds {train} and test_seeds {test} overlap")
    run = dict(tables.table(data.get("run", {}), f"{source} [run]"))
    set_here = sorted({"seeds", "seed"} & set(run))
    if set_here:
        raise ValueError(f"{source} [run]: a task sets no {set_here} (its [task] train_seeds / test_seeds do)")
    data["run"] = {**run, "seeds": test.count, "seed": test.first}
    sc = from_dict(data, source)
    return Task(sc.name, meta["summary"].strip(), " ".join(meta["why"].split()), sc, train, test, source)


def load_task(name_or_path) -> Task:
    """A built-in task by name, or a task file by path; validated (``ValueError`` naming the problem)."""
    if isinstance(name_or_path, Task):
        return name_or_path
    s = os.fspath(name_or_path)
    data, source = read_toml(s, [resources.files("pf_gym.bench.suite") / "tasks"], task_names(), "task", "a task .toml file")
    if s not in task_names():  # a task file: its relative paths are taken from its folder
        data = anchor_paths(data, Path(source).resolve().parent)
    task = task_from_dict(data, source)
    if source == f"{s}.toml" and task.name != s:
        raise ValueError(f"{source}: name {task.name!r} differs from the file name")
    return task


def load_tasks(tasks=None) -> list[Task]:
    """Tasks from ``None`` (all built-ins), ``"a,b"`` or a list of names, paths or :class:`Task` objects."""
    if tasks is None:
        tasks = task_names()
    elif isinstance(tasks, str):
        tasks = [t.strip() for t in tasks.split(",") if t.strip()]
        if not tasks:
            raise ValueError("--tasks: give at least one task name")
    out = [load_task(t) for t in tasks]
    tables.unique([t.name for t in out], "task names")
    return out


# --------------------------------------------------------------------------- the README table
def _num(x) -> str:
    return f"{x:g}"


def describe_env(sc: Scenario) -> str:
    """The parameters of a task's plant in one cell: reference, Δt, horizon, limits, options, disturbances, radii, starts."""
    e = sc.env
    ref = e.get("reference", "spatial")
    parts = [f"`{ref if isinstance(ref, str) else ref.get('type', 'table')}`", f"Δt {_num(1e3 * e.get('dt', 1e-3))} ms"]
    parts.append(f"max_time {_num(e.get('max_time', 120.0))} s")
    if e.get("pace") is not None:
        parts.append(f"pace {e['pace'] if isinstance(e['pace'], str) else _num(e['pace'])}")
    lim = f"box ±{_num(e.get('force_limit', 100.0))} N / ±{_num(e.get('torque_limit', 10.0))} N·m"
    if e.get("force_norm_limit") is not None:
        lim += f", ‖f‖ ≤ {_num(e['force_norm_limit'])} N"
    if e.get("torque_norm_limit") is not None:
        lim += f", ‖τ‖ ≤ {_num(e['torque_norm_limit'])} N·m"
    parts.append(lim)
    if e.get("gravity") is not None:
        parts.append(f"gravity {_num(e['gravity']) if not isinstance(e['gravity'], list) else e['gravity']}")
    if e.get("action_delay"):
        parts.append(f"action delay {e['action_delay']} periods")
    dist = [d.get("type", "?") if isinstance(d, dict) else type(d).__name__ for d in e.get("disturbances", [])]
    if dist:
        counts = {k: dist.count(k) for k in dict.fromkeys(dist)}
        parts.append(", ".join(f"{k}" + (f" ×{n}" if n > 1 else "") for k, n in counts.items()))
    parts.append(f"tube {_num(e['tube_radius'])} m" if e.get("tube_radius") is not None else "no tube")
    arrival = e.get("arrival_radius", DEFAULT_ARRIVAL_RADIUS)  # a task file that sets none has the env's default
    parts.append(f"arrival {_num(arrival)} m" if arrival is not None else "no arrival radius")
    starts = []
    for s in sc.starts:
        kind = "random" if "random_start" in s.spec else "fixed"
        starts.append(f"{s.name} ({kind}{', once' if s.spec.get('seeds') == 1 else ''})")
    parts.append("starts: " + ", ".join(starts))
    return "; ".join(parts)


def tasks_markdown(tasks=None) -> str:
    """The README's task table: name, what it tests, parameters, seeds and why (from the task files)."""
    rows = []
    for t in load_tasks(tasks):
        seeds = f"train {t.train.first}–{t.train.stop - 1}; test {t.test.first}–{t.test.stop - 1}"
        rows.append(f"| `{t.name}` | {t.summary} | {describe_env(t.scenario)} | {seeds} | {t.why} |")
    head = "| task | what it tests | parameters | seeds | why |\n|---|---|---|---|---|"
    return "\n".join([head, *rows])


def task_summaries() -> list[tuple[str, str]]:
    """``(name, summary)`` of every built-in task, read without building its scenario (for ``--list``)."""
    out = []
    for n in task_names():
        data = tomllib.loads((resources.files("pf_gym.bench.suite") / "tasks" / f"{n}.toml").read_text(encoding="utf-8"))
        out.append((n, str(data.get("task", {}).get("summary", "")).strip()))
    return out
