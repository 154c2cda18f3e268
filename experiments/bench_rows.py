"""The episodes table at scale: bytes per episode on disk, seconds to write 10⁶ rows, seconds for the basin map.

Synthetic rows shaped like ``pf-gym montecarlo``'s (:func:`pf_gym.bench.speed.storage.synthetic_rows`: its labels,
``start_*`` and every metric a montecarlo row carries, random full-precision floats: the hard case for compression),
written the two ways a run can write them:

* from the rows alone: every dict converted at the end (:func:`pf_gym.bench.run.table.to_table`), then Parquet;
* the way a CLI run does: the journal converts and writes each chunk as it arrives
  (:class:`pf_gym.bench.run.journal.Journal`, chunks of 1000 rows), and at the end ``save_run`` concatenates the
  chunks' columns (:func:`pf_gym.bench.run.journal.table_of`) and writes ``episodes.parquet``.

Then optionally a real montecarlo run's folder (``--real OUT``): its ``episodes.parquet`` as stored and as today's
code writes it, the run's files against the same run in the format before the table (results.json holding every row),
and the basin map from its rows.

    PYTHONPATH=$PWD NUMBA_NUM_THREADS=1 taskset -c 0 python experiments/bench_rows.py --rows 1000000
    PYTHONPATH=$PWD NUMBA_NUM_THREADS=1 taskset -c 0 python experiments/bench_rows.py --rows 100000 --real runs/mc20k

Prints one line per measure; ``taskset -c 0`` for "one core".
"""

from __future__ import annotations

import argparse
import io
import json
import os
import tempfile
import time
from pathlib import Path


def cpu() -> float:
    return time.process_time()


def measure_from_rows(rows: list, folder: Path, label: str) -> None:
    from pf_gym.bench.run import table as T

    n = len(rows)
    T.to_table(rows[:2000])  # imports pyarrow, first conversion (not counted)
    t0, c0 = time.perf_counter(), cpu()
    tab = T.to_table(rows)
    c1 = cpu()
    path = T.write_table(folder / T.FILE, tab)
    t2, c2 = time.perf_counter(), cpu()
    size = path.stat().st_size
    print(f"{label}: {n} rows x {tab.num_columns} columns; on disk {size / n:.1f} bytes/episode (target <= 200)")
    print(
        f"{label}, from the rows alone: {c2 - c0:.2f} s CPU, {t2 - t0:.2f} s wall "
        f"(dicts -> arrow {c1 - c0:.2f} s, Parquet {c2 - c1:.2f} s); {(c2 - c0) / n * 1e6:.2f} us CPU/row"
    )
    float32_size(tab, label)
    js = json.dumps(rows[: min(n, 20000)], indent=2)
    print(f"{label}: the same rows as results.json's indented JSON: {len(js) / min(n, 20000):.0f} bytes/episode")


def measure_journal(rows: list, folder: Path, label: str, chunk: int = 1000) -> None:
    from pf_gym.bench.run import journal as J
    from pf_gym.bench.run import table as T
    from pf_gym.bench.speed.storage import SyntheticChunk

    n = len(rows)
    t0, c0 = time.perf_counter(), cpu()
    log = J.Journal(folder / J.FILE, {})
    for k, lo in enumerate(range(0, n, chunk)):
        log.append(SyntheticChunk(k, rows[lo : lo + chunk]))
    log.close()
    t1, c1 = time.perf_counter(), cpu()
    tab = J.table_of(folder / J.FILE, rows)
    c2 = cpu()
    path = T.write_table(folder / "journaled.parquet", tab)
    t3, c3 = time.perf_counter(), cpu()
    print(
        f"{label}, journal while running: {c1 - c0:.2f} s CPU, {t1 - t0:.2f} s wall for {n // chunk} chunks "
        f"({(c1 - c0) / n * 1e6:.2f} us CPU/row: dicts -> arrow -> part file, synced)"
    )
    print(
        f"{label}, end of run from the journal's columns: {c3 - c1:.2f} s CPU, {t3 - t1:.2f} s wall "
        f"(checks + concatenation {c2 - c1:.2f} s, Parquet {c3 - c2:.2f} s) (target: 10^6 rows <= 5 s on one core); "
        f"{path.stat().st_size / n:.1f} bytes/episode"
    )
    print(f"{label}, head-node CPU in all (journal + end): {(c1 - c0) + (c3 - c1):.2f} s")


