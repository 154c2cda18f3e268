"""Saving a run: episodes.parquet / results.json / results.csv / metrics.md / claims / trajectories / figures.

The episodes are the table ``episodes.parquet`` (:mod:`pf_gym.bench.run.table`: one row per episode, one column
per metric, units and frame invariance in its schema); ``results.json`` is the run's header and names the table
(``"table"``). A small run (at most :data:`SMALL_RUN` episodes) also keeps its rows in ``results.json``
(``"rows"``), ``results.csv`` and the episodes section of ``metrics.md``, to be read by eye; ``json_rows`` of
:func:`save_run` forces the JSON rows on or off.

``results.json`` holds everything needed to re-run any row and to check that
it was re-run faithfully (:mod:`pf_gym.bench.run.rerun`): the scenario as plain
data (:func:`pf_gym.bench.run.provenance.scenario_record`), per variant the env with
every keyword resolved and the controller's provenance (exact spec, resolved
parameters, the sha256 of its file or module and the package version), the
seeds, the pf_gym version and git commit, and ``"metrics"``: unit, frame
invariance and meaning of every numeric column of the rows
(:mod:`pf_gym.bench.run.results`). Writing never fails on a user's object:
what cannot be re-created is recorded by description and marked not
re-runnable, and every file is written.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

from pf_gym.bench.run import files as io
from pf_gym.bench.run import journal, signals
from pf_gym.bench.run import provenance as prov
from pf_gym.bench.run import table as tables
from pf_gym.bench.run.columns import INFO, INVARIANT, TIMING_COLUMNS, metric_info  # noqa: F401 - also read from here
from pf_gym.bench.run.provenance import run_header
from pf_gym.stats import aggregate


def chunk_facts(chunks) -> dict:
    """``chunks`` (the run's delivered chunks, :meth:`pf_gym.bench.run.backends.Chunk.record`), their retries and failures,
    and the throughput: episodes per second of a worker's wall and CPU time (summed over the chunks)."""
    if not chunks:
        return {}
    n = sum(c["episodes"] for c in chunks if not c.get("error"))
    wall = sum(c["wall_s"] or 0.0 for c in chunks if not c.get("error"))
    cpu = sum(c["cpu_s"] or 0.0 for c in chunks if not c.get("error"))
    return {
        "chunks": chunks,
        "retried_chunks": sum(c["attempts"] > 1 for c in chunks),
        "failed_chunks": sum(bool(c.get("error")) for c in chunks),
        "throughput": {
            "episodes": n,
            "worker_wall_s": wall,
            "worker_cpu_s": cpu,
            "episodes_per_worker_s": n / wall if wall > 0 else None,
            "episodes_per_cpu_s": n / cpu if cpu > 0 else None,
        },
    }


def figure_writers(scenario) -> tuple:
    """The figures of a run of ``scenario``: those a study section of the file offers (a registered section's
    ``figures`` hook: the paper's studies draw their Fig. 1 / Fig. 2 analogs), else the harness's comparison figure."""
    from pf_gym.bench.run.scenario import SECTIONS

    for key in scenario.sections:
        hook = getattr(SECTIONS.get(key), "figures", None)
        if hook is not None:
            return (hook,)
    return (comparison_writer,)


def comparison_writer(result, out) -> dict:
    """The harness's figure of a run: every variant's path, θ̇, d⊥ and errors (``figures/comparison.png``)."""
    from pf_gym.bench.run.plotting import comparison_figure

    return {
        f"figures/{p.name}": p for p in comparison_figure(result, Path(out) / "figures", name="comparison.png", quaternions=False)
    }


def error_summary(rows: list) -> list[dict]:
    """The episodes that raised, grouped: ``[{"variant", "failure", "episodes": [index, ...]}]``."""
    groups: dict = {}
    for r in rows:
        if r.get("status") == "error":
            key = (r.get("variant"), (r.get("failure") or "").splitlines()[0] if r.get("failure") else "")
            groups.setdefault(key, []).append(r.get("index"))
    return [{"variant": v, "failure": f, "episodes": idx} for (v, f), idx in groups.items()]


#: runs of at most this many episodes also keep their rows in results.json and results.csv (module docstring)
SMALL_RUN = 2000


def save_run(
    result, out_dir, *, figures: bool = True, writers=(), argv=None, extra: dict | None = None, json_rows: bool | None = None
) -> dict:
    """Write the run's files into ``out_dir``; returns ``{name: path}``.

    ``episodes.parquet``, ``results.json`` (with ``extra`` merged into it),
    ``metrics.md`` and the trajectories; ``results.csv`` and the rows in
    ``results.json`` when ``json_rows`` (``None``: when the run has at most
    :data:`SMALL_RUN` episodes); with ``figures`` the harness's
    comparison figure. A study adds its own files with ``writers``: callables
    ``writer(result, out_dir) -> {name: path}``, called in order after the
    harness's files are written (the paper's claims and figures,
    :func:`pf_gym.bench.paper.files.paper_writers`). A writer that raises
    costs a warning, never the results. A stop signal (Ctrl-C, SIGTERM,
    SIGHUP) that arrives meanwhile is held until every file is written
    (:func:`pf_gym.bench.run.signals.deferred`).
    """
    with signals.deferred():
        return _save_run(result, out_dir, figures=figures, writers=writers, argv=argv, extra=extra, json_rows=json_rows)


def _save_run(result, out_dir, *, figures, writers, argv, extra, json_rows) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    paths = {}
    rows = result.rows
    small = len(rows) <= SMALL_RUN if json_rows is None else bool(json_rows)
    table = _journaled_table(result, rows)
    if table is None:
        table = tables.to_table(rows)  # the metric list from the columns' types: one pass over the rows, not one per column
    metrics = tables.metrics(table)
    paths[tables.FILE] = tables.write_table(out / tables.FILE, table)
    if small:
        paths["results.csv"] = io.write_csv(out / "results.csv", rows)
    provenance = dict(getattr(result, "controllers", {}) or {})
    head = run_header(sc, provenance, argv)
    resolved = head["resolved"]
    doc = {
        **head,
        "run": {
            "wall_time_s": result.wall_time,
            "workers": result.workers,
            "backend": result.backend,
            "interrupted": result.interrupted,
            "episodes": len(rows),
            "failed": sum(bool(r.get("failed")) for r in rows),
            "errors": sum(r.get("status") == "error" for r in rows),
            **chunk_facts(getattr(result, "chunks", None)),
        },
        "not_rerunnable": prov.not_rerunnable({"scenario": head["scenario"], "resolved": resolved}),
        "errors": error_summary(rows),
        "metrics": metrics,
        "aggregate": aggregate(rows),
        "table": {"file": tables.FILE, "format": tables.FORMAT, "rows": len(rows)},
        **({"rows": rows} if small else {}),
        "rerun": "pf-gym rerun results.json [--index K] re-runs the episodes and compares every number; "
        "or: env = gym.make('pf_gym/PoseFollowing-v0', **resolved[variant]['env']); env.reset(seed=row['seed'], options=start options)",
    }
    if extra:
        doc.update(extra)
    paths["results.json"] = write_results_json(out / "results.json", doc)
    paths["metrics.md"] = io.atomic_write_text(out / "metrics.md", metrics_markdown(result))
    if result.trajectories:
        paths["trajectories.npz"] = io.write_trajectories(out / "trajectories.npz", result.trajectories)
    if figures and result.trajectories:
        writers = (*figure_writers(result.scenario), *writers)
    paths.update(run_writers(writers, result, out))
    jpath = getattr(result, "journal", None)  # episodes.parquet now holds the journal's rows (pf_gym.bench.run.journal)
    if jpath is not None and Path(jpath).parent.resolve() == out.resolve():
        journal.remove(jpath)
    return paths


def run_writers(writers, result, out_dir) -> dict:
    """Call each ``writer(result, out_dir) -> {name: path}`` in turn; one that raises costs a warning naming it,
    never the results (e.g. a user's reference the figures cannot draw). The files they wrote, merged."""
    paths: dict = {}
    for writer in writers:
        try:
            paths.update(writer(result, out_dir))
        except Exception as e:  # noqa: BLE001 - see the docstring
            warnings.warn(f"{getattr(writer, '__name__', 'a writer')}: files not written: {type(e).__name__}: {e}", stacklevel=3)
    return paths


#: a JSON array of integers laid out one per line (json.dumps(indent=2)); a raw newline is never inside a JSON string
_INT_ARRAY = re.compile(r"\[\s*-?\d+(?:,\s*-?\d+)*\s*\]")


def _one_line(m) -> str:
    text = m.group(0)
    if "\n" not in text:
        return text
    return "[" + ", ".join(x.strip() for x in text[1:-1].split(",")) + "]"


def write_results_json(path, doc: dict) -> Path:
    """``results.json``: indented JSON, an array of integers (the seeds: one per episode) on one line."""
    import json

    text = json.dumps(io.jsonable(doc), indent=2, ensure_ascii=False) + "\n"
    return io.atomic_write_text(path, _INT_ARRAY.sub(_one_line, text))


def _journaled_table(result, rows: list):
    """The run's table from the columns its journal converted chunk by chunk while it ran
    (:func:`pf_gym.bench.run.journal.table_of`), or ``None``: then the rows are converted here."""
    jpath = getattr(result, "journal", None)
    if jpath is None:
        return None
    return journal.table_of(jpath, rows)


# ----------------------------------------------------------------------------------------------------
# The metrics table (terminal and Markdown) of a run.

#: the harness's column sets of the metrics tables: (metric, header, format); a study passes its own as a tuple
COLUMNS = {}
COLUMNS["compare"] = (
    ("int_cartesian_error", "∫‖p−p_d‖dt", "{:.3f}"),
    ("int_attitude_angle", "∫∠(q,q_d)dt", "{:.3f}"),
    ("max_contour_error", "max contour", "{:.3f}"),
    ("rms_lag_error", "rms lag", "{:.3f}"),
    ("int_transverse_distance", "∫d⊥dt", "{:.3f}"),
    ("completion_time", "t_done [s]", "{:.2f}"),
    ("int_force", "∫‖f‖dt", "{:.2f}"),
    ("int_torque", "∫‖τ‖dt", "{:.3f}"),
    ("clip_fraction", "clipped", "{:.3f}"),
    ("score", "score", "{:.2f}"),
)
COLUMNS["generic"] = (
    ("int_position_error", "∫‖p_e‖dt", "{:.3f}"),
    ("int_attitude_error", "∫d_att dt", "{:.3f}"),
    ("max_transverse_distance", "max d⊥", "{:.3f}"),
    ("rms_transverse_distance", "rms d⊥", "{:.3f}"),
    ("theta_dot_error_rms", "rms θ̇−θ_vd", "{:.2g}"),
    ("progress", "progress", "{:.3f}"),
    ("completion_time", "t_done [s]", "{:.2f}"),
    ("int_force", "∫‖f‖dt", "{:.2f}"),
    ("int_torque", "∫‖τ‖dt", "{:.3f}"),
    ("score", "score", "{:.2f}"),
)


def _cell(s: dict, fmt: str) -> str:
    if s["mean"] is None:
        return "—"
    if s["n"] < 2:
        return fmt.format(s["mean"])
    return f"{fmt.format(s['mean'])} ± {fmt.format(s['ci95_high'] - s['mean'])}"


def markdown_table(headers, rows) -> str:
    widths = [max([len(str(h))] + [len(str(r[i])) for r in rows]) for i, h in enumerate(headers)]
    line = lambda cells: "| " + " | ".join(str(c).ljust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    return "\n".join([line(headers), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in rows])


#: per-episode only: a mean of values near ±1 says nothing (the episodes table shows them)
NOT_AGGREGATED = ("final_qe_scalar",)


def columns_of(columns) -> tuple:
    """A column set: a name of :data:`COLUMNS` (``"generic"``, ``"compare"``) or a tuple of ``(metric, header, format)``."""
    if isinstance(columns, str):
        return COLUMNS.get(columns, COLUMNS["generic"])
    return tuple(columns)


def metrics_table(rows: list, columns="generic", labels: dict | None = None) -> str:
    """Aggregate table, one line per variant: value (one episode) or mean ± 95 % CI half-width."""
    cols = [c for c in columns_of(columns) if c[0] not in NOT_AGGREGATED]
    agg = aggregate(rows, [k for k, _, _ in cols])
    labels = labels or {}
    body = []
    for a in agg:
        body.append([labels.get(a["variant"], a["variant"]), a["episodes"], a["failed"]] + [_cell(a[k], f) for k, _, f in cols])
    return markdown_table(["variant", "n", "failed"] + [h for _, h, _ in cols], body)


def episodes_table(rows: list, columns="generic") -> str:
    """One line per episode (variant, start, seed, status and the columns)."""
    cols = columns_of(columns)
    body = []
    for r in rows:
        cells = [
            r["variant"],
            r.get("start", ""),
            r.get("seed", ""),
            r["status"] + (f" ({r['failure']})" if r.get("failure") else ""),
        ]
        for k, _, f in cols:
            v = r.get(k)
            cells.append("—" if v is None else f.format(v))
        body.append(cells)
    return markdown_table(["variant", "start", "seed", "status"] + [h for _, h, _ in cols], body)


def metrics_markdown(result, title: str | None = None, columns="generic") -> str:
    """``metrics.md``: the aggregate table (``columns``), the frame-invariant one, every episode."""
    sc = result.scenario
    labels = {v.name: v.display for v in sc.variants}
    parts = [
        f"# {title or sc.name}",
        "",
        sc.description,
        "",
        "Values: one episode, or mean ± half-width of the 95 % confidence interval (Student t) over episodes.",
        "",
        metrics_table(result.rows, columns, labels),
        "",
        "## Frame-invariant metrics",
        "",
        "The paper's ∫‖p_e‖dt above uses the translation of q̂_e, which depends on where the world origin is; "
        "these do not (pf_gym.bench.run.results).",
        "",
        metrics_table(result.rows, "compare", labels),
        "",
        "## Episodes",
        "",
        episodes_table(result.rows, columns)
        if len(result.rows) <= SMALL_RUN
        else f"{len(result.rows)} episodes: one row each in {tables.FILE} (pf_gym.bench.load_rows, or pandas, polars, DuckDB).",
        "",
    ]
    return "\n".join(parts)


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and v is not None


def metrics_list(rows: list) -> list[dict]:
    """``[{"name", "unit", "invariant", "description"}]`` for every numeric column of ``rows``, in column order.

    A column missing from :data:`INFO` is listed with ``invariant: false``
    (its invariance is not established).
    """
    first = {}  # column -> (first row with a number in it, its place in that row): the order of a pass over the rows
    for k in tables.columns_of(rows):
        i = next((i for i, r in enumerate(rows) if _numeric(r.get(k))), None)
        if i is not None:
            first[k] = (i, list(rows[i]).index(k))
    cols = sorted(first, key=first.get)
    return [metric_info(k) for k in cols]
