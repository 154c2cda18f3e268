"""A tampered journal (pf_gym.bench.run.journal) is refused naming the file and the field: truncated, edited,
wrong types, not UTF-8, another format version -- by ``journal.read`` (a ValueError) and by ``pf-gym rerun`` and
``pf-gym rerun --recover`` (exit status 2 and one line, never a traceback). The journal's columns are what
``save_run`` writes: a journaled run saves the same table as its rows converted at the end."""

from __future__ import annotations

import json
import shutil

import pytest

pytest.importorskip("pyarrow")

from _backend_helpers import scenario  # noqa: E402

from pf_gym.bench.run import files as io  # noqa: E402
from pf_gym.bench.run import journal as J  # noqa: E402
from pf_gym.bench.run import table as T  # noqa: E402
from pf_gym.bench.run.runner import run_scenario  # noqa: E402
from pf_gym.cli import main as cli_main  # noqa: E402


@pytest.fixture(scope="module")
def crashed(tmp_path_factory):
    """The folder of a run that stopped before save_run: its journal only (two variants, two chunks each)."""
    folder = tmp_path_factory.mktemp("crashed")
    res = run_scenario(scenario(seeds=2), chunks=2, progress=False, journal=folder / J.FILE)
    return folder, res


@pytest.fixture
def copy(crashed, tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(crashed[0], folder)
    return folder


def _lines(folder) -> list[dict]:
    return [json.loads(s) for s in (folder / J.FILE).read_text(encoding="utf-8").splitlines()]


def _write(folder, docs) -> None:
    (folder / J.FILE).write_text("".join(json.dumps(d) + "\n" for d in docs), encoding="utf-8")


def _edit_header(**changes):
    def edit(folder):
        docs = _lines(folder)
        docs[0].update(changes)
        _write(folder, docs)

    return edit


def _edit_chunk(**changes):
    def edit(folder):
        docs = _lines(folder)
        docs[2].update(changes)
        _write(folder, docs)

    return edit


def _cut_header(folder):
    text = (folder / J.FILE).read_text(encoding="utf-8")
    (folder / J.FILE).write_text(text[:40], encoding="utf-8")  # the run died while writing its first line


def _not_utf8(folder):
    data = (folder / J.FILE).read_bytes()
    cut = data.index(b"\n") + 1  # line 2, the first chunk's
    (folder / J.FILE).write_bytes(data[:cut] + b'{"chunk": "\xff\xfe"}\n' + data[cut:])


def _array_line(folder):
    docs = _lines(folder)
    (folder / J.FILE).write_text(
        "".join(json.dumps(d) + "\n" for d in [docs[0], [1, 2, 3], *docs[1:]]), encoding="utf-8"
    )  # fmt: skip


def _part_of(folder, k: int = 1):
    return folder / J.PARTS / _lines(folder)[k]["part"]


def _cut_part(folder):
    p = _part_of(folder)
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _part_with_rows(change):
    def edit(folder):
        p = _part_of(folder)
        rows = T.read_rows(p)
        change(rows)
        T.write_rows(p, rows)

    return edit


def _drop_last_row(rows):
    rows.pop()


def _seed_as_text(rows):
    rows[0]["seed"] = "12"


def _unknown_variant(rows):
    for r in rows:
        r["variant"] = "nobody"


def _other_parquet(folder):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"index": [0, 1]}), _part_of(folder))


