"""The RL study: a tiny study on a local Ray instance equals the same study without Ray; it
resumes; the evaluation's ablations and curves do what they say."""

import json
import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from experiments import rl_study  # noqa: E402
from experiments.evaluate_policies import (  # noqa: E402
    ConstantTerrain,
    Recorder,
    ShuffledTerrain,
    gap_closed,
)
from experiments.policy_eval import FixedGait, TruthPolicy, eval_tracks, nearest_ground  # noqa: E402
from experiments.rl_curves import budget_check, windowed  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from rhex_gym.world.track import heldout_track_seed, ood_track, track_from_seed  # noqa: E402

TINY = ["--arms", "proprio", "label", "--seeds", "0", "--timesteps", "64", "--n-envs", "8",
        "--n-steps", "8", "--batch-size", "32", "--procs", "1", "--held-out", "2", "--ood", "1",
        "--eval-max-strides", "8"]


def tiny_study(tmp_path, name, *extra):
    return rl_study.main([*TINY, "--runs", str(tmp_path / name / "runs"),
                          "--results", str(tmp_path / name / "results"), *extra])


def test_a_tiny_study_on_ray_gives_the_local_results_and_resumes(tmp_path, capsys):
    pytest.importorskip("ray", reason="the cluster extra: pip install -e '.[cluster]'")
    local = tiny_study(tmp_path, "local", "--local")
    on_ray = tiny_study(tmp_path, "ray")
    assert on_ray["table"] == local["table"]
    assert set(local["table"]) >= {"proprio", "label", "label held constant", "label shuffled",
                                   "label age removed",
                                   "baseline: per-ground best gait, true ground 3 strides late",
                                   "baseline: per-ground best gait for the label"}
    assert any(k.startswith("baseline: best fixed gait") for k in local["table"])
    assert set(local["ablation_drop"]) == {"label held constant", "label shuffled",
                                           "label age removed"}
    for name in ("rl_eval.json", "rl_eval.png", "rl_curves.png", "rl_runs/label-s0.json",
                 "rl_runs/label-s0.curve.csv", "rl_eval/label.json",
                 "rl_eval/baselines.json"):
        assert (tmp_path / "ray" / "results" / name).exists(), name
    out = capsys.readouterr().out
    assert "train label-s0: done" in out and "evaluate label: done" in out
    # run again: nothing is retrained or re-evaluated, the same table comes out
    stored = tmp_path / "local" / "results" / "rl_eval" / "label.json"
    before = stored.stat().st_mtime_ns
    again = tiny_study(tmp_path, "local", "--local")
    assert again["table"] == local["table"] and stored.stat().st_mtime_ns == before
    summary = json.loads((tmp_path / "local" / "runs" / "label-s0" /
                          "train_summary.json").read_text())
    assert summary["timesteps"] == 64


def test_the_study_refuses_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit):
        rl_study.main(["--n-envs", "7", "--procs", "2", "--local"])
    assert "--n-envs (7) must be a multiple of --procs (2)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        rl_study.main(["--gamma", "1.5", "--local"])
    assert "--gamma in (0, 1] (1.5)" in capsys.readouterr().err


def test_evaluation_tracks_are_the_held_out_and_ood_seeds():
    tracks = eval_tracks(3, 2)
    assert [w for w, _ in tracks] == ["held_out"] * 3 + ["mixed"] + ["ood"] * 2
    want = track_from_seed("random", heldout_track_seed(2))
    assert [s.length for s in tracks[2][1].segments] == [s.length for s in want.segments]
    assert [s.length for s in tracks[-1][1].segments] == [s.length for s in ood_track(1).segments]


def test_nearest_ground_maps_every_ood_segment_to_a_library_ground():
    for k in range(5):
        for seg in ood_track(k).segments:
            name = nearest_ground(seg)
            assert name in GROUNDS
            if seg.friction is not None:
                assert name == "ice"
            elif seg.bearing is not None:
                assert name in ("sand", "mud")
            else:
                assert abs(math.log(seg.stiffness / GROUNDS[name]["stiffness"])) <= \
                    math.log(2.0) / 2 + 1e-9 or name in ("k5000", "k30000")


def test_truth_policy_lags_by_whole_strides():
    track = track_from_seed("random", heldout_track_seed(0))
    first, second = track.segments[0], track.segments[1]
    best = {g: i for i, g in enumerate(GROUNDS)}
    now, late = TruthPolicy(best), TruthPolicy(best, lag=2)
    now.reset([track])
    late.reset([track])
    xs = [first.length - 0.1, first.length + 0.1, first.length + 0.3, first.length + 0.5]
    a_now = [int(now.act(None, [x])[0]) for x in xs]
    a_late = [int(late.act(None, [x])[0]) for x in xs]
    g1, g2 = best[nearest_ground(first)], best[nearest_ground(second)]
    assert a_now == [g1, g2, g2, g2]
    assert a_late == [g1, g1, g1, g2]  # x two stride starts ago
    assert FixedGait(3).act(np.zeros((4, 2)), None).tolist() == [3] * 4


