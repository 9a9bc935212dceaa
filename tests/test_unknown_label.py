"""Out-of-table detection in static mode (issue 16): synthetic markers (noise-free and noisy),
the noise statistics of the limit, then one env walk."""

import math

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from tests.synthetic import N, make_stride, shape, walk
from tests.test_classifier import synthetic_table
from wrappers import TerrainLabelObservation
from wrappers.core.classifier import UNKNOWN, TerrainClassifier, noise_eq9
from wrappers.core.coverage import (
    NEIGHBOUR_CORR,
    bin_noise,
    entry_spread,
    table_distance,
    unknown_limit,
)
from wrappers.core.markers import add_sensor_noise, marker_noise
from wrappers.core.matchers import stiffness_estimate

# synthetic_table(): levels 0, 1, 2, 3 at 30000, 15000, 8000, 5000 N/m; shape() is linear in
# the level, so the entries lie on one straight chain


def last_label(level_or_errors, unknown=True, strides=6):
    clf = TerrainClassifier(synthetic_table(), unknown=unknown)
    if isinstance(level_or_errors, float):
        seq, _ = walk([level_or_errors], strides)
    else:
        seq = [make_stride(level_or_errors)] * strides
    out = [clf.update(s) for s in seq]
    assert out[-1].steady
    return out[-1]


def off_chain(level: float) -> np.ndarray:
    """The pattern of ``level`` plus a speed component no entry has (a fifth harmonic)."""
    e = shape(level)
    ph = np.arange(N) / N * 2 * np.pi
    e[:, 2] += 0.3 * np.sin(5 * ph)
    e[:, 3] += 0.3 * np.cos(5 * ph)
    return e


@pytest.mark.parametrize("level", [0.0, 2.0, 3.0])
def test_a_ground_of_the_table_is_not_unknown(level):
    lab = last_label(level)
    assert not lab.unknown and not lab.extrapolated
    assert lab.stride_label == lab.held_label == [0.0, 1.0, 2.0, 3.0].index(level)


def test_a_ground_between_two_entries_is_covered_and_interpolated():
    lab = last_label(1.5)
    assert lab.distance > lab.unknown_limit  # far from every entry...
    assert lab.table_distance < lab.unknown_limit  # ...but on the segment between two
    assert not lab.unknown and not lab.extrapolated and lab.stride_label in (1, 2)
    assert lab.estimate == pytest.approx(math.sqrt(15000.0 * 8000.0))


@pytest.mark.parametrize("level", [-1.0, 4.0, 6.0])
def test_a_ground_beyond_the_end_entries_is_unknown_and_extrapolated(level):
    lab = last_label(level)
    assert lab.unknown and lab.extrapolated
    assert lab.stride_label == lab.held_label == UNKNOWN
    # clipped at the table's end
    assert lab.estimate == pytest.approx(30000.0 if level < 0 else 5000.0)


def test_a_ground_off_the_chain_is_unknown_but_not_extrapolated():
    lab = last_label(off_chain(1.5))
    assert lab.unknown and not lab.extrapolated and lab.stride_label == UNKNOWN


def test_default_keeps_the_labels_and_skips_the_test():
    lab = last_label(6.0, unknown=False)  # the unknown test is opt-in (it costs time)
    assert not lab.unknown and lab.stride_label == lab.held_label == 3  # the nearest entry
    assert last_label(6.0, unknown=True).unknown


def test_held_label_stays_unknown_through_a_transient():
    seq, _ = walk([6.0, 0.0], 12, decay=0.5)
    clf = TerrainClassifier(synthetic_table(), unknown=True)
    out = [clf.update(s) for s in seq]
    assert out[11].held_label == UNKNOWN
    first_transient = next(o for o in out[12:] if not o.steady)
    assert first_transient.held_label == UNKNOWN and not first_transient.unknown
    assert out[-1].held_label == 0 and not out[-1].unknown


def test_unknown_needs_static_mode():
    with pytest.raises(ValueError, match="unknown=True is for static mode"):
        TerrainClassifier(None, mode="dynamic", k=50, unknown=True)


def test_stiffness_overshoot_and_table_distance():
    a, b = np.zeros((5, 4)), np.ones((5, 4))
    markers, k = np.stack([a, b]), np.array([20000.0, 5000.0])
    est, over = stiffness_estimate(-b, markers, k, np.array([10.0, 20.0]))
    # the projection lies one a-to-b length (Eq. 9) beyond a
    assert est == pytest.approx(20000.0) and over == pytest.approx(10.0)
    assert stiffness_estimate(0.5 * b, markers, k, np.ones(2))[1] == 0.0
    d, i, j = table_distance(0.5 * b, markers, np.array([5.0, 5.0]))
    assert d == pytest.approx(0.0) and {i, j} == {0, 1}
    assert table_distance(-b, markers, np.array([10.0, 20.0]))[0] == pytest.approx(10.0)
    assert entry_spread(a, np.stack([a + 1, a - 1])) == pytest.approx(10.0)
    assert entry_spread(a, np.zeros((0, 5, 4))) == 0.0


