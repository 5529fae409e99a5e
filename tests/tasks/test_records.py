"""JSON-lines records: whole lines only, torn tails repaired on request, damage named."""

from __future__ import annotations

from pathlib import Path

import pytest

from tasks.records import DamagedRecords, append_record, read_records


def test_appended_records_read_back_in_order_and_a_missing_file_is_empty(tmp_path: Path) -> None:
    path = tmp_path / "metrics.jsonl"
    assert read_records(path) == []
    append_record(path, {"step": 1, "success": 0.5})
    append_record(path, {"step": 2, "success": 0.75}, sync=True)
    assert read_records(path) == [{"step": 1, "success": 0.5}, {"step": 2, "success": 0.75}]


def test_a_torn_last_line_is_not_a_record_and_repair_cuts_it_off(tmp_path: Path) -> None:
    path = tmp_path / "trials.jsonl"
    append_record(path, {"number": 0})
    with open(path, "a") as stream:
        stream.write('{"number": 1, "par')
    assert read_records(path) == [{"number": 0}]
    assert path.read_text().endswith('"par')  # reading alone leaves a writer's line alone
    assert read_records(path, repair=True) == [{"number": 0}]
    assert path.read_text() == '{"number": 0}\n'
    append_record(path, {"number": 1})
    assert [r["number"] for r in read_records(path)] == [0, 1]


@pytest.mark.parametrize("line", ['{"number": 1,}', "[1, 2]"])
def test_a_damaged_complete_line_is_named_by_file_and_line(tmp_path: Path, line: str) -> None:
    path = tmp_path / "metrics.jsonl"
    path.write_text('{"number": 0}\n\n' + line + "\n")
    with pytest.raises(DamagedRecords, match=r"metrics\.jsonl, line 3"):
        read_records(path)
