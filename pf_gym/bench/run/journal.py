"""The run's journal: every finished chunk's rows written as a Parquet file the moment it arrives.

So a run that is killed outright (SIGKILL, out of memory, a lost machine) keeps every chunk finished before.
Two parts, both in the results folder:

* ``episodes.parts/`` -- one file ``chunk-<id>-<n>.parquet`` per delivered chunk: its rows in index order, in the
  table format of :mod:`pf_gym.bench.run.table` (the format of ``episodes.parquet``, so pandas, polars or DuckDB
  read a crashed run's folder as it is: ``episodes.parts/*.parquet``);
* ``episodes.jsonl`` -- the manifest, one JSON line each. The first line is the header: the format
  (:data:`FORMAT`), what :func:`pf_gym.bench.run.provenance.run_header` records in results.json (provenance,
  scenario, resolved variants, seeds), the success criterion, the backend and the planned episode count. Each
  further line is ``{"chunk", "variant", "attempts", "error", "partial", "part", "episodes", ...}``: the chunk's
  facts and the name of its part file, appended (flushed and synced) only after that file is on disk under
  its final name, under a held stop signal. A part that no line names (the run died between the two) is
  ignored, and so is a last line cut by the crash.

:func:`pf_gym.bench.run.results.save_run` writes the usual files and then removes the journal (:func:`remove`;
episodes.parquet holds the same rows). A folder with a journal and no results.json is a run that did not end:
:func:`read` gives its rows as a results.json document (``run.crashed`` set), which ``pf-gym rerun`` re-runs
and compares, and ``pf-gym rerun FOLDER --recover`` writes the usual files from it.

Reading a journal back validates it (:func:`read`): a manifest that is not UTF-8, a line that is not a JSON object,
another format version, a header or chunk field of the wrong type, a part file that is missing, cut or edited (its
row count against the manifest's ``rows_written``, the labels of its rows) are each a ``ValueError`` naming the file
and the field -- ``pf-gym rerun`` turns it into exit status 2, never a traceback. Only a last line cut by the crash
is passed over (it is the line being written when the run died).

While the run goes, the journal also keeps the chunks' tables in memory, so that :func:`pf_gym.bench.run.results.save_run`
writes ``episodes.parquet`` from those columns (:func:`table_of`) instead of converting every row again.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from pf_gym.bench.run import files as io
from pf_gym.bench.run import signals
from pf_gym.bench.run import table as tables
from pf_gym.bench.run.columns import ROW_FIELDS
from pf_gym.bench.run.table import check_doc

FILE = "episodes.jsonl"
#: the folder of the chunks' Parquet files, next to :data:`FILE`
PARTS = "episodes.parts"
FORMAT = "pf_gym episodes journal 2"
#: the words every version of the format starts with (to tell another version from another file)
FORMAT_NAME = "pf_gym episodes journal"

#: journal path -> [(chunk table, its row dicts)]: the columns of the recent journals' chunks (:func:`table_of`)
_TABLES: dict = {}
#: journals whose chunk tables are kept at once (a loop of runs that are never saved holds no more)
KEEP = 2


def _row(r: dict) -> dict:
    return io.jsonable({k: v for k, v in r.items() if k != "trajectory"})


class Journal:
    """An open journal (module docstring): :meth:`append` one delivered chunk, :meth:`close` at the end."""

    def __init__(self, path, header: dict):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.parts = self.path.parent / PARTS
        self.parts.mkdir(exist_ok=True)
        self.count = 0
        self.key = str(self.path.resolve())
        _TABLES.pop(self.key, None)
        while len(_TABLES) >= KEEP:
            _TABLES.pop(next(iter(_TABLES)))
        self.written = _TABLES[self.key] = []
        self.f = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 - open for the whole run
        self._write({"format": FORMAT, "parts": PARTS, **io.jsonable(header)})

    def _write(self, doc: dict) -> None:
        line = json.dumps(doc, ensure_ascii=False) + "\n"
        with signals.deferred():
            self.f.write(line)
            self.f.flush()
            os.fsync(self.f.fileno())

    def append(self, chunk) -> None:
        """The chunk's rows in index order as a part file, then one manifest line naming it (module docstring)."""
        items = sorted(chunk.rows, key=lambda x: x[0])
        rows = [r for _, r in items]  # to_table stores them as results.json would (NaN as null, lists as JSON)
        self.count += 1
        name = f"chunk-{chunk.task.get('id')}-{self.count}.parquet"
        table = tables.to_table(rows)
        with signals.deferred():
            tables.write_table(self.parts / name, table, dictionary=False)
            self._write({**chunk.record(), "chunk": chunk.task.get("id"), "part": name, "rows_written": len(rows)})
        self.written.append((table, rows))

    def close(self) -> None:
        if not self.f.closed:
            self.f.close()