def test_ablations_change_only_the_terrain_columns():
    obs = np.arange(12, dtype=np.float32).reshape(2, 6)
    const = ConstantTerrain(slice(4, None), np.array([-1.0, -2.0], np.float32))(obs)
    assert const[:, :4].tolist() == obs[:, :4].tolist() and const[:, 4:].tolist() == \
        [[-1, -2], [-1, -2]]
    rec = Recorder(slice(4, None))
    for _ in range(3):
        rec(obs)
    pools = rec.pools([{"strides": 2}, {"strides": 3}])
    assert [len(p) for p in pools] == [2, 3]
    pools = [np.array([[100.0, 101.0]]), np.array([[200.0, 201.0], [300.0, 301.0]])]
    shuffled = ShuffledTerrain(slice(4, None), pools, seed=0)
    for _ in range(10):
        s = shuffled(obs)
        assert s[0, 4:].tolist() == [100.0, 101.0]
        assert s[1, 4:].tolist() in ([200.0, 201.0], [300.0, 301.0])
        assert s[:, :4].tolist() == obs[:, :4].tolist()


def test_gap_closed_and_its_interval():
    g = gap_closed([5.0, 5.1, 4.9], [0.0, 0.1, -0.1], [10.0, 10.1, 9.9])
    assert g["gap_closed"] == pytest.approx(0.5)
    assert g["interval"][0] < 0.5 < g["interval"][1] < 0.6


def test_curves_are_windowed_by_episodes_and_the_budget_check_tells_flat_from_rising(tmp_path):
    rows = [{"timesteps": 10, "episodes": 1, "mean_return": 1.0},
            {"timesteps": 20, "episodes": 3, "mean_return": 3.0},
            {"timesteps": 30, "episodes": 0, "mean_return": math.nan}]
    w = windowed(rows, np.array([0, 20, 40]))
    assert w[0] == pytest.approx((1 * 1 + 3 * 3) / 4) and math.isnan(w[1])
    paths = {}
    for name, slope in (("flat-s0", 0.0), ("flat-s1", 0.0), ("rising-s0", 1.0)):
        path = tmp_path / f"{name}.curve.csv"
        lines = ["timesteps,episodes,mean_return,mean_strides"]
        lines += [f"{t},5,{10 + slope * t / 100},100" for t in range(100, 1001, 100)]
        path.write_text("\n".join(lines) + "\n")
        paths[name] = path
    check = budget_check(paths, 1000)["arms"]
    assert check["flat"]["flattened"] and not check["rising"]["flattened"]


def test_a_tiny_continuous_sac_study_trains_evaluates_and_sets_the_ceiling_baselines(tmp_path):
    out = rl_study.main([
        "--arms", "proprio", "label", "--seeds", "0", "--timesteps", "24", "--n-envs", "2",
        "--batch-size", "8", "--procs", "1", "--held-out", "2", "--ood", "1",
        "--eval-max-strides", "6", "--action-mode", "continuous", "--algo", "sac", "--local",
        "--runs", str(tmp_path / "runs"), "--results", str(tmp_path / "results")])
    cfg = json.loads((tmp_path / "runs" / "label-s0" / "config.json").read_text())
    assert cfg["algo"] == "sac" and cfg["env"]["action_mode"] == "continuous"
    assert {"proprio", "label", "label shuffled",
            "baseline: per-ground best clock, true ground",
            "baseline: per-ground best clock for the label"} <= set(out["table"])
    assert any(k.startswith("baseline: best fixed clock") for k in out["table"])
    assert out["config"]["action_mode"] == "continuous"


def test_sac_on_discrete_gaits_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        rl_study.main([*TINY, "--algo", "sac", "--local", "--runs", str(tmp_path / "r")])
    assert "--algo sac needs a Box action space" in capsys.readouterr().err


def test_the_shifted_continuous_study_trains_and_evaluates_under_the_shift(tmp_path, capsys):
    args = ["--arms", "proprio", "--seeds", "0", "--timesteps", "16", "--n-envs", "2",
            "--n-steps", "8", "--batch-size", "8", "--procs", "1", "--held-out", "1",
            "--ood", "1", "--eval-max-strides", "4", "--action-mode", "continuous", "--local",
            "--runs", str(tmp_path / "runs"), "--results", str(tmp_path / "results")]
    out = rl_study.main([*args, "--robot-variation", "default", "--sensor", "default"])
    cfg = json.loads((tmp_path / "runs" / "proprio-s0" / "config.json").read_text())
    assert cfg["env"]["robot_variation"] == "default" and cfg["env"]["sensor"] == "default"
    assert out["config"]["env"] == {"robot_variation": "default", "sensor": "default"}
    base = json.loads((tmp_path / "results" / "rl_eval" / "baselines.json").read_text())
    assert base["config"]["env"] == out["config"]["env"]
    with pytest.raises(ValueError, match="shift"):  # the nominal study in the same folder
        rl_study.main(args)
    with pytest.raises(SystemExit):
        rl_study.main([*TINY, "--sensor", "default", "--local",
                       "--runs", str(tmp_path / "r")])
    assert "--robot-variation and --sensor are of the continuous study" in \
        capsys.readouterr().err
