"""The episodes of a run as a columnar table: ``episodes.parquet`` (Apache Parquet, through pyarrow).

One row per episode, one column per field of the harness's rows (the labels ``index``, ``scenario``, ``variant``,
``start``, ``seed``, ``status``, ``failure``, … and every metric), in the rows' first-seen order. Types:

* a column whose values are all ``bool`` -> ``bool``; all integers -> ``int64``; numbers -> ``float64``
  (NaN and ±inf stored as null, as ``results.json`` stores them); text -> ``string``; a column of nothing but
  nulls -> ``float64`` for a metric (:data:`pf_gym.bench.run.columns.INFO`), else ``null``; any other value (a list, a dict) -> ``string`` holding its JSON, with field metadata
  ``encoding: json``;
* a row without a field the table has (an error row has no metrics) lists it in the column ``_absent``
  (``string``: the names joined by ``,``; null for a complete row), so :func:`read_rows` gives back the rows
  exactly as they were written; the column is there only when some row lacks a field.

Metadata: every metric column's field metadata holds ``unit``, ``invariant`` (``"true"``/``"false"``: frame
invariance, :data:`pf_gym.bench.run.columns.INFO`) and ``description``; the schema's metadata key ``pf_gym``
holds ``{"format": FORMAT, "metrics": [...]}`` (the list ``results.json`` carries under ``"metrics"``).

Files are written zstd-compressed, floats with the byte-stream-split encoding (their bytes grouped by
significance, which zstd compresses far better than interleaved doubles), text dictionary-encoded.
:func:`write_table` writes atomically (temporary name, then rename). pandas, polars and DuckDB read the file
directly (``docs/scale-out-data.md``); :func:`read_rows` / :func:`pf_gym.bench.load_rows` (:func:`pf_gym.bench.run.journal.load_rows`) give the rows as dicts.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from operator import itemgetter, methodcaller
from pathlib import Path

import numpy as np

from pf_gym.bench.run.columns import INFO, ROW_FIELDS, metric_info

#: the file of a results folder holding its episodes
FILE = "episodes.parquet"
#: the table format, in the schema metadata (``pf_gym`` key) and in ``results.json``'s ``"table"``
FORMAT = "pf_gym episodes table 1"
#: the column listing the fields a row does not have (module docstring)
ABSENT = "_absent"
META_KEY = b"pf_gym"
COMPRESSION = "zstd"
COMPRESSION_LEVEL = 3


def _pa():
    import pyarrow as pa

    return pa


def _column(pa, values: list):
    """One column as an arrow array, typed by the module docstring's rules; ``(array, is_json)``."""
    import pyarrow.compute as pc

    try:
        arr = pa.array(values, from_pandas=True)  # from_pandas: NaN -> null
    except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
        arr = None
    if arr is not None:
        t = arr.type
        if pa.types.is_floating(t):
            if t != pa.float64():
                arr = arr.cast(pa.float64())
            if arr.null_count < len(arr):
                arr = pc.if_else(pc.is_finite(arr), arr, pa.scalar(None, pa.float64()))
            return arr, False
        if pa.types.is_integer(t):
            return (arr if t == pa.int64() else arr.cast(pa.int64())), False
        if t in (pa.bool_(), pa.string(), pa.null()):
            return arr, False
        if pa.types.is_large_string(t):
            return arr.cast(pa.string()), False
    from pf_gym.bench.run.files import jsonable

    return pa.array([None if v is None else json.dumps(jsonable(v), ensure_ascii=False) for v in values], pa.string()), True


def columns_of(rows: list) -> list[str]:
    """The union of the rows' fields in first-seen order (``trajectory`` left out: ``trajectories.npz`` holds it)."""
    cols: dict = {}
    prev = None
    for r in rows:
        t = tuple(r)
        if t != prev:  # rows of one run mostly share their fields, in one order: a tuple compare of the same strings
            cols.update(dict.fromkeys(t))
            prev = t
    cols.pop("trajectory", None)
    return list(cols)


