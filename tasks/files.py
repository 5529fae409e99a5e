"""Files that readers never see half-written, and documents read without trusting the path.

Writes go into a scratch file beside the target, are synced, then renamed over it. Every
artefact (presets, manifests, shards, checkpoints, exports, job state) is written through
here, so an interrupted process leaves the old file or the new one, never a part.

Every JSON document read from a path a user names, or from a folder a user names (a
preset, a dataset manifest, a policy's metadata, a run's or a search's settings, the
asset cache's manifest), is read through `read_document`: a regular file of bounded size,
or an error naming the path, never a read that blocks on a pipe or fills memory from a
device."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

# The largest document `read_document` reads: a preset is a few kB, the manifest of a
# large collection a few MB (it lists every shard and one completion time per episode).
# Anything larger is not one of ours, and reading on would only exhaust memory.
MAX_DOCUMENT_BYTES = 64 * 2**20


class FileRefused(ValueError):
    """A path that was to be read as a document, or replaced, and must not be; says why."""


def kind_of(mode: int) -> str:
    """What a `stat` mode says a path is, in the words an error message needs."""
    kinds = (
        (stat.S_ISREG, "a regular file"),
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def read_document(path: Path, limit_bytes: int = MAX_DOCUMENT_BYTES) -> str:
    """The UTF-8 text of `path`; `FileRefused`, naming it, unless it is a regular file of
    at most `limit_bytes`. The file is opened without blocking and checked on the open
    descriptor, so a named pipe cannot stall the open and nothing can be swapped in
    between the check and the read; one byte past the limit is read, so a file that grows
    meanwhile is caught as well. Other errors (missing, unreadable, not UTF-8) are raised
    as they are, for the caller to word."""
    descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            raise FileRefused(f"{path} is {kind_of(status.st_mode)}, not a regular file")
        with os.fdopen(descriptor, "rb", closefd=False) as stream:
            payload = b"" if status.st_size > limit_bytes else stream.read(limit_bytes + 1)
    finally:
        os.close(descriptor)
    if status.st_size > limit_bytes or len(payload) > limit_bytes:
        raise FileRefused(f"{path} is larger than the {limit_bytes / 2**20:g} MiB a document may be")
    return payload.decode("utf-8")


def _umask() -> int:
    """The process's umask, read without changing it where Linux says it."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def replace_atomic(path: Path, write: Callable[[Path], None]) -> None:
    """Have `write(scratch)` fill a file beside `path`, then rename it into place, so that
    readers see the old content or the new one, never a part. The file gets the mode a
    plain `open` would give it (0666 less the umask), not the scratch file's private 0600."""
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
    os.close(descriptor)
    scratch = Path(name)
    try:
        write(scratch)
        os.chmod(scratch, 0o666 & ~_umask())
        os.replace(scratch, path)
    except BaseException:
        scratch.unlink(missing_ok=True)
        raise


def write_atomic(path: Path, text: str) -> None:
    """Write a text file atomically (see `replace_atomic`), synced to disk before the rename."""

    def write(scratch: Path) -> None:
        with open(scratch, "w") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())

    replace_atomic(path, write)


def write_bytes_atomic(path: Path, payload: bytes) -> None:
    """Write a binary file atomically (see `replace_atomic`), synced before the rename."""

    def write(scratch: Path) -> None:
        with open(scratch, "wb") as stream:
            stream.write(payload)
            stream.flush()
            os.fsync(stream.fileno())

    replace_atomic(path, write)
