"""SB3 smoke tests: a tiny PPO run on the wrapped env, evaluation, and resume after a kill."""

import json

import pytest

pytest.importorskip("stable_baselines3")

from experiments.evaluate_policies import interval  # noqa: E402
from experiments.policy_eval import LearnedPolicy, play  # noqa: E402
from experiments.train_sb3 import (  # noqa: E402
    latest_checkpoint,
    load_batch_policy,
    load_policy,
    read_curve,
    stats_path,
    train,
)
from rhex_gym.bridge.arms import ARMS, make_env  # noqa: E402
from rhex_gym.world.gaits import V1_GAITS  # noqa: E402
from rhex_gym.world.track import Track  # noqa: E402

GAITS = len(V1_GAITS)  # the study's action set (rhex_gym.bridge.arms.STUDY_GAITS)

TINY = {"n_steps": 64, "batch_size": 32, "n_epochs": 2}
TINY_VEC = {"n_steps": 8, "batch_size": 16, "n_epochs": 2}  # 2 sub-envs: rollouts of 16


def test_every_arm_builds_an_env_sb3_accepts():
    from stable_baselines3.common.env_checker import check_env

    for arm in ARMS:
        check_env(make_env(arm, track="uniform:15000"))
    with pytest.raises(ValueError, match="arm must be one of"):
        make_env("telepathy")


def test_smoke_train_and_evaluate(tmp_path):
    s = train("label", 32, 0, tmp_path / "run", n_envs=2, checkpoint_every=16,
              progress=False, ppo_kwargs=TINY_VEC)
    assert s["timesteps"] == 32
    assert stats_path(tmp_path / "run" / "model.zip").exists()  # observation statistics
    policy = load_policy(tmp_path / "run")
    assert 0 <= policy(make_env("label", track="uniform:15000").reset(seed=0)[0]) < GAITS
    [eps] = play("label", [LearnedPolicy(load_batch_policy(tmp_path / "run"))],
                 [("held_out", Track([{"length": 2.0, "stiffness": 20000.0}]))])
    assert eps[0]["strides"] > 0 and eps[0]["distance"] > 0
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["arm"] == "label" and cfg["ppo"]["n_steps"] == 8
    assert cfg["vec_env"] == "native"
    assert interval([1.0, 2.0, 3.0])[0] == 2.0
    cfg["gaits"] = cfg["gaits"][:-1]  # a run of another gait library is refused, not misread
    (tmp_path / "run" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="trained with gaits"):
        load_policy(tmp_path / "run")


def test_killed_training_resumes_to_the_same_timesteps(tmp_path, capsys):
    out = tmp_path / "killed"
    kw = {"n_envs": 2, "checkpoint_every": 16, "progress": False, "ppo_kwargs": TINY_VEC}
    first = train("proprio", 64, 1, out, stop_after=32, **kw)
    assert first["timesteps"] == 32 and not (out / "model.zip").exists()
    assert latest_checkpoint(out) is not None
    resumed = train("proprio", 64, 1, out, resume=True, **kw)
    # the kill came mid-rollout: the resume starts from the last update's checkpoint
    assert "resuming from ckpt_16_steps.zip at 16 timesteps" in capsys.readouterr().out
    whole = train("proprio", 64, 1, tmp_path / "whole", **kw)
    assert resumed["timesteps"] == whole["timesteps"] == 64
    assert (out / "model.zip").exists()
    # the learning curve: one row per rollout, the rollout the kill cut short not kept twice
    assert [r["timesteps"] for r in read_curve(out)] == [16, 32, 48, 64]
    assert [r["timesteps"] for r in read_curve(tmp_path / "whole")] == [16, 32, 48, 64]
    with pytest.raises(ValueError, match="--resume: seed"):
        train("proprio", 64, 2, out, resume=True, **kw)
    with pytest.raises(ValueError, match="--resume: vec_env"):
        train("proprio", 64, 1, out, resume=True, vec_env="sb3", **kw)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["obs_shape"] == [15]
    (out / "config.json").write_text(json.dumps({**cfg, "obs_shape": [11]}))
    with pytest.raises(ValueError, match="observation has shape"):
        train("proprio", 64, 1, out, resume=True, **kw)


