"""Offline classification of joint logs (wrappers.logs): file format, strides, steady test,
tables from labelled logs, cross-validation by log, the env's own logs, the console script."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wrappers.logs import (
    JointLog,
    LogError,
    LogFormat,
    LogTable,
    build_table,
    classify_env_log,
    classify_log,
    cross_validate,
    estimate_period,
    folds_by_log,
    log_strides,
    read_labelled_logs,
    read_log,
    write_log,
)
from wrappers.logs.classify import steady_flags
from wrappers.logs.cli import main as logs_main
from wrappers.logs.strides import periodic_part, rotating
from wrappers.logs.synthetic import synthetic_log, synthetic_logs


def full_log(n: int = 80) -> JointLog:
    t = np.arange(n) / 40.0
    x = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t) + 0.1 * t], axis=1)
    refs = np.stack([np.sin(2 * np.pi * t) * 0.9, np.full(n, np.nan)], axis=1)
    return JointLog(t, x, ("a", "b"), refs, phase=t % 1.0,
                    row_labels=np.where(t < 1.0, "sand", "mud"),
                    gait=np.tile([0.6, 0.5, 1.0, 0.1], (n, 1)), label=None, period=1.0)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_log_files_round_trip_exactly(tmp_path, suffix):
    log = full_log()
    path = tmp_path / f"walk{suffix}"
    write_log(log, path)
    back = read_log(path)
    assert back.names == log.names and back.period == 1.0
    for key in ("t", "channels", "phase", "gait"):
        assert np.array_equal(getattr(back, key), getattr(log, key)), key
    assert np.array_equal(np.isnan(back.refs), np.isnan(log.refs))
    assert np.array_equal(back.refs[:, 0], log.refs[:, 0])
    assert list(back.row_labels) == list(log.row_labels)
    assert not list(tmp_path.glob(".*partial"))  # written atomically


@pytest.mark.parametrize("text, match", [
    ("# period [s]: 1\nq\n1\n2\n3\n4\n", "no time column"),
    ("t,q\n0,1\n0.1,2\n0.1,3\n0.3,4\n", "at least 4 samples"),  # a repeated time dropped
    ("t,q\n0,1\nx,2\n0.2,3\n0.3,4\n", r"column 't' row 1 is 'x'"),
    ("t,q\n0,1\n0.1,x\n0.2,3\n0.3,4\n", r"column 'q' row 1 is 'x'"),
    ("t,q,r.ref\n0,1,1\n0.1,2,1\n0.2,3,1\n0.3,4,1\n", r"\['r.ref'\] have no channel"),
    ("# period [s]: soon\nt,q\n0,1\n0.1,2\n0.2,3\n0.3,4\n", "header 'period \\[s\\]' is 'soon'"),
    ("t,q\n0,1\n0.1,2\n", "at least 4 samples"),
    ("t,q\n0,1,2\n0.1,2\n", "data row 0 has 3 fields"),
])
@pytest.mark.filterwarnings("ignore:.*repeating a time dropped")
def test_bad_logs_say_which_field_and_value(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LogError, match=match):
        read_log(path)


def test_bad_files_and_shapes():
    with pytest.raises(LogError, match="no such log file"):
        read_log("nowhere.csv")
    with pytest.raises(LogError, match="1 to 24 channels"):
        JointLog(np.arange(10.0), np.zeros((10, 25)), tuple(f"q{i}" for i in range(25)))
    with pytest.raises(LogError, match="distinct channel names"):
        JointLog(np.arange(10.0), np.zeros((10, 2)), ("q", "q"))


def test_period_from_the_signal():
    rng = np.random.default_rng(3)
    for strides, rate, tol in ((2.3, 10.0, 0.02), (3.0, 20.0, 0.01), (12.0, 50.0, 0.001)):
        logs = [synthetic_log(g, strides=strides, rate=rate, jitter=0.0, period=0.8, rng=rng)
                for g in range(0, 8, 2)]
        errs = [estimate_period(log) / 0.8 - 1 for log in logs]
        assert max(abs(e) for e in errs) < tol, (strides, rate, errs)


def test_phase_channel_sets_the_strides():
    log = synthetic_log(2, strides=5.3, rate=50.0, jitter=0.0, period=0.5,
                        rng=np.random.default_rng(0), phase_channel=True)
    st = log_strides(log)
    assert st.period_source == "phase"
    assert np.allclose(np.diff(st.starts), 0.5, rtol=1e-9)
    assert len(st) in (4, 5)


def test_a_rotating_joint_is_unwrapped_and_detrended():
    t = np.arange(0, 6, 0.01)
    wobble = 0.3 * np.sin(2 * np.pi * t / 0.6)
    angle = (2 * np.pi * t / 0.6 + wobble) % (2 * np.pi)  # RHex's leg, logged in one turn
    log = JointLog(t, angle, ("hip",))
    assert rotating(angle) and not rotating(wobble)
    part = periodic_part(log)[:, 0]
    assert np.max(np.abs(part - (wobble - wobble.mean()))) < 0.03  # the fitted line
    st = log_strides(log)
    assert np.max(np.abs(st.markers[..., 0] - st.markers[0, :, 0])) < 1e-3  # whole turns
    assert abs(estimate_period(log) / 0.6 - 1) < 1e-3


def test_steady_flags_tell_a_transient_from_a_limit_cycle():
    t = np.arange(0, 12, 0.02)
    cycle = np.sin(2 * np.pi * t) + 0.3 * np.sin(4 * np.pi * t + 1)
    x = cycle * (1 + 2.0 * np.exp(-t / 1.0))  # settles onto the cycle
    log = JointLog(t, np.stack([x, np.roll(x, 7)], 1), ("a", "b"), period=1.0)
    d, steady, _ = steady_flags(log, log_strides(log))
    assert not steady[:3].any() and steady[-5:].all()
    assert math.isinf(d[0])


def test_folds_keep_every_log_on_one_side():
    logs = synthetic_logs(5, seed=1, grounds=4)
    folds = folds_by_log(logs, 5)
    flat = [i for f in folds for i in f]
    assert sorted(flat) == list(range(len(logs)))  # a partition of the logs
    for f in folds:  # every ground is in every training set
        train = {logs[i].label for i in range(len(logs)) if i not in f}
        assert train == {log.label for log in logs}
    with pytest.raises(LogError, match="folds >= 2"):
        folds_by_log(logs, 1)


def test_learned_table_from_synthetic_logs_of_eight_grounds():
    """Issue 16: 8 grounds, 3 channels, 20 Hz, 3 strides per log: >= 95% per log, cross-
    validated by log; no clock reference, the period estimated from each log."""
    logs = synthetic_logs(10, seed=0, grounds=8, channels=3, rate=20.0, strides=(3.0, 3.0),
                          noise=0.1)
    r = cross_validate(logs, folds=5, seed=0)
    assert r["logs"] == 80 and r["per_log_accuracy"] >= 0.95


@pytest.mark.parametrize("channels, rate", [(1, 10.0), (24, 20.0)])
def test_one_to_24_channels_and_10_hz(channels, rate):
    logs = synthetic_logs(6, seed=2, grounds=8, channels=channels, rate=rate,
                          strides=(2.5, 6.0), noise=0.1)  # logs of different lengths
    assert len({len(log.t) for log in logs}) > 10
    r = cross_validate(logs, folds=3, seed=0)
    assert r["per_log_accuracy"] >= 0.9


def test_two_strides_are_enough():
    rng = np.random.default_rng(5)
    table = build_table(synthetic_logs(6, seed=4, grounds=8))
    log = synthetic_log(3, strides=2.05, rate=20.0, rng=rng, jitter=0.0)
    res = classify_log(log, table, period=log.t[-1] / 2.05)
    assert len(res.labels) == 2 and res.log_label == "g3"


def test_table_checks_channels_and_saves(tmp_path):
    logs = synthetic_logs(3, seed=0, grounds=3)
    for matcher in ("template", "learned"):
        table = build_table(logs, matcher=matcher)
        table.save(tmp_path / "t.npz")
        back = LogTable.load(tmp_path / "t.npz")
        m = log_strides(logs[0]).markers[0]
        assert np.allclose(back.scores(m), table.scores(m))
    other = synthetic_log(0, channels=2, rng=np.random.default_rng(0))
    with pytest.raises(LogError, match=r"lacks the table's channels \['q2'\]"):
        classify_log(other, table)
    unlabelled = JointLog(logs[0].t, logs[0].channels, logs[0].names)
    with pytest.raises(LogError, match="no ground label"):
        build_table([unlabelled])
    with pytest.raises(LogError, match="not a log table"):
        (tmp_path / "x.npz").write_bytes(b"junk")
        LogTable.load(tmp_path / "x.npz")


def test_env_logs_give_the_wrappers_labels(tmp_path):
    """Issue 16: the env's walks, written to CSV and read back, get the labels the wrapper
    gave online (stride label, steady flag and held label of every stride)."""
    from rhex_gym.bridge.walk_logs import walk_log
    from wrappers.core.table import MarkerTable
    from wrappers.gym.observation import DEFAULT_TABLE

    table = MarkerTable.load(DEFAULT_TABLE)
    for track, gait in (("table1", "default"), ("mixed", "slow")):
        log, online = walk_log(track, gait, 0, max_strides=70)
        write_log(log, tmp_path / "walk.csv")
        labs = classify_env_log(read_log(tmp_path / "walk.csv"), table)
        assert len(labs) == len(online) == 70
        assert [(a.stride_label, a.steady, a.held_label) for a in labs] == \
            [(o["stride_label"], o["steady"], o["held_label"]) for o in online]
        assert sum(a.steady for a in labs) > 40


def test_steady_test_of_logs_agrees_with_eq3_on_an_env_walk():
    from rhex_gym.bridge.walk_logs import walk_log

    log, online = walk_log("table1", "default", 0, max_strides=120)
    hips = JointLog(log.t, log.channels[:, :2], log.names[:2], log.refs[:, :2], log.phase)
    _, steady, _ = steady_flags(hips, log_strides(hips))
    paper = np.array([o["steady"] for o in online])
    n = min(len(steady), len(paper))
    assert np.mean(steady[:n] == paper[:n]) > 0.95


def test_console_script(tmp_path, capsys):
    for i, log in enumerate(synthetic_logs(4, seed=0, grounds=3)):
        folder = tmp_path / "logs" / log.label
        folder.mkdir(parents=True, exist_ok=True)
        write_log(JointLog(log.t, log.channels, log.names), folder / f"log{i}.csv")
    logs = read_labelled_logs([tmp_path / "logs"])
    assert len(logs) == 12 and {log.label for log in logs} == {"g0", "g1", "g2"}
    table = tmp_path / "table.npz"
    assert logs_main(["build", str(tmp_path / "logs"), "--out", str(table)]) == 0
    one = sorted((tmp_path / "logs" / "g1").iterdir())[0]
    out = tmp_path / "labels.json"
    pytest.importorskip("matplotlib")
    assert logs_main(["classify", str(one), "--table", str(table), "--json", str(out),
                      "--plot", str(tmp_path / "labels.png")]) == 0
    result = json.loads(out.read_text())
    assert result["log_label"] == "g1" and len(result["labels"]) == len(result["steady"])
    assert (tmp_path / "labels.png").stat().st_size > 0
    assert logs_main(["crossval", str(tmp_path / "logs"), "--folds", "3", "--json",
                      str(tmp_path / "cv.json")]) == 0
    assert json.loads((tmp_path / "cv.json").read_text())["logs"] == 12
    assert logs_main(["classify", str(one), "--table", str(tmp_path / "none.npz")]) == 2
    assert "no file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        logs_main(["build", str(tmp_path / "logs"), "--out", str(tmp_path / "t.txt")])


def test_another_robots_csv(tmp_path):
    """A log as another robot writes it: semicolons, time in ms, extra non-joint columns, a
    phase in radians; read with a LogFormat, and through the console script's options."""
    src = synthetic_log(4, channels=2, rate=50.0, strides=4.0, jitter=0.0, period=0.8,
                        rng=np.random.default_rng(1), phase_channel=True)
    lines = ["Time;knee_l;knee_r;status;cpg_phase"]
    for i, t in enumerate(src.t):
        row = (1000 * t, src.channels[i, 0], src.channels[i, 1], 2 * np.pi * src.phase[i])
        lines.append("{!r};{!r};{!r};ok;{!r}".format(*(float(v) for v in row)))
    path = tmp_path / "robot.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match=r"columns \['status'\] are not numbers"):
        log = read_log(path, fmt=LogFormat(time_unit="ms", phase_column="cpg_phase",
                                           phase_unit="rad"))
    assert log.names == ("knee_l", "knee_r")
    fmt = LogFormat(time_unit="ms", channels=("knee_*",), phase_column="cpg_phase",
                    phase_unit="rad")
    log = read_log(path, fmt=fmt)
    assert log.names == ("knee_l", "knee_r") and np.allclose(log.t, src.t, rtol=1e-12)
    assert np.allclose(log.phase, src.phase)
    st = log_strides(log)
    assert st.period_source == "phase" and np.allclose(np.diff(st.starts), 0.8)
    with pytest.raises(LogError, match="'ankle' matches no column"):
        read_log(path, fmt=LogFormat(time_unit="ms", channels=("ankle",)))
    with pytest.raises(LogError, match="time_unit must be one of"):
        LogFormat(time_unit="min")
    table = tmp_path / "t.npz"
    build_table([synthetic_log(g, channels=2, rate=50.0, period=0.8,
                               rng=np.random.default_rng(g)) for g in range(8)]).save(table)
    args = ["--time-unit", "ms", "--channels", "knee_*", "--phase-column", "cpg_phase",
            "--phase-unit", "rad"]
    # the table's channels are q0, q1: a clear error, exit code 2
    assert logs_main(["classify", str(path), "--table", str(table), *args]) == 2


