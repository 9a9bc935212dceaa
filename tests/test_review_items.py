"""The new-user review of 0.10.0 (issue 33): one test per item it met, each failing on 0.10.0.
The items of ``rhex-logs`` alone (a bad CSV cell, --help defaults, --table on a file that is
not a table) are in tests/test_logs*.py."""

from __future__ import annotations

import json
import os

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.bridge.cli import main
from rhex_gym.world.grounds import ground_label, ground_name, ground_overrides
from rhex_gym.world.track import Track, load_track_toml
from wrappers import TableError, TerrainLabelObservation

ENV_ID = "rhex_gym:BipedRHex-v2"


def test_an_overridden_named_ground_keeps_its_name_and_shows_its_overrides(tmp_path):
    (tmp_path / "t.toml").write_text('[[segment]]\nground = "mud"\nlength = 5.0\n'
                                     'viscosity = 2.0\n')
    seg = load_track_toml(tmp_path / "t.toml").segments[0]
    assert ground_name(seg) == "mud" and ground_overrides(seg) == {"viscosity": 2.0}
    assert ground_label(seg) == "mud (viscosity=2)"
    assert Track(Track([seg]).segments).segments[0].ground == "mud"  # kept through a copy
    again = tmp_path / "again.toml"
    again.write_text(Track([seg]).to_toml())
    assert ground_name(load_track_toml(again).segments[0]) == "mud"  # and through TOML
    env = gym.make(ENV_ID, track=str(tmp_path / "t.toml"))
    assert env.reset(seed=0)[1]["ground"] == "mud"
    assert ground_name(Track([{"length": 1.0, "stiffness": 12345.0}]).segments[0]) == "custom"


def test_classify_scores_only_the_grounds_the_table_has(tmp_path, capsys):
    track = tmp_path / "t.toml"
    track.write_text('[[segment]]\nlength = 4.0\nstiffness = 30000.0\nfriction = 0.8\n\n'
                     '[[segment]]\nground = "mud"\nlength = 5.0\nviscosity = 2.0\n')
    out_json = tmp_path / "out.json"
    assert main(["classify", "--track", str(track), "--json", str(out_json)]) == 0
    out = json.loads(out_json.read_text())
    assert out["segments_not_in_table"] == [
        {"segment": 0, "ground": "custom (stiffness=30000, friction=0.8)"}]
    assert out["scored"] == out["steady"] - out["steady_not_in_table"] > 0
    assert out["correct_fraction"] >= 0.9  # the overridden mud counts as mud
    assert "segment 0: custom" in capsys.readouterr().out


def test_the_table_check_runs_at_reset_as_at_construction():
    env = TerrainLabelObservation(gym.make(ENV_ID, track="mixed"))
    env.reset(seed=0)
    with pytest.raises(TableError, match=r"body_mass: table 2.5, env 3.0"):
        env.reset(options={"robot": {"body_mass": 3.0}})
    env.reset(options={"robot": {"body_mass": 2.5}})  # the table's own robot: fine
    from wrappers import VectorTerrainLabelObservation

    venv = VectorTerrainLabelObservation(gym.make_vec(ENV_ID, num_envs=2,
                                                      vectorization_mode="vector_entry_point"))
    with pytest.raises(TableError, match=r"body_mass"):
        venv.reset(seed=0, options={"robot": {"body_mass": 3.0}})


def test_the_walk_commands_take_robot_and_sensor(tmp_path):
    walk = tmp_path / "walk.json"
    assert main(["walk", "--track", "uniform:8000", "--robot", "body_mass=3.0",
                 "--sensor", "default", "--json", str(walk)]) == 0
    light = tmp_path / "light.json"
    assert main(["walk", "--track", "uniform:8000", "--json", str(light)]) == 0
    assert json.loads(walk.read_text())["x"] != json.loads(light.read_text())["x"]
    table, log = tmp_path / "heavy.npz", tmp_path / "walk.csv"
    heavy = ["--robot", "body_mass=3.0", "--sensor", "default"]
    assert main(["calibrate", *heavy, "--grounds", "k30000", "--strides", "2",
                 "--out", str(table)]) == 0
    assert main(["classify", "--track", "uniform:30000", *heavy, "--table", str(table)]) == 0
    assert main(["log-walk", "--track", "uniform:30000", "--strides", "3", *heavy,
                 "--table", str(table), "--out", str(log)]) == 0
    from rhex_gym.bridge.walk_logs import walk_log

    a, _ = walk_log("table1", "default", 0, 3, env_kwargs={"sensor": "default"})
    b, _ = walk_log("table1", "default", 0, 3)
    assert not np.array_equal(a.channels, b.channels)  # the encoders' model is on


def test_calibrate_takes_a_dict_robot_and_refuses_others_by_name():
    from rhex_gym import RobotParams
    from rhex_gym.bridge.calibration import calibration_robot

    assert calibration_robot({"body_mass": 3.0}) == RobotParams(body_mass=3.0)
    with pytest.raises(ValueError, match=r"\['body_mas'\] are not RobotParams fields"):
        calibration_robot({"body_mas": 3.0})
    with pytest.raises(TypeError, match=r"robot must be a RobotParams, a dict .* got str"):
        calibration_robot("heavy")


