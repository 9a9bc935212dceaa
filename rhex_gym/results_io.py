"""Atomic results (JSON and text): written to a temporary file and renamed into place; strict
JSON (NaN and infinities as null), numpy values as plain numbers."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def _default(o: Any):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _finite(o: Any) -> Any:
    """NaN and infinities become null: strict JSON has no NaN."""
    if isinstance(o, float):
        return o if np.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, np.ndarray):
        return _finite(o.tolist())
    if isinstance(o, np.generic):
        return _finite(o.item())
    return o


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # once, at import: os.umask cannot be read without setting it


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Write JSON to a temporary file next to ``path`` and rename it into place, so that an
    interrupted run never leaves a half-written result."""
    def dump(f) -> None:
        json.dump(_finite(data), f, indent=1, default=_default, allow_nan=False)
        f.write("\n")

    _write_atomic(Path(path), dump)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write text (a markdown table, say) atomically, as ``write_json_atomic``."""
    _write_atomic(Path(path), lambda f: f.write(text))


def _write_atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        f = os.fdopen(fd, "w")
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    try:
        with f:
            os.fchmod(f.fileno(), 0o666 & ~_UMASK)  # mkstemp makes it owner-only
            write(f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