def test_the_sb3_make_vec_env_path_still_trains(tmp_path):
    s = train("history", 64, 0, tmp_path / "old", n_envs=1, checkpoint_every=64,
              progress=False, ppo_kwargs=TINY, vec_env="sb3")
    assert s["timesteps"] == 64
    assert json.loads((tmp_path / "old" / "config.json").read_text())["vec_env"] == "sb3"


def test_vector_arms_give_the_single_env_observations():
    import numpy as np

    from rhex_gym.bridge.arms import make_vec_arm

    for arm in ARMS:
        venv = make_vec_arm(arm, 2, track="uniform:15000")
        single = make_env(arm, track="uniform:15000")
        assert venv.single_observation_space == single.observation_space, arm
        vobs, _ = venv.reset(seed=3)
        np.testing.assert_allclose(vobs[1], single.reset(seed=4)[0], rtol=1e-6, atol=1e-6)
        vobs, *_ = venv.step(np.array([2, 2]))
        np.testing.assert_allclose(vobs[1], single.step(2)[0], rtol=1e-5, atol=1e-5)


def test_check_gaits_refuses_another_library_by_name_or_by_clock(monkeypatch):
    from experiments import train_sb3
    from rhex_gym.world.gait import Gait
    from rhex_gym.world.gaits import GAIT_LIBRARY

    study = list(train_sb3.STUDY_GAITS)
    config = {"gaits": study, "gait_params": train_sb3.gait_params()}
    train_sb3.check_gaits("run", config)
    train_sb3.check_gaits("run", {"gaits": study})  # recorded before gait_params
    with pytest.raises(ValueError, match="trained with gaits"):
        train_sb3.check_gaits("run", {**config, "gaits": study[:-1]})
    with pytest.raises(ValueError, match="trained with gaits"):  # the whole v2 library
        train_sb3.check_gaits("run", {**config, "gaits": list(GAIT_LIBRARY)})
    monkeypatch.setitem(GAIT_LIBRARY, "run", Gait(0.45, 0.55, 1.50, 0.10))  # same name, new clock
    with pytest.raises(ValueError, match="gait 'run' was"):
        train_sb3.check_gaits("run", config)


def test_load_policy_refuses_a_run_trained_with_another_preview(tmp_path):
    from experiments import train_sb3

    config = {"arm": "oracle-preview", "gaits": list(train_sb3.STUDY_GAITS),
              "gait_params": train_sb3.gait_params(), "privileged_preview": 0.3}
    (tmp_path / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="privileged_preview = 0.3 m"):
        load_policy(tmp_path)


def test_training_envs_take_robot_variation_and_sensor():
    from experiments.train_sb3 import make_train_env

    venv = make_train_env("proprio", 2, 0, "native", 1,
                          {"robot_variation": "default", "sensor": "default"})
    venv.reset()
    inner = venv.venv.venv.unwrapped  # VecMonitor -> SB3VecEnv -> the vector env
    assert inner.template.robot_variation and inner.sensor is not None
    masses = [r.body_mass for r in inner.vsim.robots]
    assert len(set(masses)) == 2  # each sub-env its own robot
    venv.close()


def test_the_gait_set_of_a_run_and_of_its_evaluation(tmp_path):
    from experiments import evaluate_policies as ev
    from experiments import train_sb3
    from rhex_gym.world.gaits import GAIT_LIBRARY

    assert train_sb3.gait_set("v1") is None and train_sb3.gait_set("v2") == list(GAIT_LIBRARY)
    with pytest.raises(ValueError, match="'v1' or 'v2'"):
        train_sb3.gait_set("v3")
    assert train_sb3.run_gaits({}) == list(V1_GAITS)  # a run from before the choice
    assert train_sb3.run_gaits({"env": {"gaits": ["run", "fast"]}}) == ["run", "fast"]
    # the study's gaits keep the key of the evaluations stored before the choice
    stored = {"held_out": 50, "ood": 20, "seed": 0, "max_strides": None}
    assert ev.eval_config(50, 20, 0) == stored == ev.eval_config(50, 20, 0, None, list(V1_GAITS))
    assert ev.eval_config(50, 20, 0, None, list(GAIT_LIBRARY))["gaits"] == list(GAIT_LIBRARY)
    assert ev.fixed_candidates(list(V1_GAITS)) == list(ev.FIXED_CANDIDATES)
    assert ev.fixed_candidates(list(GAIT_LIBRARY))[-3:] == ["wade", "trudge", "glide"]
    runs = []
    for name, env in (("proprio-s0", None), ("proprio-s1", {"gaits": list(GAIT_LIBRARY)})):
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.json").write_text(json.dumps(
            {"arm": "proprio", **({"env": env} if env else {})}))
        runs.append(tmp_path / name)
    assert ev.runs_gaits(runs[:1]) == list(V1_GAITS)
    with pytest.raises(ValueError, match="runs of one gait set only, got 2"):
        ev.runs_gaits(runs)