def float32_size(tab, label: str) -> None:
    """What the floats would take as float32: not written, since ``pf-gym rerun`` compares every number bit for bit."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pf_gym.bench.run import table as T

    cols = [c.cast(pa.float32()) if pa.types.is_floating(c.type) else c for c in tab.columns]
    t32 = pa.Table.from_arrays(cols, names=tab.column_names)
    buf = io.BytesIO()
    pq.write_table(t32, buf, **T._write_options(t32))
    print(
        f"{label}: the floats as float32 would take {len(buf.getvalue()) / tab.num_rows:.1f} bytes/episode "
        "(not done: rerun compares every number bit for bit)"
    )


def measure_basin(table, label: str, radius: float = 3.0) -> None:
    from pf_gym.bench.montecarlo.basin import bin_map

    if "start_distance" not in table.column_names:
        print(f"{label}: the rows hold no start_distance: the map would draw every start again (about 0.7 ms each)")
        return
    t0, c0 = time.perf_counter(), cpu()
    data = bin_map(table, radius=radius)
    t1, c1 = time.perf_counter(), cpu()
    print(
        f"{label}: basin map of {data['starts']} starts binned in {c1 - c0:.2f} s CPU, {t1 - t0:.2f} s wall "
        "(target: 10^6 starts <= 10 s)"
    )


def measure_real(folder: Path) -> None:
    """A real run's files today against the same run before the table (results.json with every row, indented)."""
    from pf_gym.bench import load_rows
    from pf_gym.bench.run import files as fio
    from pf_gym.bench.run import table as T
    from pf_gym.bench.run.results import write_results_json

    rows = load_rows(folder)
    n = len(rows)
    stored = (folder / T.FILE).stat().st_size
    doc = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    others = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and p.name not in (T.FILE, "results.json"))
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        measure_from_rows(rows, d, "real")
        today = (d / T.FILE).stat().st_size
        header = write_results_json(d / "results.json", doc).read_bytes()  # as save_run writes it today
        old = json.dumps(fio.jsonable({**doc, "rows": rows}), indent=2, ensure_ascii=False) + "\n"  # io.write_json
    new_files = today + len(header) + others
    old_files = len(old.encode()) + others
    print(f"real: {n} rows; {T.FILE} as stored {stored / n:.1f} bytes/episode, as written today {today / n:.1f}")
    print(
        f"real: the run's files {new_files / 1e6:.2f} MB ({new_files / n:.0f} bytes/episode: the table, results.json "
        f"{len(header) / 1e3:.0f} kB, the rest {others / 1e3:.0f} kB); before the table (every row in "
        f"results.json) {old_files / 1e6:.2f} MB ({old_files / n:.0f} bytes/episode): {old_files / new_files:.1f}x smaller "
        "(target >= 10x)"
    )
    print(f"real: against the issue's 2.9 kB/episode of results.json: {2900 * n / new_files:.1f}x smaller")
    measure_basin(T.read_table(folder / T.FILE), "real")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--real", type=Path, help="a montecarlo results folder to measure too")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} CPUs; affinity {sorted(os.sched_getaffinity(0))}")
    from pf_gym.bench.run import table as T
    from pf_gym.bench.speed.storage import synthetic_rows

    if args.rows:
        t0 = time.perf_counter()
        rows = synthetic_rows(args.rows)
        print(f"synthetic: {args.rows} rows made in {time.perf_counter() - t0:.2f} s (not counted)")
        with tempfile.TemporaryDirectory() as d:
            measure_from_rows(rows, Path(d), "synthetic")
            measure_journal(rows, Path(d), "synthetic")
            measure_basin(T.read_table(Path(d) / T.FILE), "synthetic")
        del rows
    if args.real:
        measure_real(args.real)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min) at the end")


if __name__ == "__main__":
    main()
