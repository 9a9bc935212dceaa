"""The unknown-ground probe's parts (experiments/studies/unknown_residual.py)."""

import numpy as np
import pytest

from experiments.studies.unknown_residual import RUN, inputs_outputs, main, running_mean


def test_inputs_are_the_clocks_and_the_first_bin_outputs_the_rest():
    rng = np.random.default_rng(0)
    d = {"binned": rng.normal(size=(5, 40, 6)).astype(np.float32),
         "clock": rng.normal(size=(5, 4)), "prev_clock": rng.normal(size=(5, 4))}
    x, y = inputs_outputs(d)
    assert x.shape == (5, 4 + 4 + 6) and y.shape == (5, 19 * 6)
    pooled = d["binned"].astype(np.float64).reshape(5, 20, 2, 6).mean(axis=2)
    np.testing.assert_allclose(x[:, 8:], pooled[:, 0], rtol=1e-6)
    np.testing.assert_allclose(y, pooled[:, 1:].reshape(5, -1), rtol=1e-6)


def test_running_mean_stays_inside_each_episode():
    score = np.arange(2 * RUN, dtype=float)
    episode = np.repeat([0, 1], RUN)
    out = running_mean(score, episode)
    assert out.tolist() == [np.mean(score[:RUN]), np.mean(score[RUN:])]
    assert running_mean(score[:RUN - 1], episode[:RUN - 1]).size == 0


def test_a_folder_without_the_cache_is_refused_by_name(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--cache", str(tmp_path)])
    assert "clock_data_v1_seed1_n" in capsys.readouterr().err
