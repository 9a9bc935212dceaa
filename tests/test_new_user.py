"""What a new user met first: ground names, named segments, the CLI's errors, SB3 infos and
seeding, the label's names, and the reference's gaps. Each test failed before its fix."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.world.grounds import GROUNDS, ground_name, ground_segment
from rhex_gym.world.track import NAMED_SEGMENT_LENGTH, Segment, Track, load_track_toml

ENV_ID = "rhex_gym:BipedRHex-v2"


@pytest.mark.parametrize("name", list(GROUNDS))
def test_info_names_the_ground_and_ground_name_reads_info_terrain(name):
    env = gym.make(ENV_ID, track=[{"ground": name, "length": 20.0}])
    _, info = env.reset(seed=0)
    assert info["ground"] == name
    assert ground_name(info["terrain"]) == name  # the dict itself
    assert ground_name(Segment(length=1.0, **info["terrain"])) == name  # as a Segment
    *_, info = env.step(1)
    assert info["ground"] == name and ground_name(info["terrain"]) == name


def test_ground_name_refuses_what_it_cannot_read():
    assert ground_name(Segment(1.0, 12345.0)) == "custom"
    with pytest.raises(ValueError, match=r"lacks \['damping'"):
        ground_name({"stiffness": 30000.0})
    with pytest.raises(TypeError, match="Segment or a mapping"):
        ground_name(30000.0)


def test_the_vector_env_names_the_grounds_too():
    env = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       tracks=[["sand"], ["ice"]])
    _, info = env.reset(seed=0)
    assert info["ground"].tolist() == ["sand", "ice"] and info["_ground"].all()
    *_, info = env.step(np.array([1, 1]))
    assert info["ground"].tolist() == ["sand", "ice"]


def test_segments_name_the_librarys_grounds(tmp_path):
    t = Track(["sand", "ice:5", {"ground": "mud", "length": 3.0, "friction": 0.3}])
    assert t.segments[0] == ground_segment("sand", NAMED_SEGMENT_LENGTH)
    assert t.segments[1] == ground_segment("ice", 5.0)
    assert t.segments[2].friction == 0.3 and t.segments[2].bearing == GROUNDS["mud"]["bearing"]
    (tmp_path / "t.toml").write_text('[[segment]]\nground = "sand"\nlength = 10.0\n\n'
                                     '[[segment]]\nground = "ice"\nlength = 4.0\n')
    assert load_track_toml(tmp_path / "t.toml").segments == (ground_segment("sand", 10.0),
                                                             ground_segment("ice", 4.0))
    env = gym.make(ENV_ID, track=["sand", "ice"])
    assert env.reset(seed=0)[1]["track_length"] == 2 * NAMED_SEGMENT_LENGTH
    with pytest.raises(ValueError, match=r"segment 1: field 'ground' = 'sandd' is not"):
        Track(["ice", "sandd"])
    with pytest.raises(ValueError, match=r"the length after ':' must be a number"):
        Track(["sand:ten"])
    with pytest.raises(ValueError, match=r"segment 0: field 'length' must be > 0"):
        Track([{"ground": "ice", "length": -1.0}])


@pytest.mark.parametrize("args, message", [
    (["walk", "--track", "mixd"], "argument --track: track: unknown preset or file 'mixd'"),
    (["walk", "--seed", "-3"], "argument --seed: must be a whole number >= 0, got -3"),
    (["classify", "--table", "nope"], "table: no marker table 'nope'"),
    (["walk", "--track", "BAD_TOML"], "not valid TOML"),
])
def test_cli_errors_are_one_line_with_status_2(args, message, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("x = [\n")
    args = [str(bad) if a == "BAD_TOML" else a for a in args]
    done = subprocess.run([sys.executable, "-m", "rhex_gym.bridge.cli", *args], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], done.stderr
    assert "Traceback" not in done.stderr


def test_cli_help_has_no_double_backticks():
    for module in ("rhex_gym.bridge.cli", "wrappers.logs.cli"):
        done = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True,
                              text=True, timeout=60, check=True)
        assert "``" not in done.stdout, module


def test_classify_says_when_the_table_lacks_the_true_ground(capsys):
    from rhex_gym.bridge.cli import main

    assert main(["classify", "--track", "off_table"]) == 0
    out = capsys.readouterr().out
    assert "has no entry for the ground of segment 0: custom (stiffness=" in out
    assert "not scored" in out and "unknown=True" in out


def test_sb3_infos_carry_every_key_refuse_unknown_ones_and_follow_sb3_seeding():
    pytest.importorskip("stable_baselines3")
    from wrappers.gym.sb3_vec_env import SB3VecEnv

    def make():
        return gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                            track="random")

    single = gym.make(ENV_ID, track="random")
    env = SB3VecEnv(make())
    env.reset()
    env.step_async(np.array([1, 1]))
    _, _, _, infos = env.step_wait()
    single.reset(seed=0)
    *_, sinfo = single.step(1)
    assert set(infos[0]) == set(sinfo) - {"stride"} | {"TimeLimit.truncated"}
    bad = SB3VecEnv(make(), info_keys=("x", "terrain_lable"))
    bad.reset()
    bad.step_async(np.array([1, 1]))
    with pytest.raises(KeyError, match=r"info_keys \['terrain_lable'\] are not keys"):
        bad.step_wait()
    seeded = SB3VecEnv(make())
    seeded.seed(7)
    obs = seeded.reset()
    for i in range(2):  # sub-env i as a single env reset with seed 7 + i
        assert np.array_equal(obs[i], single.reset(seed=7 + i)[0])


def test_label_info_uses_the_classifiers_names():
    from wrappers import TerrainLabelObservation
    from wrappers.core.classifier import StrideLabel
    from wrappers.gym.observation import LABEL_INFO

    env = TerrainLabelObservation(gym.make(ENV_ID, track="uniform:30000"))
    env.reset(seed=0)
    for _ in range(8):
        *_, info = env.step(1)
    lab = info["terrain_label"]
    fields = set(StrideLabel.__dataclass_fields__)
    assert set(LABEL_INFO) <= fields and set(lab) == set(LABEL_INFO) | {"name"}
    assert "label" not in lab and lab["held_label"] == lab["stride_label"] >= 0


def test_reference_gaps():
    from rhex_gym.world.gaits import GAIT_LIBRARY, continuous_from_gait, gait_from_continuous
    from wrappers.core.classifier import TerrainClassifier

    env = gym.make(ENV_ID)
    env.reset(seed=0)
    *_, info = env.step(1)
    assert info["touchdowns"].shape == (2,) and info["touchdowns"].dtype == np.int64
    assert info["sim_time"] == pytest.approx(0.6)
    assert gait_from_continuous(continuous_from_gait("slow")).as_array() == pytest.approx(
        GAIT_LIBRARY["slow"].as_array(), abs=1e-6)
    with pytest.raises(ValueError, match="unknown gait name 'slo'"):
        continuous_from_gait("slo")
    assert TerrainClassifier.__doc__ and ground_segment.__doc__
