"""Data sets of logs (wrappers.logs): no data set lost to one bad log, the consensus period,
short logs from rest, the mlp matcher, the raw-window baseline, and what a new user of
``rhex-logs`` met (segments, one source of truth, plots, missing columns)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rhex_gym.bridge.run_logs import DEV_GROUNDS, dev_set, rough_track
from wrappers.logs import (
    JointLog,
    LogError,
    LogTable,
    build_table,
    classify_log,
    cross_validate,
    log_strides,
    read_labelled_logs,
    stride_logs,
    write_log,
)
from wrappers.logs.classify import stride_weights
from wrappers.logs.cli import main as logs_main
from wrappers.logs.mlp import Mlp, best_temperature
from wrappers.logs.synthetic import synthetic_log, synthetic_logs

BAD_LOGS = {  # name: (file text, the kind of failure it must get)
    "header_only.csv": ("t,q0,q1,q2\n", "too short"),
    "one_row.csv": ("t,q0,q1,q2\n0,1,2,3\n", "too short"),
    "nan_rows.csv": ("t,q0,q1,q2\n" + "".join(f"{i / 20},nan,{i},1\n" for i in range(60)),
                     "non-finite"),
    "constant.csv": ("t,q0,q1,q2\n" + "".join(f"{i / 20},1.5,2.5,3\n" for i in range(60)),
                     "constant"),
    "text.csv": ("t,q0,q1,q2\n0,a,b,c\n0.1,c,d,e\n", "unreadable"),
    "two_channels.csv": ("t,q0,q1\n" + "".join(f"{i / 20},{np.sin(i / 3)},{np.cos(i / 3)}\n"
                                                for i in range(60)), "channels"),
    "truncated.npz": ("PK\x03\x04 not a whole archive", "unreadable"),
}


def ground_folders(tmp_path, logs, bad: bool = True):
    for i, log in enumerate(logs):
        folder = tmp_path / "logs" / log.label
        folder.mkdir(parents=True, exist_ok=True)
        write_log(JointLog(log.t, log.channels, log.names), folder / f"log{i:03d}.csv")
    if bad:
        for name, (text, _) in BAD_LOGS.items():
            (tmp_path / "logs" / "g0" / name).write_text(text)
    return tmp_path / "logs"


def test_bad_logs_are_listed_and_the_rest_cross_validated(tmp_path, capsys):
    folder = ground_folders(tmp_path, synthetic_logs(5, seed=0, grounds=3))
    out = tmp_path / "cv.json"
    assert logs_main(["crossval", str(folder), "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["logs"] == 15 and r["lost"] == len(BAD_LOGS)
    kinds = {f["log"].rsplit("/", 1)[-1]: f["kind"] for f in r["failures"]}
    assert kinds == {name: kind for name, (_, kind) in BAD_LOGS.items()}
    err = capsys.readouterr().err
    assert f"{len(BAD_LOGS)} logs left out" in err and "header_only.csv" in err
    assert r["per_log_accuracy_counting_lost"] < r["per_log_accuracy"]
    assert logs_main(["crossval", str(folder), "--strict"]) == 2  # stops at the first
    assert logs_main(["build", str(folder), "--out", str(tmp_path / "t.npz")]) == 0
    assert "logs left out" in capsys.readouterr().err


def test_settings_that_fail_every_log_are_refused_once(tmp_path, capsys):
    logs = synthetic_logs(2, seed=0, grounds=2)
    with pytest.raises(LogError, match="k \\(marker bins\\) must be a whole number >= 2"):
        stride_logs(logs, k=1)
    with pytest.raises(LogError, match="align channel 5 is not one of the logs' channels"):
        stride_logs(logs, align_channel=5)
    with pytest.raises(LogError, match="period must be a positive number of seconds"):
        stride_logs(logs, period=-1.0)
    with pytest.raises(LogError, match="build_table: period must be a number"):
        build_table(logs, period="consensus")
    with pytest.raises(SystemExit):
        logs_main(["crossval", str(tmp_path), "--k", "1"])


def test_unlabelled_logs_empty_and_hidden_folders_are_listed(tmp_path):
    folder = ground_folders(tmp_path, synthetic_logs(4, seed=1, grounds=2), bad=False)
    (folder / "g2").mkdir()  # an empty ground folder
    (folder / ".ipynb_checkpoints").mkdir()  # hidden: not a ground
    failures = []
    logs = read_labelled_logs([folder], failures=failures)
    assert len(logs) == 8 and [f.kind for f in failures] == ["empty folder"]
    loose = synthetic_log(0, grounds=2, rng=np.random.default_rng(2))
    loose.label = None
    r = cross_validate([*logs, loose], folds=2)
    assert r["logs"] == 8 and [f["kind"] for f in r["failures"]] == ["unlabelled"]
    out = tmp_path / "build.json"
    assert logs_main(["build", str(folder), "--out", str(tmp_path / "t.npz"), "--json",
                      str(out)]) == 0
    built = json.loads(out.read_text())
    assert built["logs"] == 8 and built["failures"][0]["kind"] == "empty folder"
    assert built["temperature"] > 0 and 0 <= built["shrinkage"] <= 1


def test_a_short_log_classified_alone_takes_the_tables_consensus(tmp_path):
    rng = np.random.default_rng(3)
    table = build_table([synthetic_log(g % 3, grounds=3, strides=4.0, jitter=0.0, rng=rng)
                         for g in range(9)])
    table.period = 1.0
    table.save(tmp_path / "t.npz")
    short = tmp_path / "short.csv"
    write_log(synthetic_log(1, grounds=3, strides=1.3, jitter=0.0, rng=rng), short)
    out = tmp_path / "short.json"
    assert logs_main(["classify", str(short), "--table", str(tmp_path / "t.npz"), "--json",
                      str(out)]) == 0
    assert json.loads(out.read_text())["period_source"] == "consensus"


def test_a_log_without_its_own_period_takes_the_consensus():
    rng = np.random.default_rng(3)
    logs = [synthetic_log(g % 3, grounds=3, strides=4.0, jitter=0.0, rng=rng)
            for g in range(9)]
    short = synthetic_log(1, grounds=3, strides=1.3, jitter=0.0, rng=rng)  # 1.3 periods
    cut = stride_logs([*logs, short])
    assert cut.sources[id(short)] == "consensus" and not cut.failures
    assert abs(cut.consensus - 1.0) < 0.01 and cut.periods[id(short)] == cut.consensus
    with pytest.raises(LogError, match="no periodic structure"):
        stride_logs([*logs, short], strict=True)
    alone = stride_logs([short])  # no other log to take a period from
    assert not alone.logs and "no other log's period to take" in alone.failures[0].reason


def test_mixed_sampling_rates_get_a_reason():
    t = np.concatenate([np.arange(0, 3, 0.05), 3 + np.arange(0, 3, 0.01)])
    log = JointLog(t, np.sin(2 * np.pi * t)[:, None], ("q",), label="g0", source="mixed")
    cut = stride_logs([log])
    assert cut.failures and "sampling" in cut.failures[0].reason


def test_stride_weights_drop_the_first_stride_and_fade_with_the_change():
    w = stride_weights(np.array([np.inf, 0.01, 0.04, 0.02]), 0.02)
    assert np.allclose(w, [0.0, 1.0, 0.25, 1.0])
    assert np.allclose(stride_weights(np.array([np.inf]), 0.02), [1.0])  # a single stride


def test_a_probabilistic_log_label_is_the_product_of_its_strides():
    logs = synthetic_logs(6, seed=1, grounds=4, strides=(4.0, 5.0))
    for matcher in ("learned", "mlp"):
        table = build_table(logs[1:], matcher=matcher)
        res = classify_log(logs[0], table)
        scores = table.scores_many(log_strides(logs[0], table.k).markers)
        w = np.array(res.weights)
        assert res.log_label == table.labels[int(np.argmin((w[:, None] * scores).sum(0)))]
        assert 0.0 <= res.agreement <= 1.0


def test_mlp_is_deterministic_and_calibrated_on_separable_data():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 1, (200, 5)), rng.normal(3, 1, (200, 5))])
    y = np.repeat([0, 1], 200)
    a = Mlp(seed=1).fit(x, y, 2)
    b = Mlp(seed=1).fit(x, y, 2)
    assert np.array_equal(a.log_proba(x), b.log_proba(x))
    p = np.exp(a.log_proba(x))
    assert np.mean(p.argmax(1) == y) > 0.98 and np.allclose(p.sum(1), 1.0)
    logits = np.array([[4.0, 0.0]] * 50 + [[0.0, 4.0]] * 50)  # overconfident: half wrong
    assert best_temperature(logits, np.array([0, 1] * 50)) > 5.0


def test_the_mlp_table_saves_and_loads(tmp_path):
    logs = synthetic_logs(4, seed=2, grounds=3)
    table = build_table(logs, matcher="mlp")
    table.save(tmp_path / "t.npz")
    back = LogTable.load(tmp_path / "t.npz")
    m = log_strides(logs[0]).markers
    assert np.allclose(back.scores_many(m), table.scores_many(m))


def test_baseline_on_the_same_folds():
    """Runs from rest start at the clock's phase 0, so raw windows line up; a net on them
    tells three unlike grounds apart; a window longer than every log leaves none."""
    logs = dev_set(8, seed=4, grounds=("k30000", "ice", "mud"))
    r = cross_validate(logs, folds=4, baseline=4.0, matcher="learned")
    base = r["baseline"]
    assert base["logs"] == r["logs"] == 24 and base["per_log_accuracy"] > 0.6
    assert base["samples"] == 40
    none = cross_validate(logs, folds=4, baseline=60.0)["baseline"]
    assert none["per_log_accuracy"] is None and len(none["too_short"]) == 24


def test_folder_and_label_column_must_agree(tmp_path):
    log = synthetic_log(0, grounds=3, rng=np.random.default_rng(0))
    folder = tmp_path / "logs" / "firm"
    folder.mkdir(parents=True)
    write_log(JointLog(log.t, log.channels, log.names,
                       row_labels=np.full(len(log.t), "k30000")), folder / "a.csv")
    with pytest.raises(LogError, match="its labels say \\['k30000'\\] but it sits in the "
                                       "ground folder 'firm'"):
        read_labelled_logs([tmp_path / "logs"])
    failures = []
    assert read_labelled_logs([tmp_path / "logs"], failures=failures) == []
    assert failures[0].kind == "labels disagree"


def test_a_mixed_walk_prints_its_segments_and_plots(tmp_path, capsys):
    from rhex_gym.bridge.cli import main as gym_main

    walk = tmp_path / "walk.npz"
    assert gym_main(["log-walk", "--track", "table1", "--strides", "60", "--out",
                     str(walk)]) == 0
    capsys.readouterr()
    out = tmp_path / "walk.json"
    assert logs_main(["classify", str(walk), "--table", "table1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    segs = json.loads(out.read_text())["segments"]
    assert len({s["ground"] for s in segs}) >= 2
    assert "grounds in" in printed.splitlines()[0] and "strides" in printed.splitlines()[1]
    pytest.importorskip("matplotlib")
    logs = synthetic_logs(3, seed=5, grounds=3)
    table = tmp_path / "t.npz"
    build_table(logs).save(table)
    one = tmp_path / "one.csv"
    write_log(synthetic_log(1, grounds=3, rng=np.random.default_rng(9)), one)
    png = tmp_path / "one.png"
    assert logs_main(["classify", str(one), "--table", str(table), "--plot", str(png)]) == 0
    assert png.stat().st_size > 10_000


def test_a_missing_column_is_named(tmp_path, capsys):
    log = synthetic_log(0, channels=2, grounds=3, rng=np.random.default_rng(0))
    path = tmp_path / "two.csv"
    write_log(log, path)
    assert logs_main(["classify", str(path), "--table", "grounds"]) == 2
    assert "'phase'" in capsys.readouterr().err
    table = tmp_path / "t.npz"
    build_table(synthetic_logs(3, seed=1, grounds=3, channels=3)).save(table)
    assert logs_main(["classify", str(path), "--table", str(table)]) == 2
    assert "lacks the table's channels ['q2']" in capsys.readouterr().err


def test_development_set_runs_from_rest_on_rough_perturbed_ground():
    logs = dev_set(1, seed=0, grounds=("k30000", "mud"))
    assert [log.label for log in logs] == ["k30000", "mud"]
    for log in logs:
        assert len(log.t) == 100 and abs(log.rate - 10.0) < 1e-9
        assert log.phase is None and log.refs is None
    track = rough_track("sand", 0.1, 0.3, np.random.default_rng(0))
    bearings = [s.bearing for s in track.segments]
    assert len(set(bearings)) == len(bearings)  # no two patches alike
    assert 0.41 * 0.9 * 0.7 <= min(bearings) and max(bearings) <= 0.41 * 1.1 * 1.3
    with pytest.raises(ValueError, match="perturb must be in"):
        rough_track("sand", 1.5, 0.3, np.random.default_rng(0))
    assert len(DEV_GROUNDS) == 14


def test_crossval_command_with_consensus_start_and_baseline(tmp_path, capsys):
    logs = dev_set(4, seed=6, grounds=("k30000", "ice", "mud"))
    folder = ground_folders(tmp_path, logs, bad=False)
    out = tmp_path / "cv.json"
    assert logs_main(["crossval", str(folder), "--folds", "4", "--period", "consensus",
                      "--align-channel", "start", "--baseline", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["period_sources"] == {"consensus": 12} and abs(r["consensus_period"] - 2.4) < 0.05
    printed = capsys.readouterr().out
    assert "baseline (a net on each log's first 4 s" in printed and "(auto, chose " in printed
    assert "logistic" in printed.split("baseline")[1] and "mlp" in printed.split("baseline")[1]
    with pytest.raises(SystemExit):
        logs_main(["crossval", str(folder), "--period", "often"])
    with pytest.raises(SystemExit):
        logs_main(["crossval", str(folder), "--align-channel", "-1"])


def test_auto_alignment_phases_from_the_start_only_when_logs_start_together():
    from wrappers.logs.strides import rayleigh_p, shared_start

    runs = dev_set(3, seed=7, grounds=("k30000", "ice", "mud"))  # each from its clock's zero
    cut = stride_logs(runs, align_channel="auto")
    assert cut.align_channel is None and cut.start_concentration > 0.99
    assert stride_logs(runs, align_channel=0).align_channel == 0  # the first channel's peak
    cut = stride_logs(runs)  # the default, "auto": one clock, so one period for all
    assert cut.align_channel is None and set(cut.sources.values()) == {"consensus"}
    assert abs(cut.consensus - 2.4) < 0.05
    cut = stride_logs(synthetic_logs(8, seed=3, grounds=3), align_channel="auto")
    assert cut.align_channel == 0 and cut.start_concentration < 0.5
    rng = np.random.default_rng(0)
    assert rayleigh_p(rng.uniform(size=500)) > 1e-3
    assert rayleigh_p(0.1 + 0.02 * rng.standard_normal(20)) < 1e-6
    assert shared_start([0.3])[0] is False  # one log proves nothing
    assert build_table(runs, align_channel="auto").align_channel is None


def test_ledoit_wolf_matches_its_definition():
    """Ledoit and Wolf (2004), Lemma 3.2: d^2 = ||S - m I||^2, b^2 = min(d^2, n^-2 sum_k
    ||x_k x_k' - S||^2) (norms over dimension), intensity b^2 / d^2."""
    from wrappers.core.matchers import ledoit_wolf

    rng = np.random.default_rng(0)
    x = rng.standard_normal((40, 6)) @ np.diag([3.0, 1.0, 1.0, 0.5, 0.2, 0.1])
    x = x - x.mean(axis=0)
    n, d = x.shape
    s = x.T @ x / n
    m = np.trace(s) / d
    d2 = np.sum((s - m * np.eye(d)) ** 2) / d
    b2 = sum(np.sum((np.outer(r, r) - s) ** 2) / d for r in x) / n ** 2
    assert ledoit_wolf(x) == pytest.approx(min(b2, d2) / d2, rel=1e-12)


def test_vectorised_harmonic_power_equals_one_fit_per_period():
    from wrappers.logs.strides import harmonic_power, harmonic_power_chunked

    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 5, 120))
    z = np.stack([np.sin(2 * np.pi * t / 1.1), np.cos(4 * np.pi * t / 1.1)], 1)
    z = z + 0.1 * rng.standard_normal(z.shape)
    periods = np.linspace(1.0, 1.2, 7)
    want = []
    for p in periods:
        w = 2 * np.pi * np.arange(1, 5) / p
        a = np.concatenate([np.ones((len(t), 1)), np.cos(np.outer(t - t[0], w)),
                            np.sin(np.outer(t - t[0], w))], axis=1)
        coef = np.linalg.lstsq(a, z, rcond=None)[0]
        want.append(float(np.sum(coef * (a.T @ z))))
    assert np.allclose(harmonic_power(t, z, periods), want, rtol=1e-9)
    assert np.allclose(harmonic_power_chunked(t, z, periods), want, rtol=1e-9)


def test_a_write_into_a_missing_folder_makes_it_and_one_under_a_file_names_the_file(tmp_path,
                                                                                     capsys):
    logs = synthetic_logs(3, seed=8, grounds=2)
    folder = ground_folders(tmp_path, logs, bad=False)
    target = tmp_path / "no" / "such" / "cv.json"
    assert logs_main(["crossval", str(folder), "--folds", "2", "--json", str(target)]) == 0
    assert target.exists()  # as the env's commands: the folders are made at the write
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert logs_main(["crossval", str(folder), "--folds", "2", "--json",
                      str(blocker / "cv.json")]) == 2
    err = capsys.readouterr().err
    assert f"'{blocker / 'cv.json'}' cannot be written" in err and ".partial" not in err
    with pytest.raises(LogError, match="cannot write it"):
        build_table(logs).save(blocker / "t.npz")
