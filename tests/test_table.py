import numpy as np
import pytest

from tests.test_classifier import synthetic_table
from wrappers.core.table import MarkerTable, TableError
from wrappers.gym.observation import DEFAULT_TABLE


def test_round_trip(tmp_path):
    t = synthetic_table()
    t.metadata["robot"] = {"body_mass": 2.5}
    path = tmp_path / "t.npz"
    t.save(path)
    u = MarkerTable.load(path, expect={"robot": {"body_mass": 2.5}})
    assert len(u) == len(t) and u.k == t.k and u.terrain_ids == t.terrain_ids
    for a, b in zip(t.entries, u.entries, strict=True):
        assert np.allclose(a.marker, b.marker) and a.gait == b.gait and a.name == b.name
        assert a.stiffness == b.stiffness and b.samples.shape == a.samples.shape


def test_corrupt_and_foreign_tables_raise_clearly(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a table at all")
    with pytest.raises(TableError, match=r"bad.npz: not an .npz file \(a marker table is"):
        MarkerTable.load(bad)
    zipped = tmp_path / "zipped.npz"  # an .npz, but not of a table
    np.savez(zipped, metadata=np.array("{not json"))
    with pytest.raises(TableError, match="zipped.npz: cannot be read"):
        MarkerTable.load(zipped)
    np.savez(zipped, x=np.zeros(3))
    with pytest.raises(TableError, match=r"not a marker table \(no 'metadata' array; it holds"):
        MarkerTable.load(zipped)
    t = synthetic_table()
    t.metadata["robot"] = {"body_mass": 2.5}
    good = tmp_path / "good.npz"
    t.save(good)
    with pytest.raises(TableError, match=r"made for another robot: body_mass: table 2.5, "
                                         r"env 3.0; give the env the table's robot"):
        MarkerTable.load(good, expect={"robot": {"body_mass": 3.0}})
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["metadata"] = np.array(str(arrays["metadata"]).replace('"format_version": 1',
                                                                  '"format_version": 99'))
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(TableError, match="format_version 99"):
        MarkerTable.load(tmp_path / "v99.npz")
    with pytest.raises(FileNotFoundError):
        MarkerTable.load(tmp_path / "missing.npz")


def test_add_rejects_wrong_shapes():
    t = MarkerTable(10)
    from wrappers.core.table import TableEntry

    with pytest.raises(ValueError, match=r"\(10, 4\)"):
        t.add(TableEntry(np.zeros((9, 4)), (0.6, 0.6, 0.9, 0.0), 0, "x"))
    with pytest.raises(ValueError, match="4 components"):
        t.add(TableEntry(np.zeros((10, 4)), (0.6, 0.6), 0, "x"))


def test_shipped_tables_cover_every_library_gait():
    from rhex_gym.world.gaits import GAIT_LIBRARY
    from rhex_gym.world.grounds import GROUNDS
    from rhex_gym.world.track import TABLE1_STIFFNESS

    t1 = MarkerTable.load(DEFAULT_TABLE.with_name("table1.npz"))
    assert len(t1.terrain_ids) == 5
    for gait in GAIT_LIBRARY.values():
        idx = t1.entries_for(gait.as_array())
        assert sorted(t1.entries[i].stiffness for i in idx) == sorted(TABLE1_STIFFNESS)
    t = MarkerTable.load(DEFAULT_TABLE)
    assert {t.terrain_name(i) for i in t.terrain_ids} == set(GROUNDS)
    missing = {f"{g} on {t.terrain_name(i)}" for g, gait in GAIT_LIBRARY.items()
               for i in t.terrain_ids
               if not any(t.entries[j].terrain_id == i for j in t.entries_for(gait.as_array()))}
    assert missing == set(t.metadata["no_entry"])  # only where the gait bogs down


def test_entries_for_follows_the_entries_however_they_are_given():
    """The index behind ``entries_for`` follows ``add`` (also on a deep copy or an unpickled
    table) and a replaced ``entries`` list, even one of the same length."""
    import copy
    import pickle

    from tests.synthetic import GAIT
    from wrappers.core.table import TableEntry, gait_key

    other = (0.8, 0.65, 1.1, 0.05)
    t = synthetic_table()  # 4 entries of GAIT
    assert t.entries_for(GAIT) == [0, 1, 2, 3]
    for u in (copy.deepcopy(t), pickle.loads(pickle.dumps(t))):
        u.add(TableEntry(t.entries[0].marker, other, 9, "x"))
        assert u.entries_for(other) == [4] and u.entries_for(GAIT) == [0, 1, 2, 3]
    assert t.entries_for(other) == []
    renamed = [TableEntry(e.marker, gait_key(other), e.terrain_id, e.name)
               for e in synthetic_table().entries]
    t.entries = []  # the indexed list is freed, and a new one of 4 may take its address
    t.entries = renamed
    assert t.entries_for(GAIT) == [] and t.entries_for(other) == [0, 1, 2, 3]
