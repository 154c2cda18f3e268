"""The episodes table at scale (rows of ``pf-gym speed``): bytes per episode on disk and seconds to write 10⁶ rows.

Synthetic rows shaped like ``pf-gym montecarlo``'s (its labels, ``start_*`` and every metric of
:data:`pf_gym.bench.run.results.INFO` a montecarlo row carries; the windowed metrics null as without disturbances;
every other float random to full precision: the hard case for compression, as no real run is). Timed the way a run
writes them (:mod:`pf_gym.bench.run.journal`, :func:`pf_gym.bench.run.results.save_run`):

* **while the run goes**: each delivered chunk of :data:`CHUNK` row dicts converted to columns and written as its
  part file (:meth:`Journal.append <pf_gym.bench.run.journal.Journal.append>`), CPU µs per row;
* **at the end**: the chunks' columns concatenated and written as ``episodes.parquet``
  (:func:`~pf_gym.bench.run.table.combine`, :func:`~pf_gym.bench.run.table.write_table`), for 10⁶ rows;
* **from rows alone** (no journal: :func:`~pf_gym.bench.run.table.to_table` of every dict at the end).

The 10⁶ rows of the end-of-run write are made as columns (numpy), not as dicts: 10⁶ dicts take about 6 GB and half a
minute to make. ``experiments/bench_rows.py`` times the whole path on real dicts, and a real run's folder.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: rows of the journal's chunks (a process-pool chunk holds about this many at 10⁵ starts)
CHUNK = 1000
#: the targets of the episodes table (issue 26 of the project): (measure, kind, value)
TARGETS = {
    "bytes per episode on disk": 200.0,
    "write 10^6 rows, end of run": 5.0,
    "write 10^6 rows, head-node CPU in all": 5.0,
}
#: columns only the MPC controllers' rows carry
NOT_MONTECARLO = (
    "solve_time_ms_p50",
    "solve_time_ms_p99",
    "solve_time_ms_max",
    "solver_failures",
    "solver_iterations_mean",
    "decisions",
    "input_projections",
    "tube_slack_max",
)
#: metrics null in a montecarlo row (no disturbance window; ``completion_time`` only for an arrival)
NULL_WITHOUT_DISTURBANCE = ("_disturbed", "_window", "_after", "completion_time")


def metric_names() -> list[str]:
    from pf_gym.bench.run.results import INFO

    return [
        k
        for k in INFO
        if k not in ("index", "seed", "failed", "arrived") and not k.startswith("start_") and k not in NOT_MONTECARLO
    ]


def synthetic_rows(n: int, seed: int = 0, first: int = 0) -> list[dict]:
    """``n`` montecarlo-shaped row dicts (module docstring), indices ``first`` … ``first + n − 1``."""
    rng = np.random.default_rng(seed + first)
    metrics = metric_names()
    nulls = {k for k in metrics if any(s in k for s in NULL_WITHOUT_DISTURBANCE)}
    live = [k for k in metrics if k not in nulls]
    values = (rng.random((n, len(live))) * 10.0).tolist()
    start = rng.random((n, 5)).tolist()
    ok = (rng.random(n) < 0.97).tolist()
    rows = []
    for i in range(n):
        s = start[i]
        r = {
            "index": first + i,
            "scenario": "montecarlo",
            "variant": "pose-following",
            "start": "random",
            "seed": 1_000_000 + first + i,
            "status": "converged" if ok[i] else "timeout",
            "failed": not ok[i],
            "arrived": False,
            "failure": None if ok[i] else "timeout",
            "start_theta": s[0],
            "start_position_error": s[1] * 3.0,
            "start_attitude_error": s[2] * math.pi,
            "start_qe_scalar": s[3] * 2.0 - 1.0,
            "start_distance": s[4] * 3.0,
        }
        r.update(zip(live, values[i]))
        r.update(dict.fromkeys(nulls))
        rows.append(r)
    return rows


def synthetic_chunk_tables(n: int, like, seed: int = 0, chunk: int = CHUNK) -> list:
    """``n`` rows as chunk tables of ``chunk`` rows with the schema of ``like`` (a table :func:`to_table` made of
    :func:`synthetic_rows`), built from numpy columns: the same kind of values, no dict per row."""
    import pyarrow as pa

    rng = np.random.default_rng(seed + 1)
    out = []
    for lo in range(0, n, chunk):
        m = min(chunk, n - lo)
        ok = rng.random(m) < 0.97
        cols = []
        for f in like.schema:
            k = f.name
            if k == "index":
                cols.append(pa.array(np.arange(lo, lo + m, dtype=np.int64)))
            elif k == "seed":
                cols.append(pa.array(np.arange(1_000_000 + lo, 1_000_000 + lo + m, dtype=np.int64)))
            elif k == "status":
                cols.append(pa.array(np.where(ok, "converged", "timeout")))
            elif k == "failure":
                cols.append(pa.array(np.where(ok, None, "timeout"), pa.string()))
            elif k == "failed":
                cols.append(pa.array(~ok))
            elif f.type == pa.string():
                cols.append(pa.array([like.column(k)[0].as_py()] * m, pa.string()))
            elif f.type == pa.bool_():
                cols.append(pa.array(np.zeros(m, dtype=bool)))
            elif like.column(k).null_count == like.num_rows:
                cols.append(pa.nulls(m, f.type))
            else:
                cols.append(pa.array(rng.random(m) * 10.0))
        out.append(pa.Table.from_arrays(cols, schema=like.schema))
    return out


@dataclass
class StorageRow:
    measure: str
    value: float
    unit: str
    target: float | None = None
    ok: bool | None = None
    note: str = ""


class SyntheticChunk:
    """What :meth:`pf_gym.bench.run.journal.Journal.append` takes from a delivered chunk."""

    def __init__(self, k: int, rows: list):
        self.task = {"id": k, "variant": "pose-following", "episodes": [r["index"] for r in rows]}
        self.rows = [(r["index"], r) for r in rows]

    def record(self) -> dict:
        return {"id": self.task["id"], "variant": "pose-following", "episodes": len(self.rows), "attempts": 1}


def storage_rows(n: int = 1_000_000, dict_rows: int = 20_000) -> list[StorageRow]:
    """Time the episodes table (module docstring): the journal's per-chunk cost on ``dict_rows`` row dicts, the
    end-of-run write of ``n`` rows, the size on disk, and the same rows as results.json's indented JSON."""
    from pf_gym.bench.run import journal as J
    from pf_gym.bench.run import table as T

    rows = synthetic_rows(dict_rows)
    T.to_table(rows[:10])  # imports pyarrow (not timed)
    out = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        c0 = time.process_time()
        journal = J.Journal(d / J.FILE, {})
        for k, lo in enumerate(range(0, dict_rows, CHUNK)):
            journal.append(SyntheticChunk(k, rows[lo : lo + CHUNK]))
        journal.close()
        per_row = (time.process_time() - c0) / dict_rows
        c0 = time.process_time()
        table = J.table_of(d / J.FILE, rows)
        T.write_table(d / "small.parquet", table)
        end_small = (time.process_time() - c0) / dict_rows
        c0 = time.process_time()
        T.to_table(rows)
        from_rows = (time.process_time() - c0) / dict_rows
        like = table.slice(0, CHUNK)
        js = len(json.dumps(rows, indent=2)) / dict_rows
        del rows, table
        chunks = synthetic_chunk_tables(n, like)
        c0 = time.process_time()
        big = T.combine(chunks)
        path = T.write_table(d / T.FILE, big)
        end = time.process_time() - c0
        size = path.stat().st_size / n
    scale = 1e6
    total = per_row * scale + end * scale / n
    out.append(StorageRow("bytes per episode on disk", size, "B", TARGETS["bytes per episode on disk"]))
    out.append(
        StorageRow("the same rows as indented JSON", js, "B", note=f"{js / size:.1f}x the table (results.json's rows before)")
    )
    out.append(
        StorageRow(
            "journal, per chunk while running",
            per_row * 1e6,
            "us/row",
            note=f"{CHUNK}-row chunks: dicts -> columns -> part file ({per_row * scale:.2f} s per 10^6 rows)",
        )
    )
    out.append(StorageRow("write 10^6 rows, end of run", end * scale / n, "s", TARGETS["write 10^6 rows, end of run"]))
    out.append(
        StorageRow(
            "write 10^6 rows, head-node CPU in all",
            total,
            "s",
            TARGETS["write 10^6 rows, head-node CPU in all"],
            note="the chunks while running plus the end",
        )
    )
    out.append(
        StorageRow(
            "write 10^6 rows from dicts alone",
            (from_rows + end_small) * scale,
            "s",
            note=f"no journal: every dict converted at the end (extrapolated from {dict_rows} rows)",
        )
    )
    for r in out:
        if r.target is not None:
            r.ok = r.value <= r.target
    return out


def excess(value: float, target: float, unit: str) -> str:
    """``ok``, or by how much ``value`` exceeds the upper bound ``target`` (in ``unit``) and the ratio of the two."""
    return "ok" if value <= target else f"MISSED by {value - target:.3g} {unit} ({value / target:.2f}x)"


def print_storage(rows: list[StorageRow], out, n: int) -> None:
    print(f"\nepisodes table (montecarlo-shaped synthetic rows, random full-precision floats; {n} rows written):", file=out)
    for r in rows:
        target = ""
        if r.target is not None:
            target = f"≤ {r.target:g} {r.unit}  " + excess(r.value, r.target, r.unit)
        print(f"  {r.measure:<40} {r.value:>10.2f} {r.unit:<6} {target}{'  ' + r.note if r.note else ''}", file=out)
    print(
        "  basin map of 10^6 starts (target ≤ 10 s): measured by experiments/bench_rows.py (montecarlo's own study)",
        file=out,
    )