def remove(path) -> None:
    """Delete the journal at ``path`` (its manifest and its parts folder)."""
    path = Path(path)
    _TABLES.pop(str(path.resolve()), None)
    path.unlink(missing_ok=True)
    shutil.rmtree(path.parent / PARTS, ignore_errors=True)


#: rows of the run compared value by value with the chunks' tables before :func:`table_of` trusts them
CHECKED_ROWS = 64


def table_of(path, rows: list):
    """The run's episodes table from the chunks the journal at ``path`` wrote in this process, or ``None``.

    Given only when those chunks hold exactly ``rows`` -- the very row objects, as many, in index order, each with
    the fields it had when journaled, and :data:`CHECKED_ROWS` rows spread over the run equal to the table's value by
    value -- and their columns combine (:func:`pf_gym.bench.run.table.combine`). Then no row is converted again:
    what the journal converted chunk by chunk while the run went is concatenated and sorted by index. Taken once.
    """
    import numpy as np

    entry = _TABLES.pop(str(Path(path).resolve()), None)
    if not entry or sum(len(rs) for _, rs in entry) != len(rows):
        return None
    objs = [r for _, rs in entry for r in rs]
    index = np.concatenate([t.column("index").to_numpy() for t, _ in entry]) if rows else np.zeros(0, int)
    order = np.argsort(index, kind="stable")
    if index.size and np.any(np.diff(index[order]) <= 0):
        return None
    if not all(a is objs[k] for a, k in zip(rows, order.tolist())):
        return None
    table = tables.combine([t for t, _ in entry])
    if table is None:
        return None
    if np.any(order != np.arange(order.size)):
        table = table.take(order)
    ncols = len([n for n in table.column_names if n != tables.ABSENT])
    if any(len(r) - ("trajectory" in r) > ncols for r in rows):
        return None  # a field added after the chunk was journaled
    probe = np.unique(np.linspace(0, len(rows) - 1, min(CHECKED_ROWS, len(rows))).astype(int)).tolist()
    if tables.table_rows(table.take(probe)) != [_row(rows[k]) for k in probe]:
        return None
    return table


def find(folder) -> Path | None:
    """The journal of a results folder, or ``None``."""
    p = Path(folder) / FILE
    return p if p.is_file() else None


