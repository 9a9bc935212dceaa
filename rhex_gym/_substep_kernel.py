"""The vector env's compiled substep (``_substep.c``): built on first use, cached, loaded by cffi.

The kernel is plain C with no Python API, so it needs only a C compiler (``$CC``, else ``cc``),
not Python's headers. It is compiled once per source and compiler into the cache folder
(``$RHEX_GYM_CACHE``, else ``$XDG_CACHE_HOME/rhex_gym``, else ``~/.cache/rhex_gym``), written
atomically so that concurrent workers are safe, and loaded with ``cffi`` (pymunk's own
dependency) in ABI mode. A cache folder that cannot be written counts as no compiler: set
``$RHEX_GYM_CACHE`` to a folder of your own.
``substep="auto"`` falls back to the numpy substep, with one warning, where no compiler works;
``"c"`` raises instead; ``"numpy"`` never compiles.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import re
import shlex
import subprocess
import tempfile
import warnings
from pathlib import Path

import cffi
import numpy as np

SOURCE = Path(__file__).with_name("_substep.c")
# No -ffast-math, and no fused multiply-add: the kernel must round as Python's floats do.
FLAGS = ("-O2", "-std=c11", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
SUBSTEPS = ("auto", "c", "numpy")
ENV_VAR = "RHEX_GYM_SUBSTEP"  # the default of ``substep`` when none is given


def cache_dir() -> Path:
    """Where compiled kernels are kept."""
    if os.environ.get("RHEX_GYM_CACHE"):
        return Path(os.environ["RHEX_GYM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rhex_gym"


def compiler() -> list[str]:
    return shlex.split(os.environ.get("CC") or "cc")


def build(source: str, folder: Path) -> Path:
    """The shared library of ``source``, compiled unless the cache has it."""
    cc = compiler()
    key = hashlib.sha256("\0".join([source, *cc, *FLAGS, platform.machine(), platform.system(),
                                    *platform.libc_ver()]).encode())
    target = folder / f"substep-{key.hexdigest()[:16]}.so"
    if target.exists():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        src = Path(tmp) / "substep.c"
        src.write_text(source)
        out = Path(tmp) / "substep.so"
        done = subprocess.run([*cc, *FLAGS, "-o", str(out), str(src), "-lm"],
                              capture_output=True, text=True, timeout=120, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cc)} failed on {SOURCE.name}: {done.stderr.strip()}")
        os.replace(out, target)  # atomic: a concurrent build writes the same bytes
    return target


def declarations(source: str) -> str:
    """The struct and the entry point of ``source``, for ``cffi.FFI.cdef``."""
    struct = re.search(r"typedef struct \{.*?\} rhex_batch;", source, re.S)
    if struct is None:  # pragma: no cover - the source is ours
        raise RuntimeError(f"{SOURCE.name}: no rhex_batch struct")
    return struct.group(0) + "\nint64_t rhex_substep(rhex_batch *b, int64_t i);\n"


_CTYPES = {np.dtype(np.float64): "double *", np.dtype(np.int64): "int64_t *",
           np.dtype(np.bool_): "uint8_t *"}


class SubstepKernel:
    """The loaded kernel: ``batch(...)`` fills its struct, ``substep(batch, i)`` runs it."""

    def __init__(self, path: Path, source: str):
        self.ffi = cffi.FFI()
        self.ffi.cdef(declarations(source))
        self.lib = self.ffi.dlopen(str(path))
        self.substep = self.lib.rhex_substep
        self.path = path

    def pointer(self, name: str, arr: np.ndarray, rows: bool = False):
        """A typed pointer to ``arr``'s data; the caller keeps ``arr`` alive. ``rows``: only
        the last axis need be contiguous (pymunk's bodies, rows at a fixed stride)."""
        ok = arr.flags.c_contiguous or (rows and arr.ndim == 2 and arr.strides[1] == 8)
        if arr.dtype not in _CTYPES or not ok:
            raise TypeError(f"substep kernel: {name} must be contiguous float64, int64 or bool, "
                            f"got {arr.dtype} with strides {arr.strides}")
        return self.ffi.cast(_CTYPES[arr.dtype], arr.__array_interface__["data"][0])

    def batch(self, scalars: dict, arrays: dict, bodies: dict):
        """The kernel's struct: ``scalars`` by field, ``arrays`` (contiguous) by field, and
        ``bodies`` {field: (n, k) array of rows}, whose row stride is set too. Every field
        must be given, each array of its field's C type."""
        fields = dict(self.ffi.typeof("rhex_batch").fields)
        given = {**scalars, **arrays, **bodies, **{f"{k}_stride": 0 for k in bodies}}
        if set(given) != set(fields):
            raise ValueError(f"substep kernel: fields missing {sorted(set(fields) - set(given))}"
                             f", unknown {sorted(set(given) - set(fields))}")
        b = self.ffi.new("rhex_batch *")
        for k, v in scalars.items():
            setattr(b, k, v)
        for k, v in {**arrays, **bodies}.items():
            want = fields[k].type.cname
            if _CTYPES.get(v.dtype) != want:
                raise TypeError(f"substep kernel: {k} must be an array of {want[:-2]}, got "
                                f"{v.dtype}")
            setattr(b, k, self.pointer(k, v, rows=k in bodies))
        for k, v in bodies.items():
            setattr(b, f"{k}_stride", v.strides[0] // 8)
        return b


@functools.cache
def _load() -> SubstepKernel | Exception:
    """The kernel, or why it could not be had (kept, so a missing compiler is tried once)."""
    try:
        source = SOURCE.read_text()
        folder = cache_dir()
        path = build(source, folder)
        try:
            return SubstepKernel(path, source)
        except OSError:  # a cached library this machine cannot load: build it anew, once
            path.unlink(missing_ok=True)
            return SubstepKernel(build(source, folder), source)
    except (OSError, RuntimeError, subprocess.SubprocessError, cffi.FFIError) as err:
        return err


def load(substep: str | None) -> SubstepKernel | None:
    """The kernel for ``substep`` ("auto", "c" or "numpy"; None: ``$RHEX_GYM_SUBSTEP``, else
    "auto"), or None for the numpy substep."""
    choice = os.environ.get(ENV_VAR, "auto") if substep is None else substep
    if choice not in SUBSTEPS:
        where = f"${ENV_VAR}" if substep is None else "substep"
        raise ValueError(f"{where}: must be one of {SUBSTEPS}, got {choice!r}")
    if choice == "numpy":
        return None
    kernel = _load()
    if isinstance(kernel, SubstepKernel):
        return kernel
    if choice == "c":
        raise RuntimeError(f"substep='c': the compiled kernel is not available: {kernel}")
    _warn_once(str(kernel))
    return None


@functools.cache
def _warn_once(reason: str) -> None:
    warnings.warn(f"rhex_gym: no compiled substep ({reason}); the vector env uses its numpy "
                  "substep, 3-9x slower", RuntimeWarning, stacklevel=3)
