"""The episodes-table rows of ``pf-gym speed`` (pf_gym.bench.speed.storage): the size they report is the file's,
bounded by what random full-precision doubles can be compressed to; each target is judged and a miss is printed
with its size; the synthetic rows have a montecarlo row's columns."""

from __future__ import annotations

import io

import pytest

pytest.importorskip("pyarrow")

from pf_gym.bench.run import table as T  # noqa: E402
from pf_gym.bench.speed import storage as S  # noqa: E402


def test_the_synthetic_rows_have_a_montecarlo_rows_columns_and_the_chunks_their_schema():
    rows = S.synthetic_rows(300)
    table = T.to_table(rows)
    assert [r["index"] for r in rows] == list(range(300)) and len({r["seed"] for r in rows}) == 300
    assert not set(S.NOT_MONTECARLO) & set(table.column_names)
    assert {"start_distance", "duration", "int_cartesian_error", "final_attitude_angle"} <= set(table.column_names)
    chunks = S.synthetic_chunk_tables(2500, table, chunk=1000)
    assert [c.num_rows for c in chunks] == [1000, 1000, 500] and all(c.schema.equals(table.schema) for c in chunks)
    big = T.combine(chunks)
    assert big.column("index").to_pylist() == list(range(2500))


def test_the_reported_size_is_bounded_by_the_entropy_of_random_doubles_and_each_target_is_judged():
    rows = S.storage_rows(4000, dict_rows=2000)
    by = {r.measure: r for r in rows}
    size = by["bytes per episode on disk"].value
    live = [k for k in S.metric_names() if not any(s in k for s in S.NULL_WITHOUT_DISTURBANCE)] + ["start_"] * 5
    # a uniform random double in [0, 10) has a 52-bit random mantissa: at least 6.5 bytes each, whatever the codec
    assert 6.5 * len(live) < size < 8.0 * (len(live) + 12)
    for r in rows:
        assert r.value > 0
        if r.target is not None:
            assert r.ok == (r.value <= r.target)
    assert by["write 10^6 rows, head-node CPU in all"].value > by["write 10^6 rows, end of run"].value
    out = io.StringIO()
    S.print_storage(rows, out, 4000)
    text = out.getvalue()
    miss = by["bytes per episode on disk"]  # random doubles: 200 bytes a row cannot be met
    assert not miss.ok and f"MISSED by {miss.value - miss.target:.3g} B" in text
