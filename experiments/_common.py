"""Small helpers shared by the experiment scripts: atomic JSON writes and run configs."""

from __future__ import annotations

import json
import os
import platform
import sys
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
    path = Path(path)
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
            json.dump(_finite(data), f, indent=1, default=_default, allow_nan=False)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def libpython_shared() -> bool | None:
    """Whether this interpreter runs from a shared libpython (slower: pyenv's default build)
    or is linked statically (Debian's /usr/bin/python3.11); None where /proc cannot tell."""
    try:
        with open("/proc/self/maps") as maps:
            return any("libpython" in line for line in maps)
    except OSError:
        return None


def repo_relative(path: str | Path) -> str:
    """``path`` relative to the repository when inside it: no absolute path of this machine
    in a results file."""
    p, root = Path(os.path.abspath(path)), Path(__file__).resolve().parents[1]  # no symlinks
    return str(p.relative_to(root)) if p.is_relative_to(root) else str(path)


def machine() -> dict[str, Any]:
    """What a figure was measured on: the interpreter (its speed differs between builds of the
    same version, see the README), the platform and the core count."""
    return {"python": sys.version.split()[0], "executable": repo_relative(sys.executable),
            "base_prefix": sys.base_prefix, "libpython_shared": libpython_shared(),
            "platform": platform.platform(), "cpus": os.cpu_count()}


def pyplot():
    """matplotlib.pyplot on the headless Agg backend (imported only when plotting)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path) -> None:
    """Lay out, write (creating the folder) and close a figure."""
    path = Path(path)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
