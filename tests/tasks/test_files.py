"""A document is read only from a regular file of bounded size: a device, a named pipe,
a folder or a file past the limit is refused, naming the path, before anything is read."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tasks.files import MAX_DOCUMENT_BYTES, FileRefused, read_document


def _oversized(tmp_path: Path) -> Path:
    path = tmp_path / "huge.json"
    with open(path, "wb") as stream:
        stream.truncate(MAX_DOCUMENT_BYTES + 1)  # sparse: no disk is used
    return path


def _pipe(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.json"
    os.mkfifo(path)
    return path


def _folder(tmp_path: Path) -> Path:
    path = tmp_path / "folder.json"
    path.mkdir()
    return path


REFUSED = {
    "device": (lambda tmp_path: Path("/dev/zero"), "is a character device, not a regular file"),
    "named pipe": (_pipe, "is a named pipe, not a regular file"),  # would block an ordinary open
    "folder": (_folder, "is a directory, not a regular file"),
    "oversized": (_oversized, "is larger than the 64 MiB a document may be"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_document_that_is_not_a_small_regular_file_is_refused_naming_it(tmp_path: Path, case: str) -> None:
    make, reason = REFUSED[case]
    path = make(tmp_path)
    with pytest.raises(FileRefused) as caught:
        read_document(path)
    assert str(caught.value) == f"{path} {reason}"


def test_a_document_is_read_as_utf8_text(tmp_path: Path) -> None:
    path = tmp_path / "ok.json"
    path.write_text('{"name": "süß"}', encoding="utf-8")
    assert read_document(path) == '{"name": "süß"}'
    with pytest.raises(FileRefused, match="larger than"):
        read_document(path, limit_bytes=4)
