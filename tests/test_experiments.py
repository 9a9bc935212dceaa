"""The experiment scripts' own logic, on tiny budgets."""

import json

import gymnasium as gym
import pytest

from experiments import gait_sweep
from experiments.gait_sweep import steady_on_ground


class CountSteps(gym.Wrapper):
    steps = 0

    def step(self, action):
        CountSteps.steps += 1
        return self.env.step(action)


def test_gait_sweep_stops_a_stalled_approach_at_the_step_limit(monkeypatch):
    # 5 strides cannot cover the 3 m approach with any gait: the approach must stop there
    make = gait_sweep.make_env
    monkeypatch.setattr(gait_sweep, "make_env", lambda *a, **k: CountSteps(make(*a, **k)))
    CountSteps.steps = 0
    cell = steady_on_ground("default", "k30000", 0.0005, 6, 0, max_steps=5)
    assert cell["status"] == "stalled" and CountSteps.steps == 5


def test_gait_sweep_cells_of_library_gaits():
    cell = steady_on_ground("run", "sand", 0.0005, 9, 0)  # the runner swims on sand
    assert cell["status"] == "ok" and cell["speed"] < 0.1 and cell["max_sink"] > 0.05
    cell = steady_on_ground("allround", "k30000", 0.0005, 6, 0)
    assert cell["status"] == "ok" and 0.3 < cell["speed"] < 0.6


def _cell(rpm: float | None) -> dict:
    return {"status": "ok", "reward_per_metre": rpm} if rpm is not None else {"status": "bogged"}


def test_grid_headroom_on_synthetic_cells():
    # Two grounds, 1 m each. A runner is best on firm, bogs on sand; a walker crosses both.
    # The walker's neighbour along t_c bogs on sand: it is at an edge there.
    from experiments.studies.grid_headroom import headroom, neighbours, robust_on

    runner, walker, edge, safe = ((0.4, 0.55, 1.5, 0.1), (0.5, 0.65, 0.9, -0.1),
                                  (0.55, 0.65, 0.9, -0.1), (0.5, 0.7, 0.9, -0.1))
    cells = {runner: {"firm": _cell(0.8), "sand": _cell(None)},
             walker: {"firm": _cell(0.6), "sand": _cell(0.5)},
             edge: {"firm": _cell(0.55), "sand": _cell(None)},
             safe: {"firm": _cell(0.5), "sand": _cell(0.45)}}
    lengths = {"firm": 1.0, "sand": 1.0}
    r = headroom(cells, lengths, list(cells))
    assert tuple(r["fixed"]) == walker and r["fixed_estimate"] == 1.1
    assert tuple(r["per_ground"]["firm"]["clock"]) == runner
    assert r["per_ground_estimate"] == 1.3
    assert abs(r["headroom_fraction"] - (1.3 / 1.1 - 1.0)) < 1e-12
    assert set(neighbours(cells, walker, "sand")) == {edge, safe}
    assert not robust_on(cells, walker, "sand") and robust_on(cells, walker, "firm")
    robust = headroom(cells, lengths, list(cells), robust=True)  # the walker is out on sand
    assert tuple(robust["fixed"]) == safe
    assert tuple(robust["per_ground"]["sand"]["clock"]) == safe


def test_write_json_atomic_is_readable_and_leaves_nothing_on_failure(tmp_path, monkeypatch):
    import json
    import os
    import stat

    from rhex_gym import results_io
    from rhex_gym.results_io import write_json_atomic

    out = tmp_path / "r.json"
    old_mask = os.umask(0o022)
    try:
        monkeypatch.setattr(results_io, "_UMASK", 0o022)
        write_json_atomic(out, {"a": float("nan"), "b": [1.0, float("inf")]})
    finally:
        os.umask(old_mask)
    assert json.loads(out.read_text()) == {"a": None, "b": [1.0, None]}
    assert stat.S_IMODE(out.stat().st_mode) == 0o644  # not mkstemp's owner-only 0600
    with pytest.raises(TypeError, match="not JSON serialisable"):
        write_json_atomic(out, {"a": object()})
    assert json.loads(out.read_text())["b"] == [1.0, None]  # the old result survives
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]  # no temporary left behind


