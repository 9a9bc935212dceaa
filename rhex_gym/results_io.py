"""Writing results: atomic JSON and text (written to a temporary file and renamed into place;
strict JSON, NaN and infinities as null, numpy values as plain numbers), figures, and the
record of the machine a figure was measured on."""

from __future__ import annotations

import errno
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
    def dump(f) -> None:
        json.dump(_finite(data), f, indent=1, default=_default, allow_nan=False)
        f.write("\n")

    _write_atomic(Path(path), dump)


def check_writable(path: str | Path, what: str = "output") -> Path:
    """Refuse, before any work, an output path that cannot be written: a folder, a path
    under a file, or one whose nearest existing folder cannot be written to (tried with a
    temporary file, removed at once). Nothing is made: the missing folders are made when the
    result is written. The error names the user's path (``what``: the option that gave it).
    Returns the path."""
    path = Path(path)
    if path.is_dir():
        raise OSError(f"{what} {str(path)!r} is a folder; give a file name")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OSError(f"{what} {str(path)!r} cannot be written: {str(parent)!r} is a file, "
                      "not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=parent)
        os.close(fd)
        os.unlink(tmp)
        if path.exists() and not os.access(path, os.W_OK):
            raise PermissionError(errno.EACCES, "the file is read-only")
    except OSError as e:
        raise OSError(f"{what} {str(path)!r} cannot be written: {e.strerror or e}") from None
    return path


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write text (a markdown table, say) atomically, as ``write_json_atomic``."""
    _write_atomic(Path(path), lambda f: f.write(text))


def _write_atomic(path: Path, write) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as e:  # name the user's path, not the temporary file's
        raise OSError(f"cannot write {str(path)!r}: {e.strerror or e}") from None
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
    p = Path(os.path.abspath(path))  # no symlink resolved, on either side
    root = Path(os.path.abspath(__file__)).parents[1]  # the checkout holding rhex_gym/
    return str(p.relative_to(root)) if p.is_relative_to(root) else str(path)


def interpreter_name(executable: str | None = None, prefix: str | None = None) -> str:
    """The interpreter, with no absolute path of this machine: relative to the repository
    when inside it, else relative to the parent of its environment (``sys.prefix``; a venv
    shared by a git worktree gives ``.venv/bin/python``), else its file name."""
    executable = executable or sys.executable
    rel = repo_relative(executable)
    if not os.path.isabs(rel):
        return rel
    exe, root = Path(os.path.abspath(executable)), Path(os.path.abspath(prefix or sys.prefix))
    return str(Path(root.name) / exe.relative_to(root)) if exe.is_relative_to(root) else exe.name


def machine() -> dict[str, Any]:
    """What a figure was measured on: the interpreter (its speed differs between builds of the
    same version, see the README), the platform and the core count."""
    return {"python": sys.version.split()[0], "executable": interpreter_name(),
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
