"""A folder has one writer: a second is refused naming the holder's pid; a lock left by a
killed holder blocks no one; a finished holder names no one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tasks.locks import LOCK_FILE, FolderInUse, folder_lock


def test_a_second_holder_is_refused_naming_the_folder_and_the_pid(tmp_path: Path) -> None:
    folder = tmp_path / "made"
    with folder_lock(folder):
        assert (folder / LOCK_FILE).read_text() == f"{os.getpid()}\n"
        refusal = rf"^{folder} is in use by another process \(pid {os.getpid()};"
        with pytest.raises(FolderInUse, match=refusal), folder_lock(folder):
            pass
    assert (folder / LOCK_FILE).read_text() == ""  # a finished holder names no one
    with folder_lock(folder):
        pass  # and lets the next one in


def test_a_lock_left_by_a_killed_holder_does_not_block(tmp_path: Path) -> None:
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from pathlib import Path; from tasks.locks import folder_lock\n"
         "with folder_lock(Path(sys.argv[1])):\n    print('held', flush=True); sys.stdin.read()", str(tmp_path)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert holder.stdout.readline() == "held\n"
    with pytest.raises(FolderInUse, match=rf"pid {holder.pid};"), folder_lock(tmp_path):
        pass
    holder.kill()
    holder.wait()
    assert (tmp_path / LOCK_FILE).read_text() == f"{holder.pid}\n"  # the dead holder's pid is still there
    with folder_lock(tmp_path):
        assert (tmp_path / LOCK_FILE).read_text() == f"{os.getpid()}\n"
