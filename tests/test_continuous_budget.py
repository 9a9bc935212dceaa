"""The budget criterion of the continuous study (experiments/studies/continuous_budget.py)."""

import pytest

from experiments.studies.continuous_budget import by_arm, checkpoints, first_reaching, main


def test_first_reaching_is_the_first_checkpoint_at_the_target():
    assert first_reaching([10, 20, 30], [1.0, 5.0, 4.0], 4.5) == 20
    assert first_reaching([10, 20, 30], [1.0, 2.0, 3.0], 4.5) is None
    assert first_reaching([10, 20], [4.5, 1.0], 4.5) == 10


def test_arms_average_their_seeds_on_the_checkpoints_all_seeds_have():
    curves = [{"arm": "label", "run": "label-s0", "timesteps": [10, 20, 30],
               "mean_return": [1.0, 3.0, 5.0]},
              {"arm": "label", "run": "label-s1", "timesteps": [10, 30],
               "mean_return": [3.0, 1.0]},
              {"arm": "proprio", "run": "proprio-s0", "timesteps": [10, 20],
               "mean_return": [0.0, 4.0]}]
    out = by_arm(curves, 3.0)
    assert out["label"]["timesteps"] == [10, 30]
    assert out["label"]["seed_mean_return"] == [2.0, 3.0]
    assert out["label"]["strides_to_target"] == 30  # the seed mean, not the best seed
    assert out["label"]["per_seed_strides_to_target"] == {"label-s0": 20, "label-s1": 10}
    assert out["proprio"]["strides_to_target"] == 20 and out["proprio"]["seeds"] == 1


def test_checkpoints_every_kth_and_the_final_model(tmp_path):
    run = tmp_path / "label-s0"
    (run / "checkpoints").mkdir(parents=True)
    for t in (100, 200, 300, 400):
        (run / "checkpoints" / f"ckpt_{t}_steps.zip").write_bytes(b"")
    (run / "model.zip").write_bytes(b"")
    (run / "train_summary.json").write_text('{"timesteps": 450}')
    assert [t for t, _ in checkpoints(run)] == [100, 200, 300, 400, 450]
    assert [t for t, _ in checkpoints(run, 2)] == [200, 400, 450]
    assert checkpoints(run, 2)[-1][1].name == "model.zip"


@pytest.mark.parametrize("args, message", [
    (["--tracks", "0"], "--tracks must be >= 1"), (["--every", "0"], "--every must be >= 1"),
    (["--fraction", "1.5"], "--fraction and --also in (0, 1]")])
def test_bad_arguments_are_named(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit):
        main(["--runs", str(tmp_path), *args])
    assert message in capsys.readouterr().err


def test_a_folder_without_runs_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--runs", str(tmp_path)])
    assert "no runs" in capsys.readouterr().err


def _fake_run(root, name, env):
    import json

    d = root / name
    d.mkdir()
    (d / "config.json").write_text(json.dumps({"arm": name.split("-s")[0], "env": env}))


def test_runs_of_two_conditions_or_of_discrete_gaits_are_refused(tmp_path, capsys):
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    _fake_run(mixed, "label-s0", {"action_mode": "continuous"})
    _fake_run(mixed, "label-s1", {"action_mode": "continuous", "sensor": "default"})
    with pytest.raises(SystemExit):
        main(["--runs", str(mixed)])
    assert "runs of one condition only" in capsys.readouterr().err
    discrete = tmp_path / "discrete"
    discrete.mkdir()
    _fake_run(discrete, "proprio-s0", {})
    with pytest.raises(SystemExit):
        main(["--runs", str(discrete)])
    assert "runs of discrete gaits" in capsys.readouterr().err


def test_stored_curves_give_the_targets_without_playing(tmp_path):
    import json

    stored = {"runs": "runs/x", "condition": {}, "tracks": 2, "every": 1, "seed": 0,
              "ceiling": 10.0, "machine": {},
              "curves": [{"arm": "label", "run": "label-s0", "timesteps": [10, 20],
                          "mean_return": [8.6, 9.6], "falls": [0, 0]}]}
    path = tmp_path / "b.json"
    path.write_text(json.dumps(stored))
    out = main(["--curves", str(path), "--also", "0.85", "--json", str(tmp_path / "o.json")])
    assert out["arms"]["label"]["strides_to_target"] == 20  # 95% of 10
    assert out["more_targets"]["0.85"]["label"]["strides_to_target"] == 10
    assert json.loads((tmp_path / "o.json").read_text())["target"] == 9.5


def test_a_bad_stored_result_is_refused_by_name(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"runs": "x"}')
    for path in (bad, tmp_path / "missing.json"):
        with pytest.raises(SystemExit):
            main(["--curves", str(path)])
        assert f"--curves {path}: not a stored result" in capsys.readouterr().err