def test_wrapper_unknown_slot_on_a_stiffer_ground_than_table1():
    def make(unknown):
        env = gym.make("rhex_gym:BipedRHex-v2", track="uniform:100000", gaits=["default"])
        return TerrainLabelObservation(env, table="table1", unknown=unknown)

    old, env = make(False), make(True)
    assert env.observation_space.shape[0] == old.observation_space.shape[0] + 1
    assert env.terrain_names == old.terrain_names + ["unknown"]
    env.reset(seed=0)
    names, steady = [], []
    for _ in range(8):
        obs, *_, info = env.step(0)
        names.append(info["terrain_label"]["name"])
        steady.append(info["terrain_label"]["steady"])
    assert steady[-1] and names[-1] == "unknown" and info["terrain_label"]["unknown"]
    n = env.n_labels
    onehot = obs[-(n + 6):-6]
    assert onehot[-1] == 1.0 and onehot[:-1].sum() == 0.0
    assert "k30000" not in [m for m, s in zip(names, steady, strict=True) if s]
    with pytest.raises(ValueError, match="unknown=True is for static mode"):
        TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"), mode="dynamic",
                                unknown=True)


def test_vector_wrapper_unknown_slot():
    from wrappers.gym.vector_observation import VectorTerrainLabelObservation

    def make(unknown):
        return VectorTerrainLabelObservation(gym.make_vec(
            "rhex_gym:BipedRHex-v2", num_envs=2, vectorization_mode="vector_entry_point",
            track="uniform:100000", gaits=["default"]), table="table1", unknown=unknown)

    old, env = make(False), make(True)
    assert env.single_observation_space.shape[0] == old.single_observation_space.shape[0] + 1
    assert env.terrain_names[-1] == "unknown"
    env.reset(seed=0)
    for _ in range(8):
        obs, *_, info = env.step(np.zeros(2, np.int64))
    lab = info["terrain_label"]
    assert lab["steady"].all() and lab["unknown"].all() and (lab["held_label"] == UNKNOWN).all()
    assert (obs[:, -(env.n_labels + 6):-6].argmax(axis=1) == env.n_labels - 1).all()


def test_unknown_limit_matches_the_noisy_eq9_statistics():
    """Monte Carlo of add_sensor_noise's marker noise (wrappers.core.markers.marker_noise): the
    noisy table distance of a known ground has the mean and standard deviation that
    coverage.unknown_limit assumes, and exceeds the limit rarely, with and without an offset."""
    n, k, period, sigma = 600, 100, 0.001, 0.002
    noise = marker_noise(np.random.default_rng(0), n, k, sigma, period, 4000)
    s = bin_noise(noise_eq9(sigma, n, k, period), k)
    assert np.sqrt((np.linalg.norm(noise, axis=2) ** 2).mean()) == pytest.approx(s, rel=0.02)
    sd_assumed = s * math.sqrt((1 - math.pi / 4) * (k + 2 * NEIGHBOUR_CORR * (k - 1)))
    for offset in (0.0, 0.5 * s, 2.0 * s):  # per bin, spread over the four channels
        point = np.zeros((k, 4))
        delta = np.full((k, 4), offset / 2)
        d = np.linalg.norm(noise + delta, axis=2).sum(axis=1)
        rel = offset / np.linalg.norm(np.ones((k, 4)), axis=1).sum() * k  # allowance = offset
        limit = unknown_limit(point + 1.0, 0.0, s, rel, 3.0)
        mean = np.sqrt(offset ** 2 + math.pi / 4 * s * s) * k
        assert d.mean() == pytest.approx(mean, rel=0.01)
        assert d.std() <= sd_assumed * 1.05  # largest without an offset
        assert (d > limit).mean() <= 0.005  # a 3 sd margin: 0.13% for a normal sum
    assert np.linalg.norm(noise, axis=2).sum(axis=1).std() == pytest.approx(sd_assumed,
                                                                            rel=0.05)
    # without noise the limit is the noise-free allowance
    assert unknown_limit(np.ones((k, 4)), 2.0, 0.0, 0.05, 3.0) == pytest.approx(
        0.05 * 2.0 * k + 3.0 * 2.0)


def test_unknown_under_sensor_noise():
    """Hip-encoder noise of 2 mrad puts about 15 of Eq. 9 noise distance between a noisy
    marker and its entry (synthetic table, K = 50): the limit must follow the noise floor, not
    three times the distance between two noisy markers (about 70, which hid every unknown
    ground), so a ground well beyond the table stays unknown and the table's own grounds do
    not become unknown."""
    rng = np.random.default_rng(1)
    known_steady = known_unknown = 0
    for level, want in ((0.0, False), (2.0, False), (1.5, False), (6.0, True), (-3.0, True)):
        clf = TerrainClassifier(synthetic_table(), unknown=True)
        seq, _ = walk([level], 40)
        out = [clf.update(add_sensor_noise(s, 0.002, rng)) for s in seq]
        steady = [o for o in out if o.steady]
        assert len(steady) >= 30, level
        assert all(o.unknown_limit < 30.0 for o in steady)
        assert all((o.stride_label == UNKNOWN) == o.unknown for o in steady)
        if want:  # table distance about 46: 20 sd beyond the limit
            assert all(o.unknown for o in steady), level
        else:  # a 3 sd margin: about 0.13% of a known ground's strides are unknown
            known_steady += len(steady)
            known_unknown += sum(o.unknown for o in steady)
    assert known_unknown <= 0.02 * known_steady
