"""A clock the table lacks (issue 16, any gait): its entries simulated once, at its first
steady stride. Synthetic strides for the classifier's logic, then env walks."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.bridge.clock_entries import ClockEntries, clock_entries_for, marker_simulation
from rhex_gym.bridge.marker_tables import box_gaits, simulate_marker
from rhex_gym.world.gait import Gait
from rhex_gym.world.gaits import CONTINUOUS_RANGES, continuous_from_gait
from tests.synthetic import make_stride, shape, walk
from tests.test_classifier import LEVELS, STIFFNESS, synthetic_table
from wrappers import TerrainLabelObservation
from wrappers.core.classifier import TerrainClassifier
from wrappers.core.markers import stride_marker
from wrappers.core.table import MarkerTable, gait_key
from wrappers.gym.vector_observation import VectorTerrainLabelObservation

OTHER = np.array([0.8, 0.65, 1.1, 0.05])  # a clock synthetic_table() has no entry for


def grounds_table() -> MarkerTable:
    """synthetic_table() with its grounds named in the metadata, in the reverse of the ids'
    order (a saved table's JSON metadata is sorted by name, not by id)."""
    t = synthetic_table()
    t.metadata["grounds"] = {f"level {lv}": {"stiffness": k, "level": lv}
                             for lv, k in reversed(list(zip(LEVELS, STIFFNESS, strict=True)))}
    t.metadata["grounds"]["no entry"] = {"stiffness": 1.0, "level": 9.0}  # no slot: skipped
    return t


class FakeSimulation:
    """The env's simulate_marker for synthetic grounds: the marker of shape(level); level 3
    'falls' (None)."""

    def __init__(self):
        self.calls = []

    def __call__(self, gait, ground, k, n_steady):
        self.calls.append((tuple(gait), ground["level"]))
        if ground["level"] == 3.0:
            return None
        m = stride_marker(make_stride(shape(ground["level"]), np.asarray(gait)), k)
        return m, np.repeat(m[None], n_steady, axis=0)


def test_clock_entries_one_per_ground_that_holds_with_the_tables_ids():
    table, sim = grounds_table(), FakeSimulation()
    entries = ClockEntries(sim, table, n_steady=3)(gait_key(OTHER))
    ids = {e.name: e.terrain_id for e in table.entries}
    assert sorted(e.name for e in entries) == ["level 0.0", "level 1.0", "level 2.0"]
    assert all(e.terrain_id == ids[e.name] and e.gait == gait_key(OTHER) for e in entries)
    assert all(e.samples.shape == (3, table.k, 4) for e in entries)
    assert {e.name: e.stiffness for e in entries}["level 2.0"] == STIFFNESS[2]
    assert len(sim.calls) == 4  # not the ground without a slot


def test_a_clock_with_no_entry_is_simulated_once_for_all_classifiers_and_warns():
    table = grounds_table()
    table.metadata["grounds"] = {"level 3.0": table.metadata["grounds"]["level 3.0"]}  # falls
    sim = FakeSimulation()
    complete = ClockEntries(sim, table)
    strides, _ = walk([3.0], 6, gait=OTHER)
    with pytest.warns(RuntimeWarning, match="every ground"):
        for _ in range(3):  # three sub-envs' classifiers on one table
            clf = TerrainClassifier(table, complete_gait=complete)
            assert all(clf.update(s).stride_label == -1 for s in strides)
    assert len(sim.calls) == 1 and complete.clocks == 1


def test_classifier_completes_a_clock_once_at_its_first_steady_stride():
    table, sim = grounds_table(), FakeSimulation()
    n_table = len(table)
    clf = TerrainClassifier(table, complete_gait=ClockEntries(sim, table))
    strides, truth = walk([1.0, 2.0], 8, gait=OTHER)
    out = [clf.update(s) for s in strides]
    first = next(i for i, o in enumerate(out) if o.steady)
    assert all(o.stride_label == -1 for o in out[:first])  # nothing simulated before steady state
    assert len(sim.calls) == 4 and len(table) == n_table + 3  # once, not per stride
    steady = [(o.stride_label, t) for o, t in zip(out, truth, strict=True) if o.steady]
    assert steady and all(lab == LEVELS.index(t) for lab, t in steady)


def test_classifier_never_completes_a_clock_that_changes_every_stride():
    table, sim = grounds_table(), FakeSimulation()
    clf = TerrainClassifier(table, complete_gait=ClockEntries(sim, table))
    out = [clf.update(make_stride(shape(1.0), OTHER + [0.01 * i, 0, 0, 0])) for i in range(6)]
    assert out[-1].steady and out[-1].stride_label == -1  # steady by Eq. 3, but on no clock's cycle
    assert sim.calls == []


def test_complete_gait_is_for_static_mode():
    with pytest.raises(ValueError, match="static mode"):
        TerrainClassifier(grounds_table(), mode="dynamic", complete_gait=lambda key: [])


def test_clock_entries_for_checks_the_env_and_the_table():
    class NoSim:
        pass

    assert clock_entries_for(NoSim(), grounds_table(), None) is None
    assert clock_entries_for(NoSim(), grounds_table(), False) is None
    with pytest.raises(ValueError, match="simulate_marker"):
        clock_entries_for(NoSim(), grounds_table(), True)
    env = gym.make("rhex_gym:BipedRHex-v2").unwrapped
    with pytest.raises(ValueError, match="names its grounds"):
        clock_entries_for(env, synthetic_table(), True)
    with pytest.raises(ValueError, match="simulate_clocks must be"):
        clock_entries_for(env, grounds_table(), "yes")
    with pytest.raises(ValueError, match="'grounds'"):
        ClockEntries(marker_simulation(env), synthetic_table())


def test_box_gaits_is_a_latin_hypercube_of_the_continuous_box():
    n = 16
    gaits = box_gaits(n, seed=3)
    values = np.array([[g.period, g.duty, g.sweep, g.offset] for g in gaits])
    for col, (_, lo, hi, _) in enumerate(CONTINUOUS_RANGES):
        strata = np.floor((values[:, col] - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n))  # one clock per stratum of every field
    assert values.tolist() == [[g.period, g.duty, g.sweep, g.offset]
                               for g in box_gaits(n, seed=3)]
    assert values.tolist() != [[g.period, g.duty, g.sweep, g.offset]
                               for g in box_gaits(n, seed=4)]
    with pytest.raises(ValueError, match="n must be"):
        box_gaits(0)


def test_simulated_marker_of_a_library_clock_is_the_tables_entry():
    table = MarkerTable.load("wrappers/tables/table1.npz")
    gait = gait_key(rhex_gym.world.gaits.GAIT_LIBRARY["default"].as_array())
    entry = next(e for e in table.entries if e.gait == gait and e.name == "k8000")
    mean, samples = simulate_marker(gait, {"stiffness": 8000.0}, table.k, len(entry.samples))
    # the table was built from the float32 clock, this from its 1e-5 rounding
    assert np.linalg.norm(mean - entry.marker, axis=1).sum() < 0.02 * \
        np.linalg.norm(entry.marker, axis=1).sum()
    assert samples.shape == entry.samples.shape


def continuous_walk(env, gait: Gait, strides: int):
    a = continuous_from_gait(gait)
    env.reset(seed=0)
    return [env.step(a)[-1]["terrain_label"] for _ in range(strides)]


def test_wrapper_labels_every_steady_stride_of_a_clock_outside_the_table():
    gait = Gait(0.7, 0.62, 1.0, 0.05)
    base = gym.make("rhex_gym:BipedRHex-v2", track="uniform:8000", action_mode="continuous")
    env = TerrainLabelObservation(base, table="table1")
    labels = continuous_walk(env, gait, 14)
    steady = [lab for lab in labels if lab["steady"]]
    assert len(steady) >= 5
    k8000 = env.terrain_ids[env.terrain_names.index("k8000")]
    assert all(lab["stride_label"] == k8000 and lab["name"] == "k8000" for lab in steady)
    assert env.clock_entries.clocks == 1 and env.clock_entries.seconds > 0
    assert 8000 * 0.9 < steady[-1]["estimate"] < 8000 * 1.1


def test_wrapper_without_simulation_gives_no_label_and_warns():
    base = gym.make("rhex_gym:BipedRHex-v2", track="uniform:8000", action_mode="continuous")
    env = TerrainLabelObservation(base, table="table1", simulate_clocks=False, clock_model=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        labels = continuous_walk(env, Gait(0.7, 0.62, 1.0, 0.05), 8)
    assert env.clock_entries is None
    assert any("no entry for gait" in str(w.message) for w in caught)
    assert all(lab["name"] == "" for lab in labels)
    with pytest.raises(ValueError, match="simulate_clocks"):
        TerrainLabelObservation(base, table="table1", simulate_clocks=1)


def test_vector_wrapper_simulates_a_shared_clock_once():
    venv = gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=3,
                        vectorization_mode="vector_entry_point", track="uniform:15000",
                        action_mode="continuous")
    env = VectorTerrainLabelObservation(venv, table="table1")
    a = np.tile(continuous_from_gait(Gait(0.55, 0.6, 0.8, -0.05)), (3, 1))
    env.reset(seed=0)
    names = []
    for _ in range(10):
        *_, info = env.step(a)
        lab = info["terrain_label"]
        names += [env.terrain_names[env.terrain_ids.index(int(x))]
                  for x, s in zip(lab["held_label"], lab["steady"], strict=True) if s]
    assert env.clock_entries.clocks == 1
    assert len(names) >= 9 and set(names) == {"k15000"}
    assert env.clock_entries.seconds > 0


def test_library_gaits_are_never_simulated():
    env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track="table1"))
    env.reset(seed=0)
    for a in range(env.action_space.n):  # every library gait, two strides each
        env.step(a)
        env.step(a)
    assert env.clock_entries.clocks == 0


def test_a_clock_at_a_gait_bound_is_simulated():
    key = gait_key((0.6, 0.6, 0.9, math.pi / 2))  # rounds to 1.5708 > pi / 2
    assert key[3] > math.pi / 2
    res = simulate_marker(key, {"stiffness": 30000.0}, 10, 2)  # clipped, not a ValueError
    assert res is None or res[0].shape == (10, 4)


def test_a_period_2_cycle_of_a_clock_completed_on_the_walk_is_matched():
    """With ``max_period`` 2, the marker of a stride of a clock the table lacks is kept for the
    cycle's mean once the clock's entries are simulated (the classifier skips it only when
    nothing can read it)."""
    from wrappers.core.poincare import SteadyDetector

    table = grounds_table()
    clf = TerrainClassifier(table, detector=SteadyDetector(max_period=2),
                            complete_gait=ClockEntries(FakeSimulation(), table))
    out = [clf.update(make_stride(shape(0.7 if i % 2 else 1.3), OTHER)) for i in range(10)]
    assert [o.stride_label for o in out if o.steady] == [1] * 8
