"""Many point bodies in one pymunk Space, their state as numpy arrays (for ``vector_sim.py``).

Chipmunk integrates; numpy reads positions and velocities and writes forces. Two ways:

- ``contiguous`` (default): the bodies' ``cpBody`` structs live in one block of memory at a
  fixed stride (``cpBodyInit`` on our own allocation, ``cpSpaceAddBody``), so (p, v, f) of all
  bodies are strided numpy views on Chipmunk's own fields: no copy, no callback. The field
  offset is found by ``_lean_stride.BodyViews``' probe, and every body is checked through
  Chipmunk's getters before use.
- ``batch``: ``pymunk.Body`` objects and pymunk's batch get/set API (copies through a C
  iterator, about 30 us per substep for 1536 bodies); used when the check fails.

Only this module and ``_lean_stride.py`` reach below pymunk's public API.
"""

from __future__ import annotations

import numpy as np
import pymunk
from pymunk import batch
from pymunk._chipmunk_cffi import ffi, lib

from ._lean_stride import BodyViews
from .params import GRAVITY

ALIGN_BYTES = 64  # one cache line


def body_size(limit: int = 4096) -> int:
    """Bytes of a ``cpBody``: one past the last byte ``cpBodyInit`` writes into a buffer of
    sentinels (every field is initialised; Chipmunk 7.0 gives 272)."""
    mem = ffi.new("char[]", limit)
    raw = np.frombuffer(ffi.buffer(mem), np.uint8)
    raw[:] = 0xAB
    lib.cpBodyInit(ffi.cast("cpBody *", mem), 1.0, float("inf"))
    written = np.flatnonzero(raw != 0xAB)
    if len(written) == 0 or written[-1] >= limit - 8:
        raise RuntimeError("cpBody size not recognised")
    return int(written[-1]) + 1


class BodyBlock:
    """``n`` bodies of the given masses (pitch locked) in a Space with gravity."""

    def __init__(self, masses: list[float], mode: str = "contiguous"):
        self.n = n = len(masses)
        self.space = pymunk.Space()
        self.space.gravity = (0.0, -GRAVITY)
        self.mode = mode
        if mode == "contiguous":
            try:
                self._contiguous(masses)
            except Exception:  # noqa: BLE001 - any failure: the public batch API
                self.mode = "batch"
        if self.mode == "batch":
            self._batch(masses)
        self.step_fn, self._sp = lib.cpSpaceStep, self.space._space
        assert self.pv.shape == (n, 4) and self.force.shape == (n, 2)

    # -- the two layouts ------------------------------------------------------------------
    def _contiguous(self, masses: list[float]) -> None:
        offset = BodyViews._probe(pymunk.Body(1.0, float("inf")))  # doubles before p
        n = self.n
        stride = body_size()
        stride += (-stride) % ALIGN_BYTES
        self._mem = ffi.new("char[]", stride * n + ALIGN_BYTES)
        base = (-int(ffi.cast("uintptr_t", self._mem))) % ALIGN_BYTES
        self._ptrs = [ffi.cast("cpBody *", self._mem + base + k * stride) for k in range(n)]
        for ptr, m in zip(self._ptrs, masses, strict=True):
            lib.cpBodyInit(ptr, m, float("inf"))
        raw = np.frombuffer(ffi.buffer(self._mem), np.uint8)[base:base + stride * n]
        rows = raw.view(np.float64).reshape(n, stride // 8)
        self.pv = rows[:, offset:offset + 4]
        self.force = rows[:, offset + 4:offset + 6]
        # check every body's fields through Chipmunk's setters before handing it to the Space
        probe = np.arange(6 * n, dtype=np.float64).reshape(n, 6) * 1e-3 + 0.5
        for k, ptr in enumerate(self._ptrs):
            x, y, vx, vy, fx, fy = probe[k].tolist()
            lib.cpBodySetPosition(ptr, (x, y))
            lib.cpBodySetVelocity(ptr, (vx, vy))
            lib.cpBodySetForce(ptr, (fx, fy))
        if not (np.array_equal(self.pv, probe[:, 0:4]) and
                np.array_equal(self.force, probe[:, 4:6]) and
                [lib.cpBodyGetMass(p) for p in self._ptrs] == list(masses)):
            raise RuntimeError("cpBody layout not recognised")
        self.pv[:] = 0.0
        self.force[:] = 0.0
        for ptr in self._ptrs:
            lib.cpSpaceAddBody(self._sp_ptr(), ptr)

    def _sp_ptr(self):
        return self.space._space

    def _batch(self, masses: list[float]) -> None:
        self.bodies = [pymunk.Body(m, float("inf")) for m in masses]
        self.space.add(*self.bodies)
        fields = batch.BodyFields.POSITION | batch.BodyFields.VELOCITY
        self._get_buf = batch.Buffer()
        batch.get_space_bodies(self.space, fields, self._get_buf)
        self.pv = np.frombuffer(self._get_buf.float_buf(), np.float64).reshape(self.n, 4)
        self.force = np.zeros((self.n, 2))
        self._set_buf = batch.Buffer()
        self._set_buf.set_float_buf(self.force.reshape(-1))
        self._get = self._iterator(fields, self._get_buf)
        self._set = self._iterator(batch.BodyFields.FORCE, self._set_buf)
        self._each = lib.cpSpaceEachBody
        self._get_fn = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
        self._set_fn = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")

    @staticmethod
    def _iterator(fields, buf):
        data = ffi.new("pmBatchedData *")
        data.fields = fields.value
        data.floatArray = buf._float_arr
        data.intArray = buf._int_arr
        return data

    # -- access ---------------------------------------------------------------------------
    def read(self) -> None:
        """Bring ``pv`` up to date (a no-op when it is a live view)."""
        if self.mode == "batch":
            self._get.floatArray.num = 0
            self._each(self._sp, self._get_fn, self._get)

    def write_force(self) -> None:
        """Hand ``force`` to Chipmunk (a no-op when it is a live view)."""
        if self.mode == "batch":
            arr = self._set.floatArray
            arr.num = 0
            self._each(self._sp, self._set_fn, self._set)
            arr.num = 2 * self.n

    def step(self, dt: float) -> None:
        self.step_fn(self._sp, dt)

    def set_state(self, k: int, x: float, y: float, vx: float, vy: float) -> None:
        """Position [m] and velocity [m/s] of body k."""
        if self.mode == "batch":
            b = self.bodies[k]
            b.position, b.velocity = (x, y), (vx, vy)
        else:
            self.pv[k] = (x, y, vx, vy)

    def set_states(self, rows: np.ndarray, values: np.ndarray) -> None:
        """(x, y, vx, vy) of the bodies ``rows`` from ``values`` (len(rows), 4)."""
        if self.mode == "batch":
            for k, v in zip(rows.tolist(), values.tolist(), strict=True):
                self.set_state(k, *v)
        else:
            self.pv[rows] = values

    def set_vx(self, k: int, vx: float) -> None:
        """Horizontal velocity of body k [m/s]."""
        if self.mode == "batch":
            b = self.bodies[k]
            b.velocity = (vx, b.velocity.y)
        else:
            self.pv[k, 2] = vx

    def __del__(self):
        # Chipmunk's cpSpaceDestroy touches every body: take ours out while they exist
        if getattr(self, "mode", None) == "contiguous" and hasattr(self, "_ptrs"):
            sp = self.space._space
            for ptr in self._ptrs:
                if lib.cpBodyGetSpace(ptr) != ffi.NULL:
                    lib.cpSpaceRemoveBody(sp, ptr)
