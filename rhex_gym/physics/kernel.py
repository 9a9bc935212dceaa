"""The stride kernel (``_stride.c``, built at install into
``rhex_gym.physics._stride_kernel``): loading it, and the only code that reaches below
pymunk's public API.

The kernel writes forces into, and reads state from, each body's own ``cpBody`` memory
(``cpVect p, v, f``, contiguous in Chipmunk's struct), and steps the Space through
``cpSpaceStep``'s address. The field offset is found by a probe that writes sentinel values
through pymunk's public API, and every body is checked the same way before the kernel gets its
pointer (``body_pointers``).

``engine``: "kernel" runs the kernel and raises if it cannot be had; "reference" runs the
readable reference loop (``reference_loop.py``, about 60x slower); "auto" (the default, or
``$RHEX_GYM_ENGINE``) takes the kernel, else the reference loop with one warning that says why.
"""

from __future__ import annotations

import functools
import hashlib
import os
import warnings
from pathlib import Path

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi as pm_ffi
from pymunk._chipmunk_cffi import lib as pm_lib

ENGINES = ("auto", "kernel", "reference")
ENV_VAR = "RHEX_GYM_ENGINE"  # the default of ``engine`` when none is given
SOURCE = Path(__file__).with_name("_stride.c")
_PROBE_DOUBLES = 16  # cpBody starts with 2 function pointers and 6 doubles before p
SENTINEL = (1.234567e-3, 2.345678e-3, 3.456789e-3, 4.567891e-3, 5.678912e-3, 6.789123e-3)
_CTYPES = {np.dtype(np.float64): "double *", np.dtype(np.int64): "int64_t *",
           np.dtype(np.bool_): "uint8_t *"}


def _raw(body: pymunk.Body, n: int) -> list[float]:
    """The first n doubles of the body's cpBody."""
    return memoryview(pm_ffi.buffer(pm_ffi.cast("char *", body._body), 8 * n)).cast("d").tolist()


def field_offset(body: pymunk.Body) -> int:
    """Doubles from the start of a cpBody to its p.x (p, v, f follow), found by writing
    sentinels through the public API; the body's state is left as it was."""
    saved = (body.position, body.velocity, body.force)
    body.position, body.velocity, body.force = SENTINEL[0:2], SENTINEL[2:4], SENTINEL[4:6]
    values = _raw(body, _PROBE_DOUBLES)
    body.position, body.velocity, body.force = saved
    for i in range(_PROBE_DOUBLES - 5):
        if tuple(values[i:i + 6]) == SENTINEL:
            return i
    raise RuntimeError("pymunk's cpBody layout is not recognised")


def _address(cdata) -> int:
    return int(pm_ffi.cast("uintptr_t", cdata))


def body_pointers(module, bodies: list[pymunk.Body]):
    """The kernel's ``double *[]`` of each body's p.x, every body checked field by field."""
    offset = field_offset(bodies[0])
    out = module.ffi.new("double *[]", len(bodies))
    for k, body in enumerate(bodies):
        saved = (body.position, body.velocity, body.force)
        body.position, body.velocity, body.force = SENTINEL[0:2], SENTINEL[2:4], SENTINEL[4:6]
        ok = tuple(_raw(body, offset + 6)[offset:]) == SENTINEL
        body.position, body.velocity, body.force = saved
        if not ok:
            raise RuntimeError(f"pymunk's cpBody layout is not recognised (body {k})")
        out[k] = module.ffi.cast("double *", _address(body._body) + 8 * offset)
    return out


def space_handles(module, space: pymunk.Space):
    """(cpSpace pointer, cpSpaceStep's address) as the kernel's types."""
    step = pm_ffi.addressof(pm_lib, "cpSpaceStep")
    return (module.ffi.cast("void *", _address(space._space)),
            module.ffi.cast("rhex_space_step", _address(step)))


def pointer(module, name: str, arr: np.ndarray):
    """A typed pointer to ``arr``'s data (C-contiguous float64, int64 or bool); the caller
    keeps ``arr`` alive."""
    ctype = _CTYPES.get(arr.dtype)
    if ctype is None or not arr.flags.c_contiguous:
        raise TypeError(f"stride kernel: {name} must be a C-contiguous array of float64, int64 "
                        f"or bool, got {arr.dtype} with strides {arr.strides}")
    return module.ffi.from_buffer(ctype[:-2] + "[]", arr, require_writable=False)