def test_reactive_policy_plays_the_ground_behind_the_body():
    from experiments.gait_sweep import reactive_policy
    from rhex_gym.world.grounds import ground_segment
    from rhex_gym.world.track import Track

    track = Track([ground_segment("k30000", 2.0), ground_segment("sand", 2.0)])
    cells = {("run", "k30000"): _cell(0.8), ("run", "sand"): _cell(None),
             ("allround", "k30000"): _cell(0.6), ("allround", "sand"): _cell(0.6)}
    gaits = ["run", "allround"]
    assert reactive_policy(cells, track, gaits, 0.0)(2.5) == 1  # on sand now: allround
    assert reactive_policy(cells, track, gaits, 1.0)(2.5) == 0  # 1 m late: still runs
    assert reactive_policy(cells, track, gaits, 1.0)(3.5) == 1  # 1 m into the sand


def test_grid_headroom_loads_cells_of_one_setting_and_finds_nearest_neighbours(tmp_path):
    import json

    from experiments.studies.grid_headroom import load_cells, neighbours

    def c(params, ground, dt=0.0005, strides=24, seed=0):
        return {"params": params, "ground": ground, "dt": dt, "strides": strides, "seed": seed,
                "status": "ok", "reward_per_metre": 0.5}

    cells = [c([0.5, 0.65, 0.9, -0.1 + 1e-12], "mud"),  # float noise: the same clock
             c([0.5, 0.65, 0.9, -0.1], "sand", dt=0.00025),  # another dt: left out
             c([0.5, 0.65, 0.9, -0.1], "ice", seed=1),  # another seed: left out
             c([0.4, 0.65, 0.9, -0.1], "mud"), c([0.45, 0.65, 0.9, -0.1], "mud"),
             c([0.6, 0.65, 0.9, -0.1], "mud"), c([0.45, 0.65, 0.9, 0.0], "mud")]
    path = tmp_path / "search.json"
    path.write_text(json.dumps({"cells": cells}))
    loaded = load_cells([path], 0.0005, 24, 0)
    assert set(loaded[(0.5, 0.65, 0.9, -0.1)]) == {"mud"}
    # along t_c the nearest measured values either side: 0.45 and 0.6, not 0.4
    assert set(neighbours(loaded, (0.5, 0.65, 0.9, -0.1), "mud")) == {
        (0.45, 0.65, 0.9, -0.1), (0.6, 0.65, 0.9, -0.1)}
    with pytest.raises(ValueError, match="cannot read"):
        load_cells([tmp_path / "missing.json"], 0.0005, 24, 0)


def test_segment_prior_policy_runs_only_where_no_boundary_can_come():
    from experiments.gait_sweep import segment_prior_policy
    from rhex_gym.world.grounds import GROUNDS, ground_segment
    from rhex_gym.world.track import Track

    track = Track([ground_segment("sand", 4.0), ground_segment("k30000", 10.0)])
    gaits = ["run", "allround"]
    cells = {("allround", gr): _cell(0.6) for gr in GROUNDS}
    cells.update({("run", gr): _cell(0.8 if gr.startswith("k") else None) for gr in GROUNDS})
    # lag 0.5 m, segments >= 3 m, switch 0.6 m early: the label turns firm at the first
    # stride start past x = 4.5; the last one before it was 4.4, so the firm segment began
    # after 3.9 and cannot end before 6.9; run while x + 0.6 < 6.9
    policy = segment_prior_policy(cells, track, gaits, lag=0.5, min_length=3.0, margin=0.6)
    xs = [0.3, 1.5, 2.0, 4.4, 4.6, 5.0, 6.25, 6.35, 8.0, 12.0]
    assert [policy(x) for x in xs] == [1, 1, 1, 1, 0, 0, 0, 1, 1, 1]
    # on the first segment the track's origin bounds it: run while x + 0.6 < 3
    first = segment_prior_policy(cells, Track([ground_segment("k30000", 10.0)]), gaits,
                                 min_length=3.0, margin=0.6)
    assert [first(x) for x in (0.3, 2.35, 2.45, 5.0)] == [0, 0, 1, 1]


