"""The classifier on synthetic periodic signals: no physics."""

import math

import numpy as np
import pytest

from tests.synthetic import GAIT, make_stride, shape, walk
from wrappers.core.classifier import TerrainClassifier, gap_fill
from wrappers.core.markers import add_sensor_noise, stride_marker
from wrappers.core.matchers import LdaMatcher, TemplateMatcher, interpolate_stiffness
from wrappers.core.table import MarkerTable, TableEntry

LEVELS = [0.0, 1.0, 2.0, 3.0]
STIFFNESS = [30000.0, 15000.0, 8000.0, 5000.0]


def synthetic_table(levels=LEVELS, k=50, gait=GAIT, samples=True) -> MarkerTable:
    t = MarkerTable(k)
    for i, lv in enumerate(levels):
        m = stride_marker(make_stride(shape(lv)), k)
        t.add(TableEntry(m, tuple(gait), i, f"level {lv}", STIFFNESS[i],
                         np.repeat(m[None], 4, axis=0) if samples else np.zeros((0, k, 4))))
    return t


def test_gap_fill():
    labels = [0, 0, 5, 5, 1, 1, 1, 9, 2, 2, 7]
    steady = [1, 1, 0, 0, 1, 1, 1, 0, 1, 1, 0]
    assert list(gap_fill(labels, steady)) == [0, 0, 1, 1, 1, 1, 1, 2, 2, 2, 2]
    assert list(gap_fill([3, 4], [0, 0])) == [-1, -1]


@pytest.mark.parametrize("matcher", ["template", "learned"])
def test_static_classification_of_piecewise_walk(matcher):
    strides, truth = walk([2.0, 0.0, 3.0, 1.0], 10)
    clf = TerrainClassifier(synthetic_table(), mode="static", matcher=matcher)
    out = [clf.update(s) for s in strides]
    want = [LEVELS.index(lv) for lv in truth]
    steady = [o.steady for o in out]
    assert all(o.stride_label == w for o, w in zip(out, want, strict=True) if o.steady)
    assert sum(steady) >= 28
    filled = gap_fill([o.stride_label for o in out], steady)
    assert list(filled[1:]) == want[1:]  # stride 0 has no predecessor: always a transient
    assert all(0 <= o.margin <= 1 for o in out)
    assert out[5].held_label == out[5].stride_label  # steady: held = current


def test_held_label_during_transient_is_the_previous_steady_one():
    strides, _ = walk([0.0, 3.0], 8)
    clf = TerrainClassifier(synthetic_table(), mode="static")
    out = [clf.update(s) for s in strides]
    assert not out[8].steady and out[8].held_label == 0


def test_stiffness_interpolation_between_entries():
    a, b = np.zeros((5, 4)), np.ones((5, 4))
    markers = np.stack([a, b])
    k = np.array([20000.0, 5000.0])
    mid = interpolate_stiffness(0.5 * b, markers, k, np.array([1.0, 1.0]))
    assert mid == pytest.approx(math.sqrt(20000.0 * 5000.0))  # halfway in log k
    assert interpolate_stiffness(-b, markers, k, np.array([0.0, 1.0])) == pytest.approx(20000)
    assert math.isnan(interpolate_stiffness(a, markers, np.full(2, np.nan), np.zeros(2)))


def test_dynamic_mode_builds_one_entry_per_ground():
    strides, truth = walk([0.0, 2.0, 3.0, 1.0], 12)
    clf = TerrainClassifier(None, mode="dynamic", k=50)
    out = [clf.update(s) for s in strides]
    clf.finish()
    assert len(clf.table) == 4
    labels = np.array([h.stride_label for h in clf.history])
    steady = np.array([o.steady for o in out])
    truth = np.array(truth)
    for lv in set(truth.tolist()):  # each ground got one label, distinct from the others
        assert len(set(labels[(truth == lv) & steady].tolist())) == 1
    assert len(set(labels[steady].tolist())) == 4


