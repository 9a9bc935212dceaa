"""cffi build script of the stride kernel (``_stride.c``), run at install by setuptools
(``setup.py``: ``cffi_modules``), as pymunk builds Chipmunk; the result is the extension module
``rhex_gym.physics._stride_kernel``, carried in a built wheel.

The module records the SHA-256 of the source it was built from, so that ``kernel.py`` can tell
a stale build (an editable install whose ``_stride.c`` changed since) and refuse it. The
extension is optional: without a C compiler the install goes on, and the envs run the
reference loop (with a warning).
"""

from __future__ import annotations

import hashlib
import re
import sys
from pathlib import Path

from cffi import FFI

SOURCE = Path(__file__).with_name("_stride.c")
MODULE = "rhex_gym.physics._stride_kernel"
# No fast math, no fused multiply-add: the kernel must round as Python's floats do.
FLAGS = [] if sys.platform == "win32" else ["-ffp-contract=off", "-fno-fast-math"]
PUBLIC_TYPES = ("rhex_robot", "rhex_space_step", "rhex_batch")
ENTRY_POINTS = """
int64_t rhex_run(rhex_batch *b, int64_t i0, int64_t i1);
void rhex_read_state(const rhex_batch *b, double *out);
int64_t rhex_stride_obs(const double *samples, int64_t n, int64_t m, const int64_t *cols,
                        int64_t g_n, const double *start_errors, const double *sample_ref,
                        double period, double *rms, double *poincare, double *angle_out,
                        double *speed_out, double *ref_speed_out);
const char *rhex_source_sha256(void);
"""


def source_digest(text: str) -> str:
    """SHA-256 of the kernel's source text (UTF-8)."""
    return hashlib.sha256(text.encode()).hexdigest()


def declarations(text: str) -> str:
    """The source's typedefs (struct and function pointer), for ``FFI.cdef``."""
    found = re.findall(r"^typedef (?:struct \{.*?\} \w+|void \(\*\w+\)\([^)]*\));", text,
                       re.S | re.M)
    named = {re.search(r"(\w+)(?:\)\(|;$)", t).group(1): t for t in found}
    missing = set(PUBLIC_TYPES) - set(named)
    if missing:  # pragma: no cover - the source is ours
        raise RuntimeError(f"{SOURCE.name}: no typedef of {sorted(missing)}")
    text = "\n".join(named[k] for k in PUBLIC_TYPES)
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


def make_builder() -> FFI:
    text = SOURCE.read_text()
    ffi = FFI()
    ffi.cdef(declarations(text) + ENTRY_POINTS)
    digest = source_digest(text)
    stamp = f'\nconst char *rhex_source_sha256(void) {{ return "{digest}"; }}\n'
    libraries = [] if sys.platform == "win32" else ["m"]
    ffi.set_source(MODULE, text + stamp, extra_compile_args=FLAGS, libraries=libraries,
                   optional=True)
    return ffi


ffibuilder = make_builder()

if __name__ == "__main__":  # build in place: python rhex_gym/physics/_stride_build.py
    ffibuilder.compile(tmpdir=str(SOURCE.parent.parent), verbose=True)
