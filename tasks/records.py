"""JSON-lines records: one JSON object per line, appended whole, read back one way.

A training run's `metrics.jsonl`, a weight search's `trials.jsonl`, a benchmark's rows
and an evaluation's episodes are logs that grow while something else (the page's job
panel, a resumed run, a report) reads them. Every writer appends a record as one
`write()` of the whole line, so a reader sees the line or nothing of it; every reader
takes complete lines only, so a last line without its newline (being written, or torn
by a crash) is not yet a record. A complete line that is not JSON is damage, and the
error names the file and the line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from tasks.files import write_atomic


class DamagedRecords(ValueError):
    """A complete line of a records file that is not a JSON object; names the file and line."""


def append_record(path: Path, record: dict, sync: bool = False) -> None:
    """Append `record` as one line with a single write(); `sync`: on disk before returning
    (a resumable search counts on its appended trials surviving a power loss)."""
    data = (json.dumps(record) + "\n").encode()
    descriptor = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        written = os.write(descriptor, data)
        if written != len(data):
            raise OSError(f"short append to {path}: {written} of {len(data)} bytes")
        if sync:
            os.fsync(descriptor)
    finally:
        os.close(descriptor)


def read_records(path: Path, repair: bool = False) -> list[dict]:
    """The file's complete records, in order ([] where it does not exist). With `repair`,
    a torn last line is also cut off the file, so a writer that resumes appends after
    whole lines only."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return []
    *complete, tail = text.split("\n")
    records = []
    for number, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except ValueError as error:
            raise DamagedRecords(f"{path}, line {number}: not a JSON record ({error})") from None
        if not isinstance(record, dict):
            raise DamagedRecords(f"{path}, line {number}: a JSON {type(record).__name__}, not a record")
        records.append(record)
    if repair and tail.strip():
        write_atomic(path, "".join(line + "\n" for line in complete if line.strip()))
    return records