def test_sac_on_the_continuous_clock_trains_resumes_with_its_buffer_and_plays(tmp_path, capsys):
    import numpy as np

    out = tmp_path / "sac"
    kw = {"n_envs": 1, "checkpoint_every": 24, "progress": False, "algo": "sac",
          "env_kwargs": {"action_mode": "continuous"},
          "sac_kwargs": {"learning_starts": 16, "batch_size": 8, "buffer_size": 1000}}
    first = train("proprio", 48, 0, out, stop_after=30, **kw)
    assert first["timesteps"] == 30 and (out / "checkpoints" / "ckpt_24_steps.replay.pkl").exists()
    train("proprio", 48, 0, out, resume=True, **kw)
    assert "resuming from ckpt_24_steps.zip at 24 timesteps" in capsys.readouterr().out
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["algo"] == "sac" and cfg["sac"]["batch_size"] == 8 and "ppo" not in cfg
    act = load_policy(out)
    clock = act(make_env("proprio", track="uniform:15000",
                         action_mode="continuous").reset(seed=0)[0])
    assert clock.shape == (4,) and np.all(np.abs(clock) <= 1.0)


def test_an_algorithm_that_does_not_fit_the_action_space_is_refused(tmp_path):
    from experiments.train_sb3 import main

    with pytest.raises(ValueError, match=r"algo 'sac' needs a Box action space"):
        train("proprio", 16, 0, tmp_path / "x", algo="sac")
    with pytest.raises(SystemExit):
        main(["--arm", "proprio", "--algo", "sac", "--timesteps", "8", "--seed", "0",
              "--out", str(tmp_path / "y")])


def test_the_cli_keeps_a_finished_run_and_names_a_bad_flag(tmp_path, capsys):
    """train_sb3.py refuses an --out that holds a run unless --resume, before any training,
    and names the one flag out of range with its value."""
    from experiments.train_sb3 import main

    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(SystemExit):
        main(["--arm", "proprio", "--out", str(tmp_path), "--timesteps", "8"])
    assert "already holds a run" in capsys.readouterr().err
    assert (tmp_path / "config.json").read_text() == "{}"
    with pytest.raises(SystemExit):
        main(["--arm", "proprio", "--out", str(tmp_path / "new"), "--n-envs", "0"])
    assert "--n-envs must be >= 1, got 0" in capsys.readouterr().err


def test_the_cli_gives_each_algorithm_its_own_batch_and_discount(tmp_path):
    """--batch-size and --gamma left out: SAC gets SAC_DEFAULTS' (not PPO's minibatch of 64);
    given: the value given, for either algorithm."""
    from experiments.train_sb3 import PPO_DEFAULTS, SAC_DEFAULTS, main

    base = ["--arm", "proprio", "--action-mode", "continuous", "--algo", "sac", "--n-envs", "1",
            "--timesteps", "110", "--learning-starts", "100", "--buffer-size", "500",
            "--seed", "0", "--no-progress"]
    main([*base, "--out", str(tmp_path / "a")])
    sac = json.loads((tmp_path / "a" / "config.json").read_text())["sac"]
    assert (sac["batch_size"], sac["gamma"]) == (SAC_DEFAULTS["batch_size"], SAC_DEFAULTS["gamma"])
    assert SAC_DEFAULTS["batch_size"] != PPO_DEFAULTS["batch_size"]
    main([*base, "--batch-size", "32", "--gamma", "0.95", "--out", str(tmp_path / "b")])
    sac = json.loads((tmp_path / "b" / "config.json").read_text())["sac"]
    assert (sac["batch_size"], sac["gamma"]) == (32, 0.95)