def test_the_calibration_snippet_of_the_docs_runs_as_written(tmp_path, monkeypatch):
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "robots_and_sensors.md").read_text()
    snippet = next(b.split("```", 1)[0] for b in doc.split("```python\n")[1:]
                   if "calibrate(" in b.split("```", 1)[0])
    for name in ("from rhex_gym import RobotParams", "robot = RobotParams(", "MarkerTable.load",
                 "import gymnasium as gym"):
        assert name in snippet
    # as written, but on two grounds with 2 strides per entry, in a scratch folder
    monkeypatch.chdir(tmp_path)
    fast = snippet.replace("calibrate(GROUNDS,", "calibrate({k: GROUNDS[k] for k in "
                           "('k30000', 'sand')},").replace("strides=8", "strides=2")
    assert fast != snippet
    scope: dict = {}
    exec(compile(fast, "robots_and_sensors.md", "exec"), scope)  # noqa: S102
    assert (tmp_path / "mine.npz").exists() and scope["cost"]["no_entry"] == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_output_is_refused_before_the_walk(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    assert main(["walk", "--json", str(ro / "out.json")]) == 2
    err = capsys.readouterr()
    assert str(ro / "out.json") in err.err and "strides" not in err.out


def test_an_output_that_cannot_be_written_names_the_users_path(tmp_path, capsys):
    folder = tmp_path / "a_folder"
    folder.mkdir()
    assert main(["walk", "--json", str(folder)]) == 2
    err = capsys.readouterr()
    assert f"--json '{folder}' is a folder" in err.err and "strides" not in err.out
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["log-walk", "--out", str(blocker / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert f"--out '{blocker / 'x.csv'}' cannot be written" in err and ".x.csv." not in err


def test_unknown_reset_options_are_refused_by_name():
    env = gym.make(ENV_ID)
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['track_sed'\]"):
        env.reset(seed=0, options={"track_sed": 3})
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['mask'\]"):
        venv.reset(seed=0, options={"mask": np.ones(2, bool)})


def test_the_vector_label_has_a_name_and_the_vector_env_documents_sensor():
    from rhex_gym.vector_env import BipedRHexVectorEnv
    from wrappers import VectorTerrainLabelObservation

    assert "``sensor``" in BipedRHexVectorEnv.__doc__
    venv = VectorTerrainLabelObservation(gym.make_vec(
        ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", track="uniform:30000"))
    venv.reset(seed=0)
    for _ in range(6):
        *_, info = venv.step(np.array([1, 1]))
    assert info["terrain_label"]["name"].tolist() == ["k30000", "k30000"]


def test_a_log_table_given_to_the_wrapper_is_named_for_what_it_is(tmp_path):
    from wrappers.logs.classify import build_table
    from wrappers.logs.synthetic import synthetic_logs

    path = tmp_path / "logs.npz"
    build_table(synthetic_logs(2, grounds=2)).save(path)
    with pytest.raises(TableError, match=r"is a log table \(made by rhex-logs build\)"):
        TerrainLabelObservation(gym.make(ENV_ID), table=str(path))


def test_a_named_segment_round_trips_through_toml_with_its_physics(tmp_path):
    from rhex_gym.world.track import make_segment

    segs = [make_segment(0, {"ground": "ice", "friction": None}),  # never slips: not ice
            make_segment(1, {"ground": "mud", "viscosity": 2.0}),
            make_segment(2, {"ground": "sand", "bearing": None, "hardening": 0.0,
                             "drag_hardening": 0.0})]
    path = tmp_path / "t.toml"
    path.write_text(Track(segs).to_toml())
    back = load_track_toml(path).segments
    assert back == tuple(segs)  # the same contact laws
    assert [ground_name(s) for s in back] == [ground_name(s) for s in segs]
    assert ground_label(make_segment(0, {"ground": "mud", "friction": None,
                                         "viscosity": 2.0})) == "mud (viscosity=2)"


def test_a_refused_reset_keeps_the_wrappers_state_and_robot_lists_are_checked():
    from rhex_gym.vector_env import BipedRHexVectorEnv
    from wrappers import VectorTerrainLabelObservation

    env = TerrainLabelObservation(gym.make(ENV_ID, track="uniform:30000"))
    env.reset(seed=0)
    for _ in range(5):
        env.step(1)
    before = len(env.classifier.history)
    with pytest.raises(TableError):
        env.reset(options={"robot": {"body_mass": 3.0}})
    assert len(env.classifier.history) == before > 0
    venv = VectorTerrainLabelObservation(BipedRHexVectorEnv(num_envs=2, track="table1"),
                                         table="grounds")
    with pytest.raises(TableError, match="body_mass"):
        venv.reset(seed=0, options={"robot": [None, {"body_mass": 3.0}]})


def test_the_study_refuses_a_finished_run_of_the_other_action_mode(tmp_path):
    from experiments.rl_study import finished_summary

    (tmp_path / "model.zip").write_text("")
    (tmp_path / "train_summary.json").write_text(json.dumps(
        {"n_envs": 8, "timesteps": 64, "ppo": {"n_steps": 8, "batch_size": 32, "gamma": 0.95}}))
    cfg = {"n_envs": 8, "n_steps": 8, "batch_size": 32, "gamma": 0.95, "timesteps": 64}
    assert finished_summary(tmp_path, cfg)["timesteps"] == 64
    with pytest.raises(ValueError, match="action_mode"):
        finished_summary(tmp_path, {**cfg, "action_mode": "continuous"})
