"""How commands hand back a summary: printed as JSON and, with --out, written atomically."""

from __future__ import annotations

import json
from pathlib import Path

from tasks.files import write_atomic


def emit(summary: dict, out: str | None) -> None:
    text = json.dumps(summary, indent=1)
    print(text)
    if out:
        write_atomic(Path(out), text + "\n")