def _lines(path: Path) -> list[dict]:
    """The manifest's lines as JSON objects (a last line cut by the crash left out); ``ValueError`` naming the line."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ValueError(f"cannot read {str(path)!r}: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise ValueError(f"{str(path)!r} is not UTF-8 text (line {line}, byte {e.start}): not a pf_gym journal") from None
    lines = text.splitlines()
    docs = []
    for k, line in enumerate(lines):
        try:
            doc = json.loads(line)
        except json.JSONDecodeError:
            if k == len(lines) - 1 and k > 0 and not text.endswith("\n"):  # the line being written when the run died
                break
            raise ValueError(f"{str(path)}: line {k + 1} is not JSON (truncated or edited?)") from None
        if not isinstance(doc, dict):
            raise ValueError(f"{str(path)}: line {k + 1} must be a JSON object, got {type(doc).__name__}")
        docs.append(doc)
    return docs


def _check_header(head: dict, where: str) -> None:
    fmt = head.get("format")
    if fmt != FORMAT:
        if isinstance(fmt, str) and fmt.startswith(FORMAT_NAME):
            raise ValueError(f"{where}: format {fmt!r} is another version of the journal; this pf_gym reads {FORMAT!r}")
        raise ValueError(f"{where} is not a pf_gym journal (its first line has no format {FORMAT!r})")
    for key, kind in (("scenario", dict), ("resolved", dict), ("run", dict), ("provenance", dict), ("seeds", list)):
        if key in head and not isinstance(head[key], kind):
            raise ValueError(
                f"{where}: header.{key} must be a JSON {'object' if kind is dict else 'array'}, got {_kind(head[key])}"
            )
    if not isinstance(head.get("scenario"), dict):
        raise ValueError(f"{where}: the header has no 'scenario' object: not a journal pf_gym can re-run")
    for name, v in head.get("resolved", {}).items():
        if not isinstance(v, dict) or not isinstance(v.get("controller"), dict):
            raise ValueError(f"{where}: header.resolved.{name} must be an object with a 'controller' object")
    success = head.get("success")
    if success is not None and not (
        isinstance(success, list) and len(success) == 3 and all(_number(x) and x > 0 for x in success)
    ):
        raise ValueError(f"{where}: header.success must be null or 3 positive numbers (the tolerances), got {success!r}")
    if not isinstance(head.get("parts", PARTS), str):
        raise ValueError(f"{where}: header.parts must be a string (the folder {PARTS!r}), got {_kind(head['parts'])}")


#: the facts of a manifest's chunk line and their types (``None`` allowed where the second entry says so)
CHUNK_FIELDS = {"part": (str, False), "rows_written": (int, False), "episodes": (int, False), "attempts": (int, False)}


def _check_chunk(c: dict, where: str) -> None:
    for key, (kind, nullable) in CHUNK_FIELDS.items():
        v = c.get(key)
        if (v is None and not nullable) or (v is not None and (isinstance(v, bool) or not isinstance(v, kind))):
            want = "a string" if kind is str else "an integer"
            raise ValueError(f"{where}: {key} must be {want}, got {v!r}")
    if Path(c["part"]).name != c["part"] or not c["part"].endswith(".parquet"):
        raise ValueError(f"{where}: part must name a .parquet file in {PARTS}/, got {c['part']!r}")
    if c["rows_written"] < 0:
        raise ValueError(f"{where}: rows_written must be >= 0, got {c['rows_written']!r}")
    for key in ("error", "worker"):
        if c.get(key) is not None and not isinstance(c[key], str):
            raise ValueError(f"{where}: {key} must be null or a string, got {c[key]!r}")
    for key in ("wall_s", "cpu_s"):
        if c.get(key) is not None and not _number(c[key]):
            raise ValueError(f"{where}: {key} must be null or a number, got {c[key]!r}")


def _check_rows(rows: list, where: str) -> None:
    for i, r in enumerate(rows):
        for k, kind in ROW_FIELDS.items():
            v = r.get(k)
            if isinstance(v, bool) or not isinstance(v, kind):
                raise ValueError(f"{where}: rows[{i}].{k} must be {'an integer' if kind is int else 'a string'}, got {v!r}")


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _kind(x) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(x), type(x).__name__
    )


def read(path) -> dict:
    """A journal as a results.json document: the header's records, the rows by index, ``run`` facts.

    ``ValueError`` naming the file and the field when the journal is not one this pf_gym wrote and can read (module
    docstring). A row index met twice keeps the first (never happens in a journal pf_gym wrote: each chunk is
    delivered once).
    """
    path = Path(path)
    if path.is_dir():
        path = path / FILE
    docs = _lines(path)
    if not docs:
        raise ValueError(f"{str(path)!r} is empty: not a pf_gym journal (its first line has no format {FORMAT!r})")
    head, chunks = docs[0], docs[1:]
    _check_header(head, str(path))
    parts = path.parent / PARTS
    rows: dict = {}
    for k, c in enumerate(chunks):
        _check_chunk(c, f"{str(path)}: line {k + 2}")
        part = parts / c["part"]
        got = tables.read_rows(part)
        if len(got) != c["rows_written"]:
            raise ValueError(
                f"{str(part)!r}: {len(got)} rows, but line {k + 2} of {str(path)!r} says rows_written {c['rows_written']} "
                "(a part cut or edited)"
            )
        _check_rows(got, repr(str(part)))
        for r in got:
            rows.setdefault(r["index"], r)
    doc = {k: v for k, v in head.items() if k not in ("format", "parts", "success", "run")}
    doc["rows"] = [rows[i] for i in sorted(rows)]
    doc["run"] = {
        **head.get("run", {}),
        "interrupted": True,
        "crashed": True,
        "episodes": len(rows),
        "chunks": [{k: v for k, v in c.items() if k not in ("part", "rows_written")} for c in chunks],
    }
    if head.get("success"):
        pos, _, td = head["success"]
        doc["montecarlo"] = {"criteria": {"pose_tolerance": pos, "theta_dot_tolerance": td, "before": "theta_f"}}
    check_doc(doc, str(path))  # the scenario's variants, and every row's variant among them
    return doc


def load_rows(out) -> list[dict]:
    """The per-episode rows of a run (as dicts, in index order), given its results folder or a file in it.

    ``out``: a results folder, its ``results.json``, its ``episodes.parquet``; a folder whose run stopped before
    saving (only its journal) gives the journal's rows. ``ValueError`` naming the
    path when there are no rows to read there.
    """
    p = Path(out)
    if p.is_dir():
        if (p / tables.FILE).is_file():
            return tables.read_rows(p / tables.FILE)
        if (p / "results.json").is_file():
            return tables.load_document(p / "results.json")["rows"]
        if find(p) is not None:
            return read(p)["rows"]
        raise ValueError(f"{str(p)!r} holds no {tables.FILE}, results.json or journal: not a pf_gym results folder")
    if p.suffix == ".parquet":
        return tables.read_rows(p)
    if p.name == FILE:
        return read(p)["rows"]
    return tables.load_document(p)["rows"]
