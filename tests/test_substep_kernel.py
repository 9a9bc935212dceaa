"""The compiled substep's build, cache and fallback (its physics: tests/test_vector_env.py)."""

import numpy as np
import pytest

from rhex_gym import _substep_kernel
from rhex_gym.vector_env import BipedRHexVectorEnv


@pytest.fixture
def fresh_kernel(monkeypatch, tmp_path):
    """An empty cache folder and no kernel loaded yet (restored afterwards)."""
    monkeypatch.setenv("RHEX_GYM_CACHE", str(tmp_path))
    _substep_kernel._load.cache_clear()
    _substep_kernel._warn_once.cache_clear()
    yield tmp_path
    _substep_kernel._load.cache_clear()
    _substep_kernel._warn_once.cache_clear()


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
    assert BipedRHexVectorEnv(num_envs=2, substep="c").substep == "c"  # the argument wins


def test_the_kernel_checks_the_arrays_it_is_given():
    kernel = _substep_kernel.load("c")
    with pytest.raises(TypeError, match="energy must be contiguous float64.*float32"):
        kernel.pointer("energy", np.zeros(4, np.float32))
    with pytest.raises(TypeError, match="hx must be contiguous"):
        kernel.pointer("hx", np.zeros((2, 4))[:, ::2])