def _transpose(rows: list, cols: list) -> list:
    """The rows' values column by column; a row holding every column goes through one ``itemgetter`` call."""
    n = len(cols)
    if not n:
        return []
    get = itemgetter(*cols) if n > 1 else (lambda r: (r[cols[0]],))
    tuples = [get(r) if len(r) == n and "trajectory" not in r else tuple(r.get(k) for k in cols) for r in rows]
    return [list(c) for c in zip(*tuples)] if tuples else [[] for _ in cols]


#: rows at the start and at the end of a run (at most; a sixteenth of a smaller one) whose types
#: :func:`_fast_columns` takes for the whole column
SAMPLE = 256


def _fast_columns(pa, rows: list, cols: list):
    """The columns of :func:`to_table` in one conversion of the rows (the dicts themselves) to an arrow struct array,
    or ``None``.

    The types come from :func:`_column` on a sample of the rows; a column null in the sample is a float when
    :data:`~pf_gym.bench.run.columns.INFO` catalogues it (a metric) -- otherwise, or when a value does not fit
    its type, or a column is JSON, ``None`` (the caller converts column by column). The integer and boolean
    columns are checked to hold nothing else, so the types are those of the column-by-column conversion.
    """
    m = min(SAMPLE, max(32, len(rows) // 16))  # a journal's chunk of 1000 rows: 62 at each end
    if len(rows) <= 2 * m or len(cols) < 2:
        return None
    sample = rows[:m] + rows[-m:]
    types = []
    for k, values in zip(cols, _transpose(sample, cols)):
        try:  # the type alone, as _column would give it (no compute call per column)
            t = pa.array(values, from_pandas=True).type
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
            return None
        if pa.types.is_floating(t):
            t = pa.float64()
        elif pa.types.is_integer(t):
            t = pa.int64()
        elif pa.types.is_large_string(t):
            t = pa.string()
        elif t == pa.null() and k in INFO:
            t = pa.float64()
        elif t not in (pa.bool_(), pa.string()):
            return None  # a JSON column (lists, dicts), or a column null in the sample that is not a metric
        types.append(t)
    try:  # arrow reads each dict by the struct's field names: a missing key is null, other keys are left out
        struct = pa.array(rows, type=pa.struct([pa.field(k, t) for k, t in zip(cols, types)]), from_pandas=True)
    except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError, TypeError, ValueError, KeyError):
        return None
    import pyarrow.compute as pc

    out = []
    for k, t, arr in zip(cols, types, struct.flatten()):
        if t in (pa.int64(), pa.bool_()):  # arrow would take 1.5 for an integer (as 1) and True for a float
            want = int if t == pa.int64() else bool
            if not set(map(type, map(methodcaller("get", k), rows))) <= {want, type(None)}:
                return None
        if t == pa.float64() and arr.null_count < len(arr) and _may_hold_inf(arr):
            arr = pc.if_else(pc.is_finite(arr), arr, pa.scalar(None, pa.float64()))
        out.append(arr)
    return out


def _may_hold_inf(arr) -> bool:
    """Whether a float64 array (NaN already null) may hold ±inf: its value buffer read as it is, without a compute
    call per column (a null slot's bytes may be anything: then the exact check runs)."""
    values = np.frombuffer(arr.buffers()[1], dtype=np.float64, count=len(arr) + arr.offset)[arr.offset :]
    return bool(np.isinf(values).any())


def metrics_of(names: list) -> list[dict]:
    """``[{"name", "unit", "invariant", "description"}]`` of the numeric columns ``names``
    (:data:`pf_gym.bench.run.columns.INFO`; a column it does not catalogue is listed with ``invariant: false``)."""
    return [metric_info(k) for k in names]


def to_table(rows: list, metrics: list | None = None):
    """The rows (dicts, as ``RunResult.rows``) as a ``pyarrow.Table`` with the module docstring's schema.

    ``metrics``: the ``[{"name", "unit", "invariant", "description"}]`` list of the run; by default every column
    of a numeric type (``bool``, ``int64``, ``float64``), in column order (:func:`metrics_of`). The list is in the
    schema metadata; :func:`metrics` reads it back.
    """
    pa = _pa()
    cols = columns_of(rows)
    arrays, json_cols = _fast_columns(pa, rows, cols), set()
    if arrays is None:
        arrays = []
        for k, values in zip(cols, _transpose(rows, cols)):
            arr, is_json = _column(pa, values)
            if arr.type == pa.null() and k in INFO:  # a metric null in every row: a float column all the same
                arr = arr.cast(pa.float64())
            arrays.append(arr)
            if is_json:
                json_cols.add(k)
    ncols = len(cols)
    absent = None
    sizes = [len(r) - ("trajectory" in r) for r in rows]
    if any(n != ncols for n in sizes):
        absent = pa.array(
            [None if n == ncols else ",".join(k for k in cols if k not in r) or None for n, r in zip(sizes, rows)], pa.string()
        )
    return _assemble(pa, cols, arrays, json_cols, absent, metrics)


def _assemble(pa, cols: list, arrays: list, json_cols: set, absent, metrics: list | None):
    """The table of :func:`to_table` from its columns: field metadata, the :data:`ABSENT` column, the schema's."""
    if metrics is None:
        numeric = (pa.bool_(), pa.int64(), pa.float64())
        metrics = metrics_of([k for k, a in zip(cols, arrays) if a.type in numeric])
    info = {m["name"]: m for m in metrics}
    fields = []
    for k, arr in zip(cols, arrays):
        meta = {}
        if k in info:
            m = info[k]
            meta = {"unit": m.get("unit") or "", "invariant": "true" if m.get("invariant") else "false"}
            meta["description"] = m.get("description") or ""
        if k in json_cols:
            meta["encoding"] = "json"
        fields.append(pa.field(k, arr.type, metadata=meta or None))
    arrays = list(arrays)
    if absent is not None and absent.null_count < len(absent):
        arrays.append(absent)
        fields.append(pa.field(ABSENT, pa.string()))
    meta = {META_KEY: json.dumps({"format": FORMAT, "metrics": metrics}, ensure_ascii=False).encode("utf-8")}
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))