def test_classifier_prior_policy_bounds_the_segment_by_the_label_change():
    from experiments.studies.label_prior import ClassifierPriorPolicy, label_delays
    from rhex_gym.world.grounds import GROUNDS, ground_segment
    from rhex_gym.world.track import Track

    gaits = ["run", "allround"]
    cells = {("allround", gr): _cell(0.6) for gr in GROUNDS}
    cells.update({("run", gr): _cell(0.8 if gr.startswith("k") else None) for gr in GROUNDS})
    names = {0: "k30000", 5: "sand"}
    policy = ClassifierPriorPolicy(cells, gaits, names, min_length=6.0, max_delay=1.5,
                                   margin=0.6)
    # unknown: the surviving gait; the label turns k30000 at x = 1.0: the ground began at
    # -0.5 or later, so reaches 5.5; run while x + 0.6 < 5.5
    steps = [(0.3, -1), (1.0, 0), (4.85, 0), (4.95, 0), (7.0, 5), (9.0, 5), (10.0, 0)]
    assert [policy(x, lab) for x, lab in steps] == [1, 0, 0, 1, 1, 1, 0]
    assert policy.changes == [(1.0, "k30000"), (7.0, "sand"), (10.0, "k30000")]
    track = Track([ground_segment("k30000", 6.5), ground_segment("sand", 3.0),
                   ground_segment("k30000", 5.0)])
    assert [(d["ground"], round(d["delay"], 6)) for d in label_delays(track, policy.changes)
            ] == [("k30000", 1.0), ("sand", 0.5), ("k30000", 0.5)]


def test_console_script_walk_classify_and_build_table(tmp_path, capsys):
    from rhex_gym.bridge.cli import main

    assert main(["walk", "--track", "uniform:15000", "--json", str(tmp_path / "w.json")]) == 0
    walk = json.loads((tmp_path / "w.json").read_text())
    assert walk["segments"][0]["stiffness"] == 15000.0 and walk["strides"] > 100
    track = [{"length": 4.0, "stiffness": 30000.0}]
    from rhex_gym.world.track import Track

    (tmp_path / "t.toml").write_text(Track(track).to_toml())
    assert main(["classify", "--track", str(tmp_path / "t.toml"), "--gait", "default",
                 "--json", str(tmp_path / "c.json")]) == 0
    out = json.loads((tmp_path / "c.json").read_text())
    assert out["steady"] > 0 and out["correct"] == out["steady"]
    assert main(["build-table", "--stiffness", "20000", "--gaits", "default", "--strides", "2",
                 "--jobs", "1", "--out", str(tmp_path / "t.npz")]) == 0
    from wrappers.core.table import MarkerTable

    assert len(MarkerTable.load(tmp_path / "t.npz")) == 1
    with pytest.raises(SystemExit):
        main(["build-table", "--out", str(tmp_path / "x.npz")])  # no ground given
    assert "give --stiffness" in capsys.readouterr().err


def test_interpreter_name_has_no_absolute_path():
    from rhex_gym.results_io import interpreter_name

    assert interpreter_name("/elsewhere/.venv/bin/python", "/elsewhere/.venv") == \
        ".venv/bin/python"
    assert interpreter_name("/opt/py/bin/python3", "/usr") == "python3"
    assert not interpreter_name().startswith("/")


def test_the_ceilings_compass_search_finds_the_top_of_a_hill_and_stops_at_the_box():
    import numpy as np

    from experiments.studies.continuous_ceilings import box_gait, compass

    top = np.array([0.3, -0.6, 0.1, 0.9])
    best, f, evals = compass(np.zeros(4), lambda a: -float(np.sum((a - top) ** 2)))
    assert np.allclose(best, top, atol=0.04) and evals > 8
    edge, _, _ = compass(np.zeros(4), lambda a: float(a[0]))  # the best lies beyond the box
    assert edge[0] == 1.0
    lo, hi = np.array([0.4, 0.55, 0.6, -0.2]), np.array([1.0, 0.75, 1.5, 0.2])
    g = box_gait(np.array([-1.0, 1.0, 0.0, 1.0]), lo, hi)
    assert (g.period, g.duty, g.sweep, g.offset) == (0.4, 0.75, 1.05, 0.2)
