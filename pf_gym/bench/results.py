"""Saving a run: results.csv / results.json / metrics.md / claims / trajectories / figures.

``results.json`` holds everything needed to re-run any row and to check that
it was re-run faithfully (:mod:`pf_gym.bench.rerun`): the scenario as plain
data (:func:`pf_gym.bench.record.scenario_record`), per variant the env with
every keyword resolved and the controller's provenance (exact spec, resolved
parameters, the sha256 of its file or module and the package version), the
seeds, the pf_gym version and git commit, and ``"metrics"``: unit, frame
invariance and meaning of every numeric column of the rows
(:mod:`pf_gym.bench.metric_info`). Writing never fails on a user's object:
what cannot be re-created is recorded by description and marked not
re-runnable, and every file is written.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from pf_gym.bench import io, signals
from pf_gym.bench import record as R
from pf_gym.bench.claims import claims_markdown
from pf_gym.bench.metric_info import metrics_list
from pf_gym.bench.record import run_header
from pf_gym.bench.report import metrics_markdown
from pf_gym.stats import aggregate


def chunk_facts(chunks) -> dict:
    """``chunks`` (the run's delivered chunks, :meth:`pf_gym.bench.backends.Chunk.record`), their retries and failures,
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


def error_summary(rows: list) -> list[dict]:
    """The episodes that raised, grouped: ``[{"variant", "failure", "episodes": [index, ...]}]``."""
    groups: dict = {}
    for r in rows:
        if r.get("status") == "error":
            key = (r.get("variant"), (r.get("failure") or "").splitlines()[0] if r.get("failure") else "")
            groups.setdefault(key, []).append(r.get("index"))
    return [{"variant": v, "failure": f, "episodes": idx} for (v, f), idx in groups.items()]


def save_run(result, out_dir, *, claims=None, figures: bool = True, argv=None, extra: dict | None = None) -> dict:
    """Write the run's files into ``out_dir``; returns ``{name: path}``.

    A stop signal (Ctrl-C, SIGTERM, SIGHUP) that arrives meanwhile is held
    until every file is written (:func:`pf_gym.bench.signals.deferred`).
    """
    with signals.deferred():
        return _save_run(result, out_dir, claims=claims, figures=figures, argv=argv, extra=extra)


def _save_run(result, out_dir, *, claims, figures, argv, extra) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    paths = {}
    rows = result.rows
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
        "not_rerunnable": R.not_rerunnable({"scenario": head["scenario"], "resolved": resolved}),
        "errors": error_summary(rows),
        "metrics": metrics_list(rows),
        "aggregate": aggregate(rows),
        "rows": rows,
        "rerun": "pf-gym rerun results.json [--index K] re-runs the episodes and compares every number; "
        "or: env = gym.make('pf_gym/PoseFollowing-v0', **resolved[variant]['env']); env.reset(seed=row['seed'], options=start options)",
    }
    if claims is not None:
        doc["claims"] = claims
    if extra:
        doc.update(extra)
    paths["results.json"] = io.write_json(out / "results.json", doc)
    paths["metrics.md"] = io.atomic_write_text(out / "metrics.md", metrics_markdown(result))
    if claims:
        paths["claims.md"] = io.atomic_write_text(out / "claims.md", "# Claims check\n\n" + claims_markdown(claims) + "\n")
        paths["claims.json"] = io.write_json(out / "claims.json", claims)
    if result.trajectories:
        paths["trajectories.npz"] = io.write_trajectories(out / "trajectories.npz", result.trajectories)
    if figures and result.trajectories:
        from pf_gym.bench.figures import make_figures

        try:
            for p in make_figures(result, out):
                paths[f"figures/{p.name}"] = p
        except Exception as e:  # a figure must not cost the results (e.g. a user's reference the figures cannot draw)
            warnings.warn(f"figures not written: {type(e).__name__}: {e}", stacklevel=2)
    journal = getattr(result, "journal", None)  # results.json now holds the journal's rows (pf_gym.bench.journal)
    if journal is not None and Path(journal).parent.resolve() == out.resolve():
        Path(journal).unlink(missing_ok=True)
    return paths