def combine(chunks: list):
    """The tables of one run's chunks (each made by :func:`to_table`, in the order their rows should come) as one
    table, typed and described as :func:`to_table` of all their rows would be; ``None`` when the chunks' columns
    differ in names, order or kind (a chunk of error rows has no metrics; a JSON column): then convert the rows.

    A column of nothing but nulls in one chunk takes the others' type; integers beside floats become floats (as
    ``to_table`` types a column holding both). No row is copied into Python objects: the columns are concatenated.
    """
    pa = _pa()
    if not chunks:
        return None
    names = [n for n in chunks[0].column_names if n != ABSENT]
    types: dict = {}
    for t in chunks:
        if [n for n in t.column_names if n != ABSENT] != names:
            return None
        for n in names:
            f = t.schema.field(n)
            if (f.metadata or {}).get(b"encoding") == b"json":
                return None
            prev = types.get(n)
            if prev is None or prev == pa.null():
                types[n] = f.type
            elif f.type not in (pa.null(), prev):
                if {prev, f.type} != {pa.int64(), pa.float64()}:
                    return None
                types[n] = pa.float64()

    def pieces(n):
        for t in chunks:
            col = t.column(n)
            yield from (col if col.type == types[n] else col.cast(types[n])).chunks

    arrays = [pa.chunked_array(list(pieces(n)), types[n]) for n in names]
    absent = pa.chunked_array(
        [
            a
            for t in chunks
            for a in (t.column(ABSENT).chunks if ABSENT in t.column_names else [pa.nulls(t.num_rows, pa.string())])
        ],
        pa.string(),
    )
    return _assemble(pa, names, arrays, set(), absent, None)


def metrics(table) -> list[dict]:
    """The metric list in a table's schema metadata (what ``results.json`` holds under ``"metrics"``)."""
    return json.loads((table.schema.metadata or {}).get(META_KEY, b"{}")).get("metrics", [])


