"""Re-running a saved run: the same controllers, seeds and env, every per-episode number compared bit for bit.

:func:`rerun_run` re-creates the scenario from ``results.json`` (its recorded
scenario; a file spec from the recorded absolute path), runs the recorded
episodes again -- all of them, or row ``index`` alone -- and compares every
field of every row (numbers exactly, strings equal; only ``traceback`` is
skipped). It also reports what it could not take as recorded:

* a source whose sha256 changed (a controller's file or module, a python
  reference or disturbance), or an installed distribution whose version did;
* a variant that cannot be re-created (a controller object passed from
  Python, a reference recorded by samples, a controller file that no longer
  exists): its rows are *not re-run*, with the reason -- never replaced by
  another controller; the other variants are re-run.

Re-running runs code: like loading a pickled model, it imports the controller
and disturbance files a results.json names. A variant whose source differs
from its recorded sha256 is therefore not imported unless ``allow_changed``
(``pf-gym rerun --allow-changed``), and this is said before any episode; run
only results folders you trust. The file specs are recorded with absolute
paths, so a run re-runs from any directory. An edited results.json (missing
keys, wrong types, truncated, not UTF-8) is a ``ValueError`` naming the file
and the field (:func:`check_doc`); an edited number shows as a difference.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from pf_gym.bench.run import files as io
from pf_gym.bench.run import journal
from pf_gym.bench.run.columns import (
    ROW_FIELDS,  # noqa: F401 - also read from here
    TIMING_COLUMNS,
)
from pf_gym.bench.run.provenance import changed_sources, not_rerunnable, strip_sources
from pf_gym.bench.run.results import markdown_table, save_run
from pf_gym.bench.run.table import check_doc, load_document

SKIP = ("traceback", "index", *TIMING_COLUMNS)  # wall-clock columns differ from run to run by nature


@dataclass
class RerunReport:
    """The outcome of :func:`rerun_run`."""

    compared: int = 0
    differences: list = field(default_factory=list)  #: (index, variant, start, seed, field, recorded, now)
    changed: list = field(default_factory=list)  #: what differs in the recorded sources
    not_rerunnable: dict = field(default_factory=dict)  #: variant -> reasons
    recorded_on: str | None = None  #: the CPU of the record and the CPU type its kernels were compiled for, if recorded
    rerun_on: str | None = None  #: the same, of this re-run

    @property
    def match(self) -> bool:
        """Every re-run number equals the recorded one, no source changed and every row could be re-run."""
        return not self.differences and not self.changed and not self.not_rerunnable and self.compared > 0

    def text(self) -> str:
        out = []
        if self.differences:
            rows = [[i, v, s, seed, k, _fmt(a), _fmt(b)] for i, v, s, seed, k, a, b in self.differences]
            eps = len({d[0] for d in self.differences})
            out.append(f"{len(self.differences)} differences in {eps} of {self.compared} episodes:\n")
            out.append(markdown_table(["index", "variant", "start", "seed", "field", "recorded", "now"], rows))
        elif self.compared:
            out.append(f"match: {self.compared} episodes, every number bit for bit")
        if self.rerun_on and self.recorded_on != self.rerun_on and (self.differences or self.recorded_on):
            out.append(
                f"recorded on {self.recorded_on or 'a CPU the record does not name'}, re-run on {self.rerun_on}"
                + (": kernels compiled for another CPU type may round differently" if self.differences else "")
            )
        for c in self.changed:
            out.append(f"source changed: {c}")
        for v, reasons in self.not_rerunnable.items():
            for r in reasons:
                out.append(f"not re-runnable: variant {v!r}: {r}")
        return "\n".join(out)


def _cpu_of(prov: dict) -> str | None:
    """``"AMD EPYC (kernels for znver3)"`` from a provenance record; ``None`` for a record made before the CPU was kept."""
    cpu, target = prov.get("cpu"), prov.get("llvm_cpu")
    return None if cpu is None else f"{cpu} (kernels for {target})" if target else str(cpu)


def _fmt(x):
    return repr(x) if isinstance(x, float) else str(x)


def load(results_json) -> dict:
    """A results.json document: given as a dict, a path to results.json, or a results folder -- whose journal
    (:mod:`pf_gym.bench.run.journal`) stands in for results.json when the run stopped before writing it."""
    if isinstance(results_json, dict):
        return results_json
    path = Path(results_json)
    if path.is_dir():
        if not (path / "results.json").exists() and journal.find(path) is not None:
            return journal.read(path)
        path = path / "results.json"
    doc = load_document(path)  # the header, and the rows from results.json or the episodes table it names
    check_doc(doc, str(path))
    return doc


def _file_spec(prov: dict) -> str | None:
    src = prov.get("source") or {}
    if prov.get("kind") == "file" and src.get("path") and src.get("attr"):
        return f"{src['path']}:{src['attr']}"
    if prov.get("kind") in ("sb3", "learned-theta", "residual") and src.get("path"):  # the model file recorded
        return f"{prov['kind']}:{src['path']}"
    return None


def scenario_of(doc: dict, *, record_every: int | None = 0, allow_changed: bool = True):
    """``(scenario, skipped, changed)``: the re-runnable part of the recorded scenario, the variants left out with
    their reasons, and the changed sources. ``scenario`` is ``None`` when no variant can be re-run.

    A variant whose controller file no longer exists is left out, with the reason; with ``allow_changed=False``
    so is a variant whose controller source (or the env's python reference or disturbance) differs from its
    recorded sha256: re-running imports and runs that code, so only the recorded code is run unless asked.
    """
    from pf_gym.bench.run.scenario import from_dict

    for key in ("scenario", "rows"):
        if key not in doc:
            raise ValueError(f"results.json has no {key!r}: not a pf_gym results file")
    rec = json.loads(json.dumps(doc["scenario"]))
    resolved = doc.get("resolved", {})
    common = not_rerunnable(rec.get("env", {}), "env")
    env_changed = changed_sources(rec.get("env", {}), "env")
    skipped, keep = {}, []
    for v in rec["variants"]:
        name = v["name"]
        ctrl = resolved.get(name, {}).get("controller", {})
        reasons = common + not_rerunnable(v.get("env", {}), "variant env") + not_rerunnable(ctrl, "controller")
        if v.get("controller") is None and not reasons:
            reasons.append(ctrl.get("reason", "the controller was not recorded by a spec"))
        src = ctrl.get("source") if isinstance(ctrl.get("source"), dict) else {}
        if not reasons and ctrl.get("kind") in ("file", "sb3", "learned-theta", "residual") and src.get("path"):
            if not Path(src["path"]).is_file():
                what = "controller file" if ctrl["kind"] == "file" else "model"
                reasons.append(f"its {what} {src['path']!r} no longer exists")
        if not reasons and not allow_changed:
            mine = changed_sources(resolved.get(name, {}), f"resolved.{name}") + env_changed
            if mine:
                reasons.append(
                    "its code differs from the recorded sha256 (" + "; ".join(mine) + "): not imported; re-running runs "
                    "code, so give --allow-changed to run the changed code anyway"
                )
        if reasons:
            skipped[name] = reasons
            continue
        v.pop("controller_object", None)
        v["controller"] = _file_spec(ctrl) or v["controller"]
        keep.append(v)
    changed = changed_sources(resolved, "resolved") + changed_sources(rec.get("env", {}), "env")
    if not keep:
        return None, skipped, changed
    rec["variants"] = keep
    rec["env"] = strip_sources(rec.get("env", {}))
    for v in keep:
        v["env"] = strip_sources(v.get("env", {}))
    if record_every is not None:
        rec.setdefault("run", {})["record_every"] = record_every
    return from_dict(rec, doc.get("source", "results.json")), skipped, changed


def compare(recorded: dict, now: dict) -> list[tuple]:
    """``(field, recorded, now)`` for every field of a recorded row that the re-run does not reproduce exactly."""
    new = io.jsonable({k: v for k, v in now.items() if k != "trajectory"})
    out = []
    for k, rv in recorded.items():
        if k in SKIP:
            continue
        nv = new.get(k, "<missing>")
        if rv != nv or type(rv) is not type(nv) and not (isinstance(rv, (int, float)) and isinstance(nv, (int, float))):
            out.append((k, rv, nv))
    return out


def rerun_row(results_json, index: int, record_every: int | None = None, allow_changed: bool = True) -> dict:
    """Run row ``index`` of a saved ``results.json`` again; returns its new row (labels and result).

    ``ValueError`` if there is no such row or its variant cannot be re-run.
    """
    from pf_gym.bench.run import controllers as specs
    from pf_gym.bench.run.episodes import run_batch

    doc = load(results_json)
    if isinstance(results_json, dict):
        check_doc(doc)
    row = next((r for r in doc["rows"] if r.get("index") == index), None)
    if row is None:
        raise ValueError(f"no row with index {index} (the rows have indices 0..{len(doc['rows']) - 1})")
    sc, skipped, _ = scenario_of(doc, record_every=record_every, allow_changed=allow_changed)
    if row["variant"] in skipped:
        raise ValueError(f"row {index} (variant {row['variant']!r}) cannot be re-run: " + "; ".join(skipped[row["variant"]]))
    v = sc.variant(row["variant"])
    env = sc.make_env(v)
    ctrl = specs.resolve(v.controller, env, **v.params)
    opts = sc.start(row["start"]).options(env.config.reference)
    labels = {"index": index, "scenario": sc.name, "variant": v.name, "start": row["start"], "seed": row["seed"]}
    return (
        labels
        | run_batch(
            env,
            ctrl,
            [opts],
            [row["seed"]],
            record_every=sc.run.record_every,
            early_time=sc.run.early_time,
            convergence_threshold=sc.run.convergence_threshold,
            success=_success(doc),
            factory=lambda: specs.resolve(v.controller, env, **v.params),
        )[0]
    )


def rerun_run(
    results_json,
    index: int | None = None,
    *,
    workers: int | None = None,
    progress: bool = False,
    allow_changed: bool = False,
    before=None,
) -> RerunReport:
    """Re-run the episodes of a saved run (or row ``index``) and compare them with the record (module docstring).

    Runs with the recorded number of workers unless ``workers`` is given (the
    harness gives the same numbers for any; a controller whose actions depend
    on its batch would not). A run whose episodes stopped on a success
    criterion (``pf-gym montecarlo``) is re-run with it. A variant whose code changed since the run (its sha256)
    is not re-run unless ``allow_changed``, nor one whose controller file is gone: the others are
    (:func:`scenario_of`). ``before(report)`` is called before any episode runs (to say what will not be re-run).
    """
    from pf_gym.bench.run.runner import run_scenario

    doc = load(results_json)
    if isinstance(results_json, dict):
        check_doc(doc)
    from pf_gym.algebra.compiled import host_cpu

    report = RerunReport(recorded_on=_cpu_of(doc.get("provenance") or {}), rerun_on=_cpu_of(host_cpu()))
    sc, skipped, changed = scenario_of(doc, allow_changed=allow_changed)
    report.changed = changed
    rows = doc["rows"]
    if index is not None:
        rows = [r for r in rows if r.get("index") == index]
        if not rows:
            raise ValueError(f"no row with index {index} (the rows have indices 0..{len(doc['rows']) - 1})")
    report.not_rerunnable = {v: why for v, why in skipped.items() if any(r["variant"] == v for r in rows)}
    used = {r["variant"] for r in rows}
    report.changed = [c for c in changed if not c.startswith("resolved.") or any(c.startswith(f"resolved.{v}.") for v in used)]
    todo = [r for r in rows if r["variant"] not in skipped and r.get("status") != "interrupted"]
    if before is not None:
        before(report)
    if not todo or sc is None:
        return report
    success = _success(doc)
    if index is not None:
        new = {
            (todo[0]["variant"], todo[0]["start"], todo[0]["seed"]): rerun_row(
                doc, index, record_every=0, allow_changed=allow_changed
            )
        }
    else:
        res = run_scenario(sc, workers=workers or int(doc.get("run", {}).get("workers", 1)), progress=progress, success=success)
        new = {(r["variant"], r["start"], r["seed"]): r for r in res.rows}
    for r in todo:
        now = new.get((r["variant"], r["start"], r["seed"]))
        if now is None:
            report.differences.append((r.get("index"), r["variant"], r["start"], r["seed"], "<row>", "present", "missing"))
            continue
        report.compared += 1
        for k, a, b in compare(r, now):
            report.differences.append((r.get("index"), r["variant"], r["start"], r["seed"], k, a, b))
    return report


def _success(doc: dict):
    crit = (doc.get("montecarlo") or {}).get("criteria")
    if not crit:
        return None
    return (crit["pose_tolerance"], crit["pose_tolerance"], crit["theta_dot_tolerance"])


def recover(folder, argv=None) -> dict:
    """Write results.json, results.csv and metrics.md into ``folder`` from its journal; returns ``{name: path}``.

    The rows are the journal's, unchanged; results.json records ``run.recovered_from`` and (as for any
    stopped run) ``run.interrupted``. ``ValueError`` if the folder has no journal or already has a results.json.
    """
    from pf_gym.bench.run.runner import RunResult

    folder = Path(folder)
    if (folder / "results.json").exists():
        raise ValueError(f"{str(folder)!r} already holds a results.json: nothing to recover")
    j = journal.find(folder)
    if j is None:
        raise ValueError(
            f"{str(folder)!r} has no {journal.FILE}: not the folder of a run that stopped before writing its results"
        )
    doc = journal.read(j)
    sc, skipped, _ = scenario_of(doc, record_every=None)
    if sc is None:
        raise ValueError(f"{str(folder)!r}: no variant of the run can be re-created: {skipped}")
    run = doc["run"]
    res = RunResult(
        sc,
        [r for r in doc["rows"] if r["variant"] not in skipped],
        interrupted=True,
        workers=int(run.get("workers", 1)),
        backend=run.get("backend", "process"),
        controllers={k: v["controller"] for k, v in doc.get("resolved", {}).items()},
        chunks=run["chunks"],
    )
    extra = {"recovered_from": journal.FILE, **({"montecarlo": doc["montecarlo"]} if "montecarlo" in doc else {})}
    return save_run(res, folder, figures=False, argv=argv, extra=extra)
