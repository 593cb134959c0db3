"""Outputs checked before any work and written atomically."""

from __future__ import annotations

import os
from pathlib import Path

from act2comm.errors import Act2CommError


def prepare_output(path: str | Path) -> Path:
    """Check, before any work, that ``path`` can be written (its folder made if needed)."""
    out = Path(path)
    if out.is_dir():
        raise Act2CommError(f"output: {out} is a folder, not a file")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.parent / f".{out.name}.{os.getpid()}.probe"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise Act2CommError(f"output: cannot write {out} ({e.strerror or e})") from None
    return out


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then rename it into place: a
    reader never sees half a file, and a crash leaves the old one."""
    tmp = path.parent / f".{path.name}.{os.getpid()}.tmp"
    tmp.write_text(text)
    os.replace(tmp, path)
