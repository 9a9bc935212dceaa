"""Batched stride features (``wrappers.core.features``) against the classifier's own, bit for
bit."""

import math

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.physics.sim import StrideBlock, StrideTrace
from wrappers.core.classifier import TerrainClassifier
from wrappers.core.features import batch_features
from wrappers.core.markers import _pairwise, marker_distances, resample_bins, stride_errors
from wrappers.core.matchers import distance_margin
from wrappers.core.poincare import noise_from_errors, poincare_from_errors
from wrappers.core.table import MarkerTable
from wrappers.gym.observation import DEFAULT_TABLE
from wrappers.gym.vector_observation import VectorTerrainLabelObservation


def test_pairwise_is_numpys_summation_order():
    """Pins the order in which ``np.add.reduceat`` sums a bin of ``resample_bins`` (numpy's
    DOUBLE_pairwise_sum); a numpy that sums otherwise fails here, and the batched bins would
    then differ from resample_bins in the last bit."""
    rng = np.random.default_rng(0)
    for n in [*range(1, 40), 63, 64, 65, 127, 128, 129, 130, 200, 257, 300]:
        x = rng.normal(size=(n, 5)) * 10.0 ** rng.uniform(-3, 3, size=5)
        want = np.add.reduceat(x, [0], axis=0)[0]
        got = x[0] + _pairwise(list(x[1:])) if n > 1 else x[0]
        assert np.array_equal(got, want), n


def random_strides(rng, m, n_strides, shared_clock=True, blocks=False):
    """Strides as the vector env gives them: views into (m + 1, 2, G) arrays; with ``blocks``,
    ``StrideTrace``s that name their column of a ``StrideBlock``."""
    scale = 10.0 ** rng.uniform(-3, 0)
    angle = rng.normal(size=(m + 1, 2, n_strides)) * scale
    speed = rng.normal(size=(m, 2, n_strides)) * scale
    ref_a, ref_s = rng.normal(size=(m, 2)), rng.normal(size=(m, 2))
    block = StrideBlock(angle[:-1], speed, ref_a, ref_s)
    out = []
    for g in range(n_strides):
        data = {"hip_angle": angle[:-1, :, g],
                "ref_angle": ref_a if shared_clock or blocks else rng.normal(size=(m, 2)),
                "hip_speed": speed[:, :, g], "ref_speed": ref_s}
        out.append(StrideTrace(data, (block, g)) if blocks else data)
    return out


@pytest.mark.parametrize("m", [20, 99, 100, 150, 600, 601, 1300])
def test_batch_features_equal_the_per_stride_functions(m):
    rng = np.random.default_rng(m)
    for trial in range(6):
        strides = random_strides(rng, m, 70, shared_clock=trial % 2 == 0, blocks=trial >= 4)
        if trial == 5:  # a subset of a block's columns, not in order
            strides = [strides[i] for i in (3, 0, 1, 2, 9, *range(20, 70))]
        if trial in (3, 5):  # a NaN sample: the noise estimate and the bins see it alike
            strides[5]["hip_angle"][7, 1] = math.nan
        entries = rng.normal(size=(6, 100, 4))
        for s, f in zip(strides, batch_features(strides, 100, 20, entries), strict=True):
            e = stride_errors(s)
            marker = resample_bins(e, 100)
            assert np.array_equal(f.marker, marker, equal_nan=True)
            assert np.array_equal(f.sample, poincare_from_errors(e, 20), equal_nan=True)
            sigma = noise_from_errors(e)
            assert f.sigma == sigma or (math.isnan(sigma) and math.isnan(f.sigma))
            scores = marker_distances(marker, entries)
            assert np.array_equal(f.scores, scores, equal_nan=True)
            order = np.argsort(scores, kind="stable")
            assert np.array_equal(f.order, order)
            margin = distance_margin(scores, order)
            assert f.margin == margin or (math.isnan(margin) and math.isnan(f.margin))


def test_batch_features_refuse_strides_of_different_lengths():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"as many samples each, got \[40, 50\]"):
        batch_features(random_strides(rng, 40, 2) + random_strides(rng, 50, 1), 100)


def test_update_refuses_features_of_another_k():
    rng = np.random.default_rng(0)
    clf = TerrainClassifier(MarkerTable.load(DEFAULT_TABLE))
    stride = random_strides(rng, 600, 1)[0]
    (f,) = batch_features([stride], 50)
    with pytest.raises(ValueError, match="features of K=50"):
        clf.update(stride, f)


def labels_of(kw, wrapper_kw, batched, steps, actions, calls=None):
    env = VectorTerrainLabelObservation(gym.make_vec(
        "rhex_gym:BipedRHex-v2", num_envs=8, vectorization_mode="vector_entry_point",
        max_episode_steps=40, **kw), **wrapper_kw)
    if not batched:
        env._features = lambda rows, traces: {}
    if calls is not None:  # count the strides whose Eq. 9 came with their features
        update = env.classifiers[0].__class__.update

        def counted(self, stride, features=None):
            calls.append(features is not None and features.scores is not None)
            return update(self, stride, features)

        for c in env.classifiers:
            c.update = counted.__get__(c)
    obs, _ = env.reset(seed=3)
    out = [obs]
    for k in range(steps):
        obs, _, _, _, info = env.step(actions(k))
        out += [obs, *info["terrain_label"].values(), info["_terrain_label"]]
    return out, [[vars(h) for h in c.history] for c in env.classifiers]


@pytest.mark.parametrize("wrapper_kw", [{}, {"unknown": True}, {"mode": "dynamic"}])
def test_vector_labels_are_the_same_with_batched_features(wrapper_kw):
    rng = np.random.default_rng(1)
    plan = rng.integers(0, 9, (60, 8))
    plan[:, :4] = 1  # half the sub-envs keep the default gait: batches of 4 to 8 strides

    def actions(k):
        return plan[k // 4]

    kw = {"track": "mixed"}
    calls: list[bool] = []
    a, hist_a = labels_of(kw, wrapper_kw, True, 24, actions, calls)
    if wrapper_kw.get("mode") != "dynamic":  # static: most strides scored in a batch
        assert sum(calls) > len(calls) / 2, (sum(calls), len(calls))
    b, hist_b = labels_of(kw, wrapper_kw, False, 24, actions)
    assert all(np.array_equal(x, y, equal_nan=np.asarray(x).dtype.kind in "fc")
               for x, y in zip(a, b, strict=True))  # NaN equal in float arrays; names as str
    for ca, cb in zip(hist_a, hist_b, strict=True):  # every StrideLabel field, NaN equal
        assert len(ca) == len(cb)
        for ha, hb in zip(ca, cb, strict=True):
            assert ha.keys() == hb.keys()
            assert all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
                       for x, y in zip(ha.values(), hb.values(), strict=True)), (ha, hb)
    assert sum(h["steady"] for c in hist_a for h in c) > 40  # labelled strides were compared
