"""Files that readers never see half-written: write into a scratch file beside the
target, sync, then rename over it. Every artefact (presets, manifests, shards,
checkpoints, exports, job state) is written through here, so an interrupted process
leaves the old file or the new one, never a part."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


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
