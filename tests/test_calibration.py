"""Calibration for a new robot (``rhex_gym/bridge/calibration.py``): a table from the robot's own
measured walks on known grounds, its cost in strides, and that it labels that robot's strides
where the nominal table fails."""

import json

import pytest

from rhex_gym.bridge.calibration import calibrate
from rhex_gym.bridge.walks import classify_walk
from rhex_gym.world.grounds import GROUNDS
from rhex_gym.world.params import RobotParams
from wrappers.core.table import MarkerTable, TableError
from wrappers.gym.observation import DEFAULT_TABLE

SHIFTED = RobotParams(body_mass=3.0, leg_stiffness=4800.0, stall_torque=5.1)
TABLE1 = {k: GROUNDS[k] for k in ("k30000", "k15000", "k10000", "k8000", "k5000")}


def test_a_calibrated_table_labels_the_shifted_robot_where_the_nominal_one_fails():
    table, cost = calibrate(TABLE1, ["slow"], SHIFTED, strides=4, sensor="default", seed=1)
    assert len(table) == 5 and not cost["no_entry"]
    assert cost["strides"] == sum(cost["per_entry"].values()) >= 5 * (4 + 4)
    assert all(e.samples.shape[0] == 4 for e in table.entries)
    assert table.metadata["robot"]["body_mass"] == 3.0
    assert table.metadata["calibration"]["strides_walked"] == cost["strides"]
    kw = {"robot": SHIFTED, "sensor": "default"}
    nominal = classify_walk("table1", "slow", 0, MarkerTable.load(DEFAULT_TABLE), env_kwargs=kw)
    mine = classify_walk("table1", "slow", 0, table, env_kwargs=kw)
    assert mine["correct"] == mine["steady"] > 100
    assert nominal["correct"] < 0.95 * nominal["steady"]


def test_terrain_ids_are_the_shipped_tables_whatever_the_grounds_given():
    shipped = MarkerTable.load(DEFAULT_TABLE)
    ids = {shipped.terrain_name(i): i for i in shipped.terrain_ids}
    table, _ = calibrate({"ice": GROUNDS["ice"], "k8000": GROUNDS["k8000"],
                          "custom": {"stiffness": 12000.0}}, ["slow"], strides=2)
    assert {e.name: e.terrain_id for e in table.entries} == {
        "ice": ids["ice"], "k8000": ids["k8000"], "custom": len(GROUNDS)}


def test_a_table_for_another_robot_is_refused_by_path(tmp_path):
    import gymnasium as gym

    from wrappers import TerrainLabelObservation

    table, _ = calibrate({"k30000": GROUNDS["k30000"]}, ["slow"], SHIFTED, strides=2)
    table.save(tmp_path / "t.npz")
    with pytest.raises(TableError, match="robot"):
        TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"), table=tmp_path / "t.npz")
    TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", robot=SHIFTED),
                            table=tmp_path / "t.npz")  # the robot it was made for


def test_calibrate_command(tmp_path, capsys):
    from rhex_gym.bridge.cli import main

    assert main(["calibrate", "--out", str(tmp_path / "t.npz"), "--robot", "body_mass=3.0",
                 "--grounds", "k30000", "sand", "--strides", "2", "--json",
                 str(tmp_path / "c.json")]) == 0
    assert "calibration cost" in capsys.readouterr().out
    cost = json.loads((tmp_path / "c.json").read_text())
    assert cost["strides_walked"] == sum(cost["per_entry"].values())
    assert MarkerTable.load(tmp_path / "t.npz").metadata["robot"]["body_mass"] == 3.0
    # the calibrated table classifies a walk of its own robot, and names the field otherwise
    classify = ["classify", "--track", "uniform:30000", "--table", str(tmp_path / "t.npz")]
    assert main(classify + ["--robot", "body_mass=3.0"]) == 0
    assert "labelled with the true ground (100.0%)" in capsys.readouterr().out
    assert main(classify) == 2
    assert "body_mass: table 3.0, env 2.5" in capsys.readouterr().err
    assert main(["calibrate", "--out", str(tmp_path / "x.npz"), "--robot",
                 "body_mass=-1"]) == 2
    assert "RobotParams.body_mass must be a positive" in capsys.readouterr().err
    with pytest.raises(ValueError, match="strides must be >= 1"):
        calibrate(TABLE1, ["slow"], strides=0)


def test_a_covering_table_holds_each_robots_entries_under_the_same_ground_ids():
    from rhex_gym.bridge.calibration import covering_table

    grounds = {g: GROUNDS[g] for g in ("k30000", "sand")}
    robots = [RobotParams(leg_stiffness=4800.0), RobotParams(body_mass=3.0)]
    table, cost = covering_table(grounds, ["slow"], robots, strides=2)
    singles = [calibrate(grounds, ["slow"], r, strides=2)[0] for r in robots]
    assert len(table) == 4 and cost["strides"] == sum(cost["per_robot"]) > 0
    for got, single in zip(table.entries, singles[0].entries + singles[1].entries, strict=True):
        assert (got.terrain_id, got.name) == (single.terrain_id, single.name)
        assert (got.marker == single.marker).all()  # each robot's own entry, unchanged
    assert table.metadata["robot"]["leg_stiffness"] == RobotParams().leg_stiffness  # nominal
    assert [r["body_mass"] for r in table.metadata["calibration"]["robots"]] == [2.5, 3.0]
    with pytest.raises(ValueError, match="at least one robot"):
        covering_table(grounds, ["slow"], [])
