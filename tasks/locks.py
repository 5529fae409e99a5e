"""One writer per folder: an exclusive lock on `<folder>/.lock` that names its holder.

A dataset collection, a weight search and an ablation grid each build one folder from
one process; a second writer, from a terminal or the page's job runner, would interleave
shards, trial numbers or cells. The lock is `flock` on a file inside the folder, so it
goes with the process: a holder that is killed (SIGKILL, out of memory, a lost machine)
leaves at most a file with a dead pid in it, which the next writer takes over at once.
Nothing ever has to be cleaned up by hand. The file holds the holder's pid while it
holds the lock, so a refusal can say who has the folder.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK_FILE = ".lock"


class FolderInUse(OSError):
    """Another live process holds the folder's lock; the message names the folder and its pid."""


@contextmanager
def folder_lock(folder: Path, wait: bool = False) -> Iterator[None]:
    """Hold `folder`'s lock for the `with` block (the folder is made if need be). Another
    holder makes this raise `FolderInUse`, or, with `wait`, block until it lets go (the
    ablation grid's workers wait for the one that builds a shared dataset). The lock is
    per open file, so a second `folder_lock` on the same folder in one process is refused
    as well."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_FILE
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)  # no truncation: it names the holder
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.pread(descriptor, 32, 0).decode(errors="replace").strip() or "not yet written"
            raise FolderInUse(
                f"{folder} is in use by another process (pid {holder}; lock {path}): "
                "wait for it to end, or choose another --out"
            ) from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode(), 0)
        try:
            yield
        finally:
            os.ftruncate(descriptor, 0)  # a finished holder names no one
            fcntl.flock(descriptor, fcntl.LOCK_UN)
    finally:
        os.close(descriptor)