def test_dynamic_mode_recognises_a_ground_seen_before():
    strides, _ = walk([0.0, 2.0, 0.0, 2.0], 12)
    clf = TerrainClassifier(None, mode="dynamic", k=50)
    out = [clf.update(s) for s in strides]
    clf.finish()
    assert len(clf.table) == 2
    assert out[30].stride_label == out[6].stride_label
    assert out[42].stride_label == out[18].stride_label


def test_gait_switch_is_not_a_new_terrain():
    gait_b = np.array([0.75, 0.6, 0.9, 0.0])
    first, _ = walk([1.0], 12)
    second, _ = walk([1.0], 12, gait=gait_b)  # same ground, the agent changed gait
    for s in second:  # the other gait has another limit cycle on the same ground
        s["hip_angle"] = s["hip_angle"] + 0.02 * np.sin(np.arange(len(s["t"])) / 50)[:, None]
    clf = TerrainClassifier(None, mode="dynamic", k=50)
    out = [clf.update(s) for s in first + second]
    clf.finish()
    assert len(clf.table) == 2  # one entry per gait...
    assert len(clf.table.terrain_ids) == 1  # ...of one terrain
    assert out[-1].held_label == out[10].held_label


def test_static_mode_matches_only_entries_of_the_gait_in_use():
    gait_b = np.array([0.75, 0.6, 0.9, 0.0])
    table = synthetic_table()
    m = stride_marker(make_stride(shape(2.0)), 50)
    table.add(TableEntry(m, tuple(gait_b), 7, "other-gait", 1000.0))
    clf = TerrainClassifier(table, mode="static")
    strides, _ = walk([2.0], 5)
    assert {clf.update(s).stride_label for s in strides[2:]} == {2}
    clf.reset()
    strides_b, _ = walk([2.0], 5, gait=gait_b)
    assert {clf.update(s).stride_label for s in strides_b[2:]} == {7}


def test_learned_matcher_beats_template_when_noise_hides_in_speed():
    rng = np.random.default_rng(0)
    table = synthetic_table(levels=[0.0, 0.3], samples=True)
    marks = [table.entries[i].marker for i in range(2)]
    t = TemplateMatcher().fit(np.array(marks), [], [], 0.001)
    lda = LdaMatcher().fit(np.array(marks), [e.samples for e in table.entries], [0.6, 0.6],
                           0.001)
    ok_t = ok_l = 0
    for j, lv in enumerate([0.0, 0.3] * 40):
        noisy = stride_marker(add_sensor_noise(make_stride(shape(lv)), 0.01, rng), 50)
        ok_t += int(np.argmin(t.scores(noisy)) == j % 2)
        ok_l += int(np.argmin(lda.scores(noisy)) == j % 2)
    assert ok_l > ok_t and ok_l >= 70


def test_invalid_classifier_arguments():
    with pytest.raises(ValueError, match="static mode needs"):
        TerrainClassifier(None, mode="static")
    with pytest.raises(ValueError, match="mode must be"):
        TerrainClassifier(synthetic_table(), mode="psychic")
    with pytest.raises(ValueError, match="matcher must be"):
        TerrainClassifier(synthetic_table(), matcher="oracle")


def test_period_2_ground_is_matched_by_its_mean_over_the_cycle():
    from wrappers.core.poincare import SteadyDetector

    k = 50
    pair = [stride_marker(make_stride(shape(lv)), k) for lv in (0.7, 1.3)]  # alternates
    table = synthetic_table([0.0, 2.0], k)
    cycle_mean = np.mean(pair, axis=0)
    table.add(TableEntry(cycle_mean, tuple(GAIT), 2, "period-2 ground", 12000.0,
                         np.repeat(cycle_mean[None], 4, axis=0)))
    strides = [make_stride(shape(0.7 if i % 2 == 0 else 1.3)) for i in range(12)]
    paper = TerrainClassifier(table)
    assert not any(paper.update(s).steady for s in strides)
    clf = TerrainClassifier(table, detector=SteadyDetector(max_period=2))
    out = [clf.update(s) for s in strides]
    assert all(o.steady and o.stride_label == 2 for o in out[2:])