#: values at the start of a float column whose distinct count decides its encoding (:func:`_dictionary_pays`)
PROBE = 4096


def _dictionary_pays(col) -> bool:
    """A float column is dictionary-encoded when its dictionary (8 bytes a distinct value) and the bit-packed indices
    take less than the ≈ 7 bytes a full-precision double costs after byte-stream-split and zstd: an episode's duration
    (a whole number of periods), θ̇ at the end, a constant. Judged on the column's first :data:`PROBE` values (a
    count of a whole column of 10⁶ doubles would cost more than writing it); a column that turns out to have more
    distinct values than a dictionary page holds falls back to plain encoding there (Parquet's rule): larger, never
    wrong. Measured by ``experiments/bench_rows.py``."""
    import pyarrow.compute as pc

    head = col.slice(0, PROBE)
    m = len(head) - head.null_count
    if not m:
        return False
    d = pc.count_distinct(head).as_py()
    return 8 * d + m * max(1, math.ceil(math.log2(d + 1))) / 8 < 6 * m


def _write_options(table, dictionary: bool = True) -> dict:
    """Per column: text and few-valued floats dictionary-encoded; other floats byte-stream-split (their bytes grouped
    by significance, which zstd compresses better than interleaved doubles); integers delta-encoded (the index and
    the seeds of a run climb by one: almost nothing on disk)."""
    pa = _pa()
    text = [f.name for f in table.schema if f.type == pa.string()]
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    few = [k for k in floats if dictionary and _dictionary_pays(table.column(k))]
    encoding = {k: "BYTE_STREAM_SPLIT" for k in floats if k not in few}
    encoding.update({f.name: "DELTA_BINARY_PACKED" for f in table.schema if pa.types.is_integer(f.type)})
    return {
        "compression": COMPRESSION,
        "compression_level": COMPRESSION_LEVEL,
        "use_dictionary": text + few or False,
        **({"column_encoding": encoding} if encoding else {}),
        "write_statistics": True,
    }


def write_table(path, table, dictionary: bool = True) -> Path:
    """``table`` as a Parquet file at ``path``, written to a temporary name in its folder and renamed over it.

    ``dictionary=False``: no float column dictionary-encoded (no count of their distinct values: the journal's parts,
    which live until the run is saved)."""
    import pyarrow.parquet as pq

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
    try:
        pq.write_table(table, tmp, **_write_options(table, dictionary))
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError) and not e.filename:
            raise OSError(e.errno, e.strerror, str(path)) from e
        raise
    return path


def write_rows(path, rows: list, metrics: list | None = None) -> Path:
    """:func:`to_table` of ``rows`` written by :func:`write_table`."""
    return write_table(path, to_table(rows, metrics))


def read_table(path, columns: list | None = None):
    """The Parquet file at ``path`` (or the :data:`FILE` of folder ``path``) as a ``pyarrow.Table``.

    ``ValueError`` naming the file when it cannot be read or is not a pf_gym episodes table.
    """
    import pyarrow.parquet as pq

    pa = _pa()
    path = Path(path)
    if path.is_dir():
        path = path / FILE
    try:
        table = pq.read_table(path, columns=columns)
    except (OSError, pa.ArrowException) as e:
        raise ValueError(f"cannot read the episodes table {str(path)!r}: {e}") from None
    meta = table.schema.metadata or {}
    try:
        fmt = json.loads(meta.get(META_KEY, b"{}")).get("format")
    except (ValueError, AttributeError):
        fmt = None
    if fmt != FORMAT:
        raise ValueError(f"{str(path)!r} is not a pf_gym episodes table (no format {FORMAT!r} in its metadata)")
    return table


