"""The compiled substep's build, cache and fallback (its physics: tests/test_vector_env.py)."""

import os
import shlex
import shutil

import numpy as np
import pytest

from rhex_gym import _substep_kernel
from rhex_gym.vector_env import BipedRHexVectorEnv

needs_cc = pytest.mark.skipif(
    shutil.which(shlex.split(os.environ.get("CC") or "cc")[0]) is None, reason="no C compiler")


@pytest.fixture
def fresh_kernel(monkeypatch, tmp_path):
    """An empty cache folder and no kernel loaded yet (restored afterwards)."""
    monkeypatch.setenv("RHEX_GYM_CACHE", str(tmp_path))
    _substep_kernel._load.cache_clear()
    _substep_kernel._warn_once.cache_clear()
    yield tmp_path
    _substep_kernel._load.cache_clear()
    _substep_kernel._warn_once.cache_clear()


@needs_cc
def test_the_kernel_is_built_once_per_source(fresh_kernel):
    source = _substep_kernel.SOURCE.read_text()
    first = _substep_kernel.build(source, fresh_kernel)
    stamp = first.stat().st_mtime_ns
    assert _substep_kernel.build(source, fresh_kernel) == first
    assert first.stat().st_mtime_ns == stamp  # reused, not rebuilt
    other = _substep_kernel.build(source + "\n/* another source */\n", fresh_kernel)
    assert other != first and other.exists()
    assert sorted(p.name for p in fresh_kernel.iterdir()) == sorted([first.name, other.name])


def test_without_a_compiler_auto_falls_back_to_numpy_and_c_raises(fresh_kernel, monkeypatch):
    monkeypatch.setenv("CC", str(fresh_kernel / "no-such-compiler"))
    with pytest.raises(RuntimeError, match="substep='c'.*not available"):
        BipedRHexVectorEnv(num_envs=2, substep="c")
    with pytest.warns(RuntimeWarning, match="numpy substep"):
        env = BipedRHexVectorEnv(num_envs=2, substep="auto")
    assert env.substep == "numpy" and env.vsim.kernel is None
    env.reset(seed=0)
    obs, *_ = env.step(np.array([1, 1]))
    assert np.isfinite(obs).all()


@needs_cc
def test_a_compiler_error_is_reported(fresh_kernel):
    with pytest.raises(RuntimeError, match="failed on _substep.c"):
        _substep_kernel.build("this is not C", fresh_kernel)
    assert list(fresh_kernel.iterdir()) == []  # nothing half-written is left


def test_bad_substep_names_the_field(monkeypatch):
    with pytest.raises(ValueError, match=r"substep: must be one of .*'fortran'"):
        BipedRHexVectorEnv(num_envs=2, substep="fortran")
    monkeypatch.setenv(_substep_kernel.ENV_VAR, "fast")
    with pytest.raises(ValueError, match=r"\$RHEX_GYM_SUBSTEP: must be one of .*'fast'"):
        BipedRHexVectorEnv(num_envs=2)
    monkeypatch.setenv(_substep_kernel.ENV_VAR, "numpy")
    assert BipedRHexVectorEnv(num_envs=2).substep == "numpy"


@needs_cc
def test_the_argument_wins_over_the_environment_variable(monkeypatch):
    monkeypatch.setenv(_substep_kernel.ENV_VAR, "numpy")
    assert BipedRHexVectorEnv(num_envs=2, substep="c").substep == "c"


@needs_cc
def test_the_kernel_checks_the_arrays_it_is_given():
    from rhex_gym.vector_sim import check_kernel_shapes

    kernel = _substep_kernel.load("c")
    with pytest.raises(TypeError, match="energy must be contiguous float64.*float32"):
        kernel.pointer("energy", np.zeros(4, np.float32))
    with pytest.raises(TypeError, match="hx must be contiguous"):
        kernel.pointer("hx", np.zeros((2, 4))[:, ::2])
    with pytest.raises(ValueError, match=r"fields missing \['a', 'a1', 'active'"):
        kernel.batch({}, {}, {})
    env = BipedRHexVectorEnv(num_envs=2)
    env.reset(seed=0)
    vsim = env.vsim
    with pytest.raises(TypeError, match="td must be an array of int64_t, got float64"):
        scalars = {k: 0 for k, v in kernel.ffi.typeof("rhex_batch").fields
                   if v.type.kind == "primitive"}
        dtypes = {"double *": float, "int64_t *": np.int64, "uint8_t *": bool}
        arrays = {k: np.zeros(1, dtypes[v.type.cname])
                  for k, v in kernel.ffi.typeof("rhex_batch").fields
                  if v.type.kind == "pointer" and k not in ("pv", "force")}
        kernel.batch({k: v for k, v in scalars.items() if not k.endswith("_stride")},
                     {**arrays, "td": np.zeros((2, 2))},
                     {"pv": vsim.block.pv, "force": vsim.block.force})
    with pytest.raises(ValueError, match=r"inc must have shape \(2, 2\), got \(2, 3\)"):
        check_kernel_shapes({"inc": np.zeros((2, 3), bool)}, 2, 10, 1, 1, 1)