def test_log_walk_and_classify_commands(tmp_path, capsys):
    from rhex_gym.bridge.cli import main as gym_main

    log = tmp_path / "walk.npz"
    assert gym_main(["log-walk", "--track", "table1", "--strides", "25", "--out", str(log)]) == 0
    out = tmp_path / "walk.json"
    assert logs_main(["classify", str(log), "--table", "table1", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert len(result["labels"]) == 25 and result["log_label"] == "k30000"
    with pytest.raises(SystemExit):
        gym_main(["log-walk", "--out", str(tmp_path / "walk.txt")])
    generic = tmp_path / "generic.csv"
    write_log(JointLog(np.arange(100) / 50.0, np.sin(np.arange(100) / 5.0), ("q",)), generic)
    assert logs_main(["classify", str(generic), "--table", "table1"]) == 2
    assert "classifies the env's own logs" in capsys.readouterr().err


def test_cross_validation_never_sees_a_test_log():
    """Each log its own ground: a fold's table never holds its test logs' grounds, so an
    honest cross-validation gets every log wrong."""
    logs = synthetic_logs(2, seed=3, grounds=6)
    for i, log in enumerate(logs):
        log.label = f"log{i}"
    assert cross_validate(logs, folds=4)["per_log_accuracy"] == 0.0


def test_period_of_two_strides_and_of_dense_logs():
    rng = np.random.default_rng(7)
    log = synthetic_log(5, strides=2.2, rate=20.0, jitter=0.0, period=0.7, rng=rng)
    assert abs(estimate_period(log) / 0.7 - 1) < 0.01
    assert len(log_strides(log)) == 2
    t = np.arange(0, 20, 0.001)  # 1 kHz, noisy: no short-lag false peak
    x = np.sin(2 * np.pi * t / 0.8) + 0.05 * rng.standard_normal(len(t))
    assert abs(estimate_period(JointLog(t, x, ("q",))) / 0.8 - 1) < 1e-3
    knee = 0.3 * np.sin(2 * np.pi * t) + np.sin(4 * np.pi * t + 0.5)  # strong 2nd harmonic
    assert abs(estimate_period(JointLog(t, knee, ("q",))) - 1.0) < 1e-3
    exact = JointLog(np.arange(40) / 20.0, np.sin(np.arange(40) * np.pi / 10), ("q",))
    assert len(log_strides(exact, period=1.0)) == 2  # 2 strides ending at 2 T - dt


def test_phase_in_the_wrong_unit_and_noisy_phase():
    t = np.arange(0, 5, 0.001)
    x = np.sin(2 * np.pi * t)
    with pytest.raises(LogError, match="give its unit"):
        log_strides(JointLog(t, x, ("q",), phase=(2 * np.pi * t) % (2 * np.pi)))
    noisy = (t + 0.005 * np.random.default_rng(0).standard_normal(len(t))) % 1.0
    st = log_strides(JointLog(t, x, ("q",), phase=noisy))
    assert len(st) == 3 and np.allclose(np.diff(st.starts), 1.0, atol=0.02)  # starts 1 .. 4 s


def test_turning_joints_in_degrees_or_unwrapped():
    t = np.arange(0, 6, 0.005)
    turn = np.degrees(2 * np.pi * t / 0.6 + 0.3 * np.sin(2 * np.pi * t / 0.6))
    for x in (turn % 360.0, turn, np.radians(turn)):
        st = log_strides(JointLog(t, x, ("hip",)))
        spread = np.ptp(st.markers[..., 0], axis=1).mean()  # the wobble, 0.6 rad or 34 deg
        assert np.ptp(st.markers[..., 0].mean(axis=1)) < 0.02 * spread  # no climb per stride


def test_constant_align_channel_is_refused():
    t = np.arange(0, 4, 0.01)
    log = JointLog(t, np.stack([np.ones_like(t), np.sin(2 * np.pi * t)], 1), ("c", "q"),
                   period=1.0)
    with pytest.raises(LogError, match="align channel 'c' has no fundamental"):
        log_strides(log)
    assert len(log_strides(log, align_channel=1)) == 4


def test_steady_limit_does_not_grow_at_low_rates():
    """Noise-free logs: the steady limit is STEADY_REL whatever the rate (a third-difference
    noise estimate alone takes a 10 Hz stride's curvature for noise)."""
    from wrappers.logs.classify import STEADY_REL

    for rate in (10.0, 20.0, 100.0):
        log = synthetic_log(2, rate=rate, strides=6.0, jitter=0.0, noise=0.0,
                            rng=np.random.default_rng(1))
        _, steady, limit = steady_flags(log, log_strides(log))
        assert limit == pytest.approx(STEADY_REL, rel=0.05) and steady[1:].all()


def test_messy_csv_rows(tmp_path):
    t = np.arange(60) / 20.0
    rows = [f"{v!r} {float(np.sin(2 * np.pi * v))!r}" for v in t.tolist()]
    rows[5] = f"{float(t[5])!r} nan"  # a missing value
    rows.insert(9, rows[8])  # a repeated time
    path = tmp_path / "spaces.csv"
    path.write_text("\ufefftime q\n" + "\n".join(rows) + "\n")  # BOM, spaces
    with pytest.warns(UserWarning, match="1 rows with a missing value dropped; 1 rows "
                                         "repeating a time dropped"):
        log = read_log(path)
    assert len(log.t) == 59 and log.meta["rows_missing"] == 1