def table_rows(table) -> list[dict]:
    """The rows of a table written by :func:`to_table`, exactly as they were given (module docstring)."""
    names = [n for n in table.column_names if n != ABSENT]
    cols = {}
    for n in names:
        f = table.schema.field(n)
        vals = table.column(n).to_pylist()
        if (f.metadata or {}).get(b"encoding") == b"json":
            try:
                vals = [None if v is None else json.loads(v) for v in vals]
            except (TypeError, ValueError) as e:
                raise ValueError(f"column {n!r} is marked JSON but holds a value that is not: {e}") from None
        cols[n] = vals
    rows = [dict(zip(names, vs)) for vs in zip(*(cols[n] for n in names))] if names else [{} for _ in range(table.num_rows)]
    if ABSENT in table.column_names:
        if table.schema.field(ABSENT).type != _pa().string():
            raise ValueError(f"column {ABSENT!r} must be text (the names a row lacks), got {table.schema.field(ABSENT).type}")
        for r, a in zip(rows, table.column(ABSENT).to_pylist()):
            if a:
                for k in a.split(","):
                    r.pop(k, None)
    return rows


def read_rows(path) -> list[dict]:
    """The rows of the Parquet file at ``path`` (or of folder ``path``'s :data:`FILE`) as dicts; ``ValueError``
    naming the file and the column when it is not a table :func:`to_table` wrote."""
    path = Path(path)
    table = read_table(path)
    try:
        return table_rows(table)
    except ValueError as e:
        raise ValueError(f"{str(path / FILE if path.is_dir() else path)!r}: {e}") from None


def concat(tables: list):
    """Tables of the same run (the journal's chunks) as one; a column all null in one chunk takes the others' type."""
    pa = _pa()
    return pa.concat_tables(tables, promote_options="default")


# ----------------------------------------------------------------------------------------------------
# Reading a run back: results.json's header plus its rows, from wherever they are.


def load_document(path) -> dict:
    """A results.json document with its ``"rows"``: from the JSON when it holds them, else from the table it names.

    ``path``: a ``results.json`` file. ``ValueError`` naming the file when it cannot be read or parsed.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ValueError(f"cannot read {str(path)!r}: {e}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{str(path)!r} is not UTF-8 text (byte {e.start}): not a pf_gym results file") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{str(path)!r} is not JSON (truncated or edited?): {e}") from None
    if isinstance(doc, dict) and "rows" not in doc and isinstance(doc.get("table"), dict):
        name = doc["table"].get("file")
        if not isinstance(name, str) or Path(name).name != name:
            raise ValueError(f"{str(path)!r}: table.file must be a file name in the same folder, got {name!r}")
        doc["rows"] = read_rows(path.parent / name)
    return doc


def check_doc(doc, where: str = "results.json") -> None:
    """``ValueError`` naming ``where`` and the field unless ``doc`` has the shape of a results.json rerun reads."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: expected a JSON object (a pf_gym results file), got {type(doc).__name__}")
    for key, kind in (("scenario", dict), ("rows", list)):
        if key not in doc:
            raise ValueError(f"{where}: no {key!r}: not a pf_gym results file")
        if not isinstance(doc[key], kind):
            raise ValueError(
                f"{where}: {key!r} must be a JSON {'object' if kind is dict else 'array'}, got {type(doc[key]).__name__}"
            )
    if not isinstance(doc["scenario"].get("variants"), list) or not all(
        isinstance(v, dict) and isinstance(v.get("name"), str) for v in doc["scenario"]["variants"]
    ):
        raise ValueError(f"{where}: 'scenario.variants' must be an array of objects with a string 'name'")
    names = {v["name"] for v in doc["scenario"]["variants"]}
    for i, r in enumerate(doc["rows"]):
        if not isinstance(r, dict):
            raise ValueError(f"{where}: rows[{i}] must be an object, got {type(r).__name__}")
        for k, kind in ROW_FIELDS.items():
            v = r.get(k)
            if isinstance(v, bool) or not isinstance(v, kind):
                raise ValueError(f"{where}: rows[{i}].{k} must be {'an integer' if kind is int else 'a string'}, got {v!r}")
        if r["variant"] not in names:
            raise ValueError(
                f"{where}: rows[{i}].variant {r['variant']!r} is not a variant of the recorded scenario {sorted(names)}"
            )
    if not isinstance(doc.get("resolved", {}), dict):
        raise ValueError(f"{where}: 'resolved' must be a JSON object")