#: (what is done to the journal, what the message must say: the file and the field)
TAMPERED = {
    "header cut by the crash": (_cut_header, [J.FILE, "line 1 is not JSON"]),
    "not UTF-8": (_not_utf8, [J.FILE, "not UTF-8", "line 2"]),
    "a line that is not an object": (_array_line, [J.FILE, "line 2 must be a JSON object"]),
    "another format version": (_edit_header(format="pf_gym episodes journal 1"), [J.FILE, "another version", J.FORMAT]),
    "another file's format": (_edit_header(format="something else"), [J.FILE, "not a pf_gym journal"]),
    "scenario of the wrong type": (_edit_header(scenario="drawing"), [J.FILE, "header.scenario must be a JSON object"]),
    "no scenario": (_edit_header(scenario=None), [J.FILE, "header.scenario"]),
    "run of the wrong type": (_edit_header(run=[1]), [J.FILE, "header.run"]),
    "resolved without its controller": (_edit_header(resolved={"pf": {"env": {}}}), [J.FILE, "header.resolved.pf"]),
    "success edited": (_edit_header(success=[1e-3, "a", 1e-3]), [J.FILE, "header.success"]),
    "variants edited": (_edit_header(scenario={"variants": "pf"}), [J.FILE, "scenario.variants"]),
    "part named outside its folder": (_edit_chunk(part="../../elsewhere.parquet"), [J.FILE, "line 3", "part"]),
    "part of the wrong type": (_edit_chunk(part=7), [J.FILE, "line 3", "part must be a string"]),
    "attempts of the wrong type": (_edit_chunk(attempts="1"), [J.FILE, "line 3", "attempts must be an integer"]),
    "rows_written edited": (_edit_chunk(rows_written=999), [J.PARTS, "rows_written 999"]),
    "wall time of the wrong type": (_edit_chunk(wall_s="fast"), [J.FILE, "line 3", "wall_s"]),
    "part truncated": (_cut_part, [J.PARTS, "cannot read the episodes table"]),
    "part missing a row": (_part_with_rows(_drop_last_row), [J.PARTS, "rows_written"]),
    "a seed edited to text": (_part_with_rows(_seed_as_text), [J.PARTS, "rows[0].seed must be an integer"]),
    "a variant the scenario has not": (_part_with_rows(_unknown_variant), [J.FILE, "variant 'nobody'"]),
    "a part that is another table": (_other_parquet, [J.PARTS, "not a pf_gym episodes table"]),
}


@pytest.mark.parametrize("case", list(TAMPERED))
def test_a_tampered_journal_is_refused_naming_the_file_and_the_field(copy, case):
    tamper, words = TAMPERED[case]
    tamper(copy)
    with pytest.raises(ValueError) as e:
        J.read(copy)
    for w in words:
        assert w in str(e.value), (case, str(e.value))


@pytest.mark.parametrize("case", ["not UTF-8", "another format version", "success edited", "a seed edited to text"])
@pytest.mark.parametrize("recover", [False, True])
def test_rerun_and_recover_exit_2_with_one_line_never_a_traceback(copy, case, recover, capsys):
    tamper, words = TAMPERED[case]
    tamper(copy)
    rc = cli_main(["rerun", str(copy), "--quiet", *(["--recover"] if recover else [])])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err and err.strip().startswith("pf-gym rerun: error:")
    for w in words:
        assert w in err, (case, err)
    assert not (copy / "results.json").exists()  # nothing written from a journal that was refused


def test_the_untouched_journal_reads_and_a_cut_last_line_is_passed_over(crashed, copy):
    folder, res = crashed
    rows = J.read(copy)["rows"]
    assert rows == io.jsonable(res.rows) and len(rows) == len(res.rows) > 0
    with open(copy / J.FILE, "a", encoding="utf-8") as f:
        f.write('{"chunk": 9, "part": "chunk-9')  # the line being written when the run died
    assert J.read(copy)["rows"] == rows
    with open(copy / J.FILE, "a", encoding="utf-8") as f:
        f.write("\n")  # the same line, ended: written whole, so it was edited, not cut
    with pytest.raises(ValueError, match="is not JSON"):
        J.read(copy)


def test_a_journaled_run_saves_the_table_its_rows_would_give_and_an_edited_row_is_converted_again(tmp_path):
    from pf_gym.bench.run.results import save_run

    res = run_scenario(scenario(seeds=2), chunks=2, progress=False, journal=tmp_path / "a" / J.FILE)
    want = T.to_table(res.rows)
    taken = J.table_of(res.journal, res.rows)
    assert taken is not None and taken.equals(want) and taken.schema.equals(want.schema, check_metadata=True)
    assert J.table_of(res.journal, res.rows) is None  # taken once

    res = run_scenario(scenario(seeds=2), chunks=2, progress=False, journal=tmp_path / "b" / J.FILE)
    for r in res.rows:
        r["int_torque"] = -1.0  # edited in place after the run: the journal's columns no longer hold the rows
    assert J.table_of(res.journal, res.rows) is None
    res = run_scenario(scenario(seeds=2), chunks=2, progress=False, journal=tmp_path / "c" / J.FILE)
    res.rows[0]["int_torque"] = -1.0  # in the rows the check compares (the first): converted again as well
    save_run(res, tmp_path / "c", figures=False)
    assert T.read_rows(tmp_path / "c")[0]["int_torque"] == -1.0
    assert T.read_rows(tmp_path / "c") == io.jsonable(res.rows)
    assert not (tmp_path / "c" / J.FILE).exists()  # the journal is removed once the table is written
