"""A dataset manifest that cannot be used (truncated, a device, a pipe, too large) is an
error naming the manifest file, from the library and from every command that reads it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rl.dataset import MANIFEST, DatasetError, Manifest, load_manifest, save_manifest
from tasks.files import MAX_DOCUMENT_BYTES
from workbench.cli.main import main


def _dataset(tmp_path: Path) -> Path:
    folder = tmp_path / "dataset"
    folder.mkdir()
    manifest = Manifest(
        task="toy_push", preset_name="toy", preset_hash="0" * 16, planner={}, seed=0, code_version="test",
        control_dt_s=0.02, object_qpos_address=2, fields={},
    )  # fmt: skip
    save_manifest(folder, manifest)
    return folder


def test_a_truncated_manifest_is_an_error_naming_the_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = _dataset(tmp_path)
    path = folder / MANIFEST
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # a copy cut short
    with pytest.raises(DatasetError, match=rf"dataset manifest {path} is not valid JSON \(truncated\?\)"):
        load_manifest(folder)
    for command in (["dataset-info", str(folder)], ["export", str(folder), "--to", "npz"]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert str(path) in err and "Traceback" not in err, err


def test_a_manifest_of_another_schema_is_an_error_naming_the_file(tmp_path: Path) -> None:
    folder = _dataset(tmp_path)
    (folder / MANIFEST).write_text('{"format_version": 1}')
    with pytest.raises(DatasetError, match=rf"dataset manifest {folder / MANIFEST} .*task: Field required"):
        load_manifest(folder)


def test_a_manifest_that_is_a_pipe_or_too_large_is_refused_unread(tmp_path: Path) -> None:
    pipe = tmp_path / "pipe"
    pipe.mkdir()
    os.mkfifo(pipe / MANIFEST)  # an ordinary open would wait for a writer forever
    with pytest.raises(DatasetError, match=rf"dataset manifest {pipe / MANIFEST} is a named pipe"):
        load_manifest(pipe)
    huge = _dataset(tmp_path)
    with open(huge / MANIFEST, "r+b") as stream:
        stream.truncate(MAX_DOCUMENT_BYTES + 1)
    with pytest.raises(DatasetError, match=rf"dataset manifest {huge / MANIFEST} is larger than the 64 MiB"):
        load_manifest(huge)