def stride_observations(module, samples: np.ndarray, m: int, rows: np.ndarray,
                        start_errors: np.ndarray, sample_ref: np.ndarray, period: float,
                        traces: bool = False):
    """(RMS channels (G, 6), Poincare samples (G, 4), hip angles (m + 1, 2, G) [rad], hip
    speeds (m, 2, G) [rad/s], the clock's speed at the samples (m, 2) [rad/s]) of the robots
    ``rows`` (int64, each in [0, N)) that played one gait for its whole stride of m >= 2
    samples (``rhex_stride_obs``); the last three only with ``traces``, else None. From the
    stride's ``samples`` (M, 4, N), the hip angle errors at its start ``start_errors`` (2, N)
    [rad], the clock at the samples ``sample_ref`` (m + 1, 2) [rad], the sample period
    ``period`` > 0 [s]. The checks here are the ones the C lacks; the outputs but the last
    are views of one new array (the clock's speed has its own: a cache may keep it)."""
    if not isinstance(rows, np.ndarray):
        raise ValueError(f"stride kernel: rows must be an int64 array, got {type(rows).__name__}")
    n = samples.shape[2] if samples.ndim == 3 else -1
    g_n = len(rows)
    if samples.ndim != 3 or samples.shape[1] != 4 or samples.shape[0] < m or m < 2 or \
            start_errors.shape != (2, n) or sample_ref.shape != (m + 1, 2) or not g_n or \
            rows.ndim != 1 or rows.dtype != np.int64 or not period > 0.0:
        raise ValueError(f"stride kernel: observation shapes samples {samples.shape}, m {m}, "
                         f"start_errors {start_errors.shape}, sample_ref {sample_ref.shape}, "
                         f"rows {rows.shape} of {rows.dtype} (int64), period {period!r}")
    for name, arr, dtype in (("samples", samples, np.float64), ("rows", rows, np.int64),
                             ("start_errors", start_errors, np.float64),
                             ("sample_ref", sample_ref, np.float64)):
        if arr.dtype != dtype or not arr.flags.c_contiguous:
            raise TypeError(f"stride kernel: {name} must be a C-contiguous array of "
                            f"{np.dtype(dtype).name}, got {arr.dtype} with strides "
                            f"{arr.strides}")
    # one array: rms, poincare, then with traces the angles and speeds; one pointer into it
    a, b = 6 * g_n, 10 * g_n
    c = b + (m + 1) * 2 * g_n
    out = np.empty(c + m * 2 * g_n if traces else b)
    from_buffer = module.ffi.from_buffer
    base = from_buffer("double[]", out)
    null = module.ffi.NULL
    ref_speed = np.empty((m, 2)) if traces else None
    if module.lib.rhex_stride_obs(
            from_buffer("double[]", samples), n, m, from_buffer("int64_t[]", rows), g_n,
            from_buffer("double[]", start_errors), from_buffer("double[]", sample_ref), period,
            base, base + a, base + b if traces else null, base + c if traces else null,
            from_buffer("double[]", ref_speed) if traces else null):
        raise ValueError(f"stride kernel: rows must lie in [0, {n}), got {rows.tolist()}")
    rms, poincare = out[:a].reshape(g_n, 6), out[a:b].reshape(g_n, 4)
    if not traces:
        return rms, poincare, None, None, None
    return (rms, poincare, out[b:c].reshape(m + 1, 2, g_n), out[c:].reshape(m, 2, g_n),
            ref_speed)


@functools.cache
def field_types(module) -> dict[str, str]:
    """The C type of each field of the kernel's struct, without ``const``."""
    return {k: f.type.cname.replace("const ", "")
            for k, f in module.ffi.typeof("rhex_batch").fields}


def set_fields(module, batch, values: dict) -> None:
    """Fields of the kernel's struct: numbers, arrays (checked against the field's C type) and
    cffi pointers, by name."""
    types = field_types(module)
    for k, v in values.items():
        want = types.get(k)
        if want is None:
            raise ValueError(f"stride kernel: no field {k!r}")
        if isinstance(v, np.ndarray):
            if _CTYPES.get(v.dtype) != want:
                raise TypeError(f"stride kernel: {k} must be an array of {want[:-2]}, got "
                                f"{v.dtype}")
            v = pointer(module, k, v)
        setattr(batch, k, v)


def missing_fields(module, given: set[str]) -> list[str]:
    """The struct's fields not in ``given``."""
    return sorted(set(field_types(module)) - given)


@functools.cache
def _load():
    """The kernel module, or why it cannot be had (kept: a missing build is tried once)."""
    try:
        from . import _stride_kernel as module
    except ImportError as err:
        return RuntimeError(f"the extension rhex_gym.physics._stride_kernel is not built ({err}); "
                            "reinstall with a C compiler: pip install -e .")
    built = module.ffi.string(module.lib.rhex_source_sha256()).decode()
    if SOURCE.exists() and hashlib.sha256(SOURCE.read_bytes()).hexdigest() != built:
        return RuntimeError(f"rhex_gym.physics._stride_kernel was built from another {SOURCE.name} "
                            "than this one (a stale build); rebuild it: pip install -e .")
    try:
        field_offset(pymunk.Body(1.0, float("inf")))
    except RuntimeError as err:
        return err
    return module


def choose(engine: str | None):
    """The kernel module for ``engine`` ("auto", "kernel", "reference"; None:
    ``$RHEX_GYM_ENGINE``, else "auto"), or None for the reference loop."""
    choice = os.environ.get(ENV_VAR, "auto") if engine is None else engine
    if choice not in ENGINES:
        where = f"${ENV_VAR}" if engine is None else "engine"
        raise ValueError(f"{where}: must be one of {ENGINES}, got {choice!r}")
    if choice == "reference":
        return None
    module = _load()
    if not isinstance(module, Exception):
        return module
    if choice == "kernel":
        raise RuntimeError(f"engine='kernel': the stride kernel is not available: {module}")
    _warn_once(str(module))
    return None


def _caller_level() -> int:
    """The stack level of the first frame outside rhex_gym and gymnasium (the user's call)."""
    import sys

    import gymnasium

    inside = (str(Path(__file__).parent), str(Path(gymnasium.__file__).parent))
    level, frame = 1, sys._getframe(1)
    while frame is not None and frame.f_code.co_filename.startswith(inside):
        level, frame = level + 1, frame.f_back
    return level


@functools.cache
def _warn_once(reason: str) -> None:
    warnings.warn(f"rhex_gym: no stride kernel ({reason}); running the reference loop, about "
                  "60x slower", RuntimeWarning, stacklevel=_caller_level())
