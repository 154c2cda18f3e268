"""``tuned.json``: the file ``pf-gym tune`` writes, and reading it back for ``bench --tuned`` / ``suite --tuned``.

Layout (written by :func:`pf_gym.bench.tune.report.document`; ``spec`` and ``params`` checked here)::

    {
      "format": "pf_gym.tuned/1",
      "provenance": {...},                       # pf_gym / optuna versions, git commit, command line, time
      "scenario": "tracking-vs-following",       # what was tuned on (name or path) ...
      "scenario_resolved": {...},                # ... and its resolved contents
      "trials": 50, "sampler": {"name": "TPESampler", "seed": 0},
      "train_seeds": [...], "test_seeds": [...],
      "objective": "mean composite score over the training seeds (lower is better)",
      "controllers": {
        LABEL: {
          "spec": "pose-following",              # a controller spec (pf_gym.bench.run.controllers)
          "fixed_params": {...},                 # parameters not tuned
          "space": {NAME: {"low": .., "high": .., "log": bool} | {"choices": [...]}},
          "best_params": {...},                  # the tuned values
          "params": {...},                       # fixed_params + best_params: what to run
          "best_train_score": float,
          "test_score": {"mean": .., "ci95_low": .., "ci95_high": .., "n": ..},
          "history": [{"number": k, "params": {...}, "score": float | null, "state": "COMPLETE" | ...}, ...]
        }, ...
      }
    }

:func:`load_tuned` returns, per label, the spec and the parameters to run,
with the file's path and sha256 so that the provenance of a run that used
them can say where its parameters came from. :func:`tuned_scenario` and
:func:`tuned_variants` build the run of ``bench --tuned``: variants named
``tuned:LABEL``, on the file's own scenario and test seeds or on another
scenario. What :mod:`pf_gym.bench.tune.report` adds to each controller
(``label``, ``env``, the defaults' scores, ...) is documented there.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from pf_gym import _plugins
from pf_gym.model.score import control_effort, tuning_score
from pf_gym.stats import summarize

FORMAT = "pf_gym.tuned/1"
CONTROLLER_KEYS = ("spec", "fixed_params", "space", "best_params", "params", "best_train_score", "test_score", "history")


#: the controller kinds whose recorded file a tuned.json checks before it is loaded: user code and pickled models
CHECKED_KINDS = ("file", "sb3", "learned-theta", "residual")


def check_source(entry: dict, where: str, allow_changed: bool) -> None:
    """Refuse (``ValueError`` naming ``where``) a tuned controller whose recorded file -- a controller file or a
    model, which loading runs (a pickle) -- is gone or differs from the recorded sha256, unless ``allow_changed``.

    The parameters were tuned for that file; a file received from someone else, or edited since, must not run
    unasked. Entries without a recorded ``source`` (the built-ins, files written before it was recorded) pass.
    """
    src = entry.get("source")
    if not isinstance(src, dict) or src.get("kind") not in CHECKED_KINDS or not src.get("path"):
        return
    changed = _plugins.changed_sources(src)
    if changed and not allow_changed:
        raise ValueError(
            f"{where}: {'; '.join(changed)}: not loaded (loading a controller file or a model runs code, and the parameters "
            "were tuned for the recorded one); give --allow-changed to run it anyway"
        )


def load_tuned(path, allow_changed: bool = False) -> dict:
    """``{label: {"spec", "params", "env", "tuned_from": {"path", "sha256", "label"}}}`` of a ``tuned.json``.

    ``env`` is the env overrides the controller was tuned with (``{}`` if the
    file records none; pose-tracking on study 1: the scenario's timing law).
    A controller file or model whose recorded sha256 no longer matches is refused
    unless ``allow_changed`` (:func:`check_source`).

    A missing file, a file that is not JSON, or one without this format's keys
    is a ``ValueError`` naming the file and what is wrong.
    """
    p, raw, doc = _read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"--tuned: {str(p)!r} is not a tuned.json of format {FORMAT!r} (written by pf-gym tune)")
    ctrls = doc.get("controllers")
    if not isinstance(ctrls, dict) or not ctrls:
        raise ValueError(f"--tuned: {str(p)!r} has no tuned controllers")
    digest = hashlib.sha256(raw).hexdigest()
    out = {}
    for label, entry in ctrls.items():
        missing = [k for k in ("spec", "params") if not isinstance(entry, dict) or k not in entry]
        if missing:
            raise ValueError(f"--tuned: {str(p)!r}: controller {label!r} lacks {missing}")
        if not isinstance(entry["spec"], str) or not isinstance(entry["params"], dict):
            raise ValueError(f"--tuned: {str(p)!r}: controller {label!r} needs a spec string and a params table")
        check_source(entry, f"--tuned: {str(p)!r}: controller {label!r}", allow_changed)
        env = entry.get("env")
        out[label] = {
            "spec": entry["spec"],
            "params": dict(entry["params"]),
            "env": dict(env) if isinstance(env, dict) else {},
            "tuned_from": {"path": str(p.resolve()), "sha256": digest, "label": label},
        }
    return out


def _document(path) -> dict:
    p = Path(path)
    p = p / "tuned.json" if p.is_dir() else p
    return json.loads(p.read_text(encoding="utf-8"))


#: the prefix of the variant names of tuned controllers in a run (``tuned:LABEL``)
PREFIX = "tuned:"


def tuned_scenario(path):
    """The scenario a ``tuned.json`` was tuned on (its ``scenario_resolved``) on its test seeds; ``ValueError`` if absent.

    Its variants are the controllers at their fixed parameters (the defaults of the tuning).
    """
    from pf_gym.bench.run.provenance import strip_sources
    from pf_gym.bench.run.scenario import from_dict

    load_tuned(path, allow_changed=True)  # the format only: nothing is loaded here
    doc = _document(path)
    d = doc.get("scenario_resolved")
    seeds = doc.get("test_seeds")
    if not isinstance(d, dict) or not isinstance(seeds, list) or not seeds:
        raise ValueError(f"--tuned: {str(path)!r} records no scenario_resolved and test_seeds; give --scenario")
    if seeds != list(range(seeds[0], seeds[0] + len(seeds))):
        raise ValueError(f"--tuned: {str(path)!r}: the test seeds are not consecutive; give --scenario and --seed/--seeds")
    d = dict(d)
    d["env"] = strip_sources(d.get("env", {}))
    d["variants"] = [{**v, "env": strip_sources(v.get("env", {}))} for v in d.get("variants", [])]
    d["run"] = {**d.get("run", {}), "seed": seeds[0], "seeds": len(seeds)}
    return from_dict(d, f"{path} (scenario_resolved)")


def tuned_variants(path, sc, from_file: bool, allow_changed: bool = False) -> tuple[list, dict]:
    """The variant tables ``tuned:LABEL`` of a ``tuned.json`` on scenario ``sc``, and ``{name: tuned_from}``.

    A variant takes its env overrides from the file (``from_file``: ``sc`` is
    the file's own scenario) or, on another scenario, those ``sc`` gives its
    spec (:func:`pf_gym.bench.run.controllers.scenario_env`).
    """
    from pf_gym.bench.run.scenario import scenario_env

    tuned = load_tuned(path, allow_changed)
    variants, origin = [], {}
    for label, t in tuned.items():
        env = t["env"] if from_file else scenario_env(sc, t["spec"])
        name = PREFIX + label
        variants.append(
            {"name": name, "controller": t["spec"], "params": t["params"], "env": dict(env), "label": f"{label} (tuned)"}
        )
        origin[name] = t["tuned_from"]
    return variants, origin


def recorded_test_scores(path) -> dict:
    """``{tuned:LABEL: test_score}`` of a ``tuned.json`` (what ``bench --tuned`` on its own scenario reproduces)."""
    load_tuned(path, allow_changed=True)  # the format only: nothing is loaded here
    doc = _document(path)
    return {PREFIX + label: c.get("test_score") for label, c in doc["controllers"].items()}


# ----------------------------------------------------------------------------------------------------
# The tuning score of a variant's episodes: what tuned.json's ``test_score`` tables record.


def episode_effort(row: dict) -> float | None:
    """The control effort of one result row (:func:`pf_gym.model.score.control_effort`), ``None`` if unknown."""
    if row.get("int_force") is None or row.get("int_torque") is None:
        return None
    return control_effort(row["int_force"], row["int_torque"])


def episode_value(row: dict, effort_weight: float = 0.0) -> float | None:
    """The tuning score of one result row, or ``None`` for an episode that raised (or has no finite score)."""
    if row.get("status") in ("error", "interrupted") or row.get("score") is None or row.get("int_lag_error") is None:
        return None
    effort = episode_effort(row) if effort_weight else 0.0
    if effort is None:
        return None
    return tuning_score(row["score"], row["int_lag_error"], effort, effort_weight)


@dataclass
class Evaluation:
    """One variant's episodes of a trial: per-episode tuning scores, their summary, and why it has no value."""

    values: list
    summary: dict
    failure: str | None = None
    failed_episodes: int = 0
    mean_score: float | None = None
    mean_effort: float | None = None

    @property
    def value(self) -> float | None:
        return None if self.failure else self.summary["mean"]

    @classmethod
    def of(cls, rows: list, effort_weight: float = 0.0) -> "Evaluation":
        vals = [episode_value(r, effort_weight) for r in rows]
        bad = [r for r, v in zip(rows, vals) if v is None]
        failure = None
        if not rows:
            failure = "no episodes"
        elif bad:
            r = bad[0]
            failure = f"{len(bad)} episode(s) raised; first (start {r.get('start')}, seed {r.get('seed')}): {r.get('failure')}"
        return cls(
            values=vals,
            summary=summarize(vals) if not failure else summarize([]),
            failure=failure,
            failed_episodes=sum(bool(r.get("failed")) for r in rows),
            mean_score=summarize([r.get("score") for r in rows])["mean"] if not failure else None,
            mean_effort=summarize([episode_effort(r) for r in rows])["mean"] if not failure else None,
        )

    def record(self) -> dict:
        """The ``test_score`` table of tuned.json: ``mean, ci95_low, ci95_high, n``, plus ``std`` and the per-episode values."""
        s = self.summary
        return {
            "mean": s["mean"],
            "ci95_low": s["ci95_low"],
            "ci95_high": s["ci95_high"],
            "n": s["n"],
            "std": s["std"],
            "values": self.values,
            "failed_episodes": self.failed_episodes,
            "mean_composite_score": self.mean_score,
            "mean_effort": self.mean_effort,
            "failure": self.failure,
        }


# ----------------------------------------------------------------------------------------------------
# The per-task file of ``pf-gym tune --task`` (:mod:`pf_gym.bench.tune.tasks`): one tuned.json keyed by task.

TASKS_FORMAT = "pf_gym.tuned-tasks/1"


def _read_json(path) -> tuple[Path, bytes, object]:
    p = Path(path)
    if p.is_dir():
        p = p / "tuned.json"
    if not p.is_file():
        raise ValueError(f"--tuned: no tuned.json at {str(path)!r}")
    raw = p.read_bytes()
    try:
        return p, raw, json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"--tuned: {str(p)!r} is not a JSON file ({e})") from None


def is_task_file(path) -> bool:
    """Whether ``path`` is a per-task tuned file (any ``pf_gym.tuned-tasks/`` version, so that another one is refused
    by :func:`load_task_tuned` with the field named); ``ValueError`` if it is not JSON or absent."""
    _, _, doc = _read_json(path)
    return isinstance(doc, dict) and (str(doc.get("format", "")).startswith("pf_gym.tuned-tasks/") or "tasks" in doc)


def load_task_tuned(path, expected: dict, allow_changed: bool = False) -> dict:
    """``{task: {label: {"spec", "params", "env", "tuned_from"}}}`` of a per-task file, for the tasks of ``expected``.

    ``expected``: ``{task: (first training seed, stop of the training range, [test seeds])}``. Refused with a
    ``ValueError`` naming the file and field: another format version, an interrupted run's file
    (``complete`` false, or a ``tuned.partial.json``), a task that is missing, training seeds outside the
    task's training range, test seeds that are not the task's.
    """
    p, raw, doc = _read_json(path)
    where = f"--tuned: {str(p)!r}"
    if not isinstance(doc, dict) or doc.get("format") != TASKS_FORMAT:
        raise ValueError(
            f"{where}: field 'format' is {doc.get('format') if isinstance(doc, dict) else None!r}, expected {TASKS_FORMAT!r}"
        )
    if doc.get("complete") is not True or p.name.endswith(".partial.json"):
        raise ValueError(f"{where}: field 'complete' is {doc.get('complete')!r}: an interrupted run's partial file, not a result")
    tasks = doc.get("tasks")
    if not isinstance(tasks, dict):
        raise ValueError(f"{where}: field 'tasks' must be a table keyed by task")
    digest = hashlib.sha256(raw).hexdigest()
    out = {}
    for task, (first, stop, test) in expected.items():
        d = tasks.get(task)
        if not isinstance(d, dict):
            raise ValueError(f"{where}: field 'tasks.{task}' is missing (tuned tasks: {sorted(tasks)})")
        if d.get("format") != FORMAT:
            raise ValueError(f"{where}: field 'tasks.{task}.format' is {d.get('format')!r}, expected {FORMAT!r}")
        tr = d.get("train_seeds")
        if (
            not isinstance(tr, list)
            or not tr
            or any(isinstance(s, bool) or not isinstance(s, int) or not first <= s < stop for s in tr)
        ):
            raise ValueError(
                f"{where}: field 'tasks.{task}.train_seeds' must lie in the task's training seeds {first}..{stop - 1}"
            )
        if d.get("test_seeds") != list(test):
            raise ValueError(f"{where}: field 'tasks.{task}.test_seeds' differs from the task's test seeds {test[0]}..{test[-1]}")
        ctrls = d.get("controllers")
        if not isinstance(ctrls, dict) or not ctrls:
            raise ValueError(f"{where}: field 'tasks.{task}.controllers' is empty")
        out[task] = {}
        for label, entry in ctrls.items():
            if not isinstance(entry, dict) or not isinstance(entry.get("spec"), str) or not isinstance(entry.get("params"), dict):
                raise ValueError(f"{where}: field 'tasks.{task}.controllers.{label}' needs a spec string and a params table")
            check_source(entry, f"{where}: tasks.{task}.controllers.{label}", allow_changed)
            env = entry.get("env")
            out[task][label] = {
                "spec": entry["spec"],
                "params": dict(entry["params"]),
                "env": dict(env) if isinstance(env, dict) else {},
                "tuned_from": {"path": str(p.resolve()), "sha256": digest, "task": task, "label": label},
            }
    return out


def check_complete(path) -> None:
    """A ``ValueError`` naming the file and field if ``path`` is an interrupted run's file (``complete`` false, or a
    ``tuned.partial.json``): what ``suite --tuned`` refuses to publish as a result."""
    p, _, doc = _read_json(path)
    if p.name.endswith(".partial.json") or (isinstance(doc, dict) and doc.get("complete") is False):
        got = doc.get("complete") if isinstance(doc, dict) else None
        raise ValueError(f"--tuned: {str(p)!r}: field 'complete' is {got!r}: an interrupted run's partial file, not a result")


# ----------------------------------------------------------------------------------------------------
# Several tuned files on one board (``pf-gym suite --tuned A --tuned B``): equal effort, or refused.

#: the fields that make a per-task file's tuning budget; files merged on one board must agree on every one
TASK_BUDGET = ("trials", "sampler", "train_seeds_per_task", "effort_weight")
#: the same for a single study's file: also what was tuned on, and on which seeds
STUDY_BUDGET = ("scenario_resolved", "trials", "sampler", "train_seeds", "test_seeds", "effort_weight")


def _short(value) -> str:
    text = json.dumps(value, sort_keys=True, default=str)
    return text if len(text) <= 80 else text[:77] + "…"


def check_equal_budgets(paths: list) -> None:
    """A ``ValueError`` naming the file and field where the tuned files ``paths`` were not tuned at equal effort.

    Equal effort (:data:`TASK_BUDGET` / :data:`STUDY_BUDGET`): the same number of trials, sampler and seed,
    training seeds (per task: the same seeds) and effort weight. Mixing a per-task file with a single study's
    file is refused too. One file always passes.
    """
    docs = [(str(p), _read_json(p)[2]) for p in paths]
    kinds = {is_task_file(p) for p in paths}
    if len(kinds) > 1:
        raise ValueError("--tuned: a per-task file (pf-gym tune --task) and a single study's file cannot share one board")
    fields = TASK_BUDGET if kinds == {True} else STUDY_BUDGET
    (p0, d0), rest = docs[0], docs[1:]
    for p, d in rest:
        for k in fields:
            if d.get(k) != d0.get(k):
                raise ValueError(
                    f"--tuned: {p!r} field {k!r} is {_short(d.get(k))} but {p0!r} has {_short(d0.get(k))}: "
                    "controllers tuned at unequal effort are not put on one board"
                )
        if kinds == {True}:
            t0, t = d0.get("tasks") or {}, d.get("tasks") or {}
            for task in sorted(set(t0) & set(t)):
                a, b = (t0[task] or {}).get("train_seeds"), (t[task] or {}).get("train_seeds")
                if a != b:
                    raise ValueError(
                        f"--tuned: {p!r} field 'tasks.{task}.train_seeds' is {_short(b)} but {p0!r} has {_short(a)}: "
                        "controllers tuned on other seeds are not put on one board"
                    )


def merge_labels(parts: list) -> dict:
    """One ``{label: entry}`` from ``[(path, {label: entry}), …]``; a label in two files is a ``ValueError``."""
    out, seen = {}, {}
    for path, d in parts:
        for label, entry in d.items():
            if label in out:
                raise ValueError(f"--tuned: controller {label!r} is in both {seen[label]!r} and {str(path)!r}; rename one")
            out[label], seen[label] = entry, str(path)
    return out
