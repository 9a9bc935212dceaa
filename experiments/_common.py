"""Small helpers shared by the experiment scripts: atomic JSON writes and run configs."""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any

from rhex_gym.results_io import (  # noqa: E402,F401 (the scripts' import)
    write_json_atomic,
    write_text_atomic,
)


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
    root = Path(os.path.abspath(__file__)).parents[1]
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
