import math

import numpy as np
import pytest

from rhex_gym.world.track import (
    TABLE1_STIFFNESS,
    Segment,
    Track,
    load_track_toml,
    random_track,
    resolve_track,
    table1_track,
)


def test_table1_matches_paper():
    t = table1_track()
    assert [s.stiffness for s in t.segments] == list(TABLE1_STIFFNESS)
    assert t.ends == (10.0, 20.0, 30.0, 40.0, 50.0)
    assert [t.segment_at(x).stiffness for x in (0.0, 9.99, 10.0, 45.0, 60.0, -1.0)] == \
        [30000.0, 30000.0, 15000.0, 5000.0, 5000.0, 30000.0]


def test_toml_round_trip(tmp_path):
    t = Track([Segment(3.0, 20000.0), Segment(4.5, 7000.0, damping=80.0, friction=0.4)])
    path = tmp_path / "t.toml"
    path.write_text(t.to_toml())
    assert load_track_toml(path) == t
    assert resolve_track(str(path)) == t


def test_shipped_table1_file_equals_preset():
    import rhex_gym

    path = f"{rhex_gym.__path__[0]}/world/tracks/table1.toml"
    assert load_track_toml(path) == table1_track()


@pytest.mark.parametrize("segments, fragment", [
    ([], "at least one segment"),
    ([{"length": 1.0}], "segment 0: missing required field 'stiffness'"),
    ([{"length": 1.0, "stiffness": 1e4}, {"length": -2.0, "stiffness": 1e4}],
     "segment 1: field 'length' must be > 0, got -2.0"),
    ([{"length": 0.0, "stiffness": 1e4}], "segment 0: field 'length' must be > 0"),
    ([{"length": math.inf, "stiffness": 1e4}], "segment 0: field 'length' must be finite"),
    ([{"length": 1.0, "stiffness": math.nan}], "segment 0: field 'stiffness' must be finite"),
    ([{"length": 1.0, "stiffness": 0.0}], "segment 0: field 'stiffness' must be > 0"),
    ([{"length": 1.0, "stiffness": 1e4, "damping": -1.0}],
     "segment 0: field 'damping' must be >= 0, got -1.0"),
    ([{"length": 1.0, "stiffness": 1e4, "friction": -0.1}],
     "segment 0: field 'friction' must be >= 0, got -0.1"),
    ([{"length": 1.0, "stiffness": 1e4, "stifness": 3.0}], "unknown field(s) ['stifness']"),
    ([{"length": "ten", "stiffness": 1e4}], "field 'length' must be a number, got 'ten'"),
    ([{"length": True, "stiffness": 1e4}], "field 'length' must be a number, got True"),
    ([5.0], "segment 0: expected a table/dict"),
])
def test_invalid_segments_name_index_field_value(segments, fragment):
    with pytest.raises(ValueError) as err:
        Track(segments)
    assert fragment in str(err.value)


def test_invalid_toml_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[segment]\nlength = 1")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_track_toml(bad)
    bad.write_text("[segment]\nlength = 1.0\nstiffness = 1.0\n")
    with pytest.raises(ValueError, match=r"a single \[segment\] is one table"):
        load_track_toml(bad)
    bad.write_text("title = 'x'\n[[segment]]\nlength = 1.0\nstiffness = 1.0\n")
    with pytest.raises(ValueError, match="unknown top-level key"):
        load_track_toml(bad)
    bad.write_text("[[segment]]\nlength = 1.0\nstiffness = -5.0\n")
    with pytest.raises(ValueError, match=r"track file .*bad.toml: segment 0: field 'stiffness' "
                                          "must be > 0, got -5.0"):
        load_track_toml(bad)


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown preset"):
        resolve_track("tabel1")
    with pytest.raises(ValueError, match="uniform:K"):
        resolve_track("uniform:soft")
    assert resolve_track("uniform:8000").segments[0].stiffness == 8000.0
    assert resolve_track("rigid").segments[0].stiffness >= 1e6


def test_random_track_ranges_and_seeding():
    a = random_track(np.random.default_rng(3))
    b = random_track(np.random.default_rng(3))
    assert a == b
    for seed in range(50):
        t = random_track(np.random.default_rng(seed))
        assert 3 <= len(t.segments) <= 8
        assert all(3.0 <= s.length <= 15.0 for s in t.segments)
        assert all(s.stiffness in TABLE1_STIFFNESS for s in t.segments)
        ks = [s.stiffness for s in t.segments]
        assert all(x != y for x, y in zip(ks, ks[1:], strict=False))


def test_the_readmes_track_file_example_loads(tmp_path):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = readme.split("```toml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "my_track.toml"
    path.write_text(block)
    track = load_track_toml(path)
    assert [s.length for s in track.segments] == [4.0, 6.0, 5.0, 3.0]
    assert track.segments[2].viscosity == 2.0 and track.segments[3].stiffness == 8000.0
