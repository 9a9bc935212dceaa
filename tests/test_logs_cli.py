"""The logs CLI as a new user meets it (issue 33's items for ``rhex-logs``): a cell that is
not a number, the defaults in every subcommand's help, and a --table that is not a table."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from wrappers.logs import JointLog, LogError, read_log, write_log
from wrappers.logs.cli import main as logs_main
from wrappers.logs.synthetic import synthetic_log


def _two_channel_csv(path, bad_row: int = 5, value: str = "oops") -> None:
    log = synthetic_log(1, channels=2, rate=20.0, strides=3.0, rng=np.random.default_rng(0))
    write_log(JointLog(log.t, log.channels, ("hip", "knee")), path)
    lines = path.read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    cells = lines[header + 1 + bad_row].split(",")
    cells[2] = value
    lines[header + 1 + bad_row] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def test_a_cell_that_is_not_a_number_is_one_clear_error(tmp_path, capsys):
    """Without --channels: one error naming the file, line, row, column and value, and no
    warning before it that leaves the column out (and so blames the channels)."""
    path = tmp_path / "g0" / "run.csv"
    path.parent.mkdir()
    _two_channel_csv(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(LogError) as e:
            read_log(path)
    msg = str(e.value)
    assert str(path) in msg and "'knee'" in msg and "'oops'" in msg and "not a number" in msg
    assert "row 5" in msg and "line" in msg
    assert logs_main(["build", str(tmp_path), "--out", str(tmp_path / "t.npz")]) == 2
    err = capsys.readouterr().err
    assert "'oops'" in err and "not a number" in err and "channels" not in err.lower()


def test_a_column_of_text_is_still_left_out_with_a_warning(tmp_path):
    path = tmp_path / "run.csv"
    log = synthetic_log(1, channels=1, rate=20.0, strides=3.0, rng=np.random.default_rng(0))
    path.write_text("t,q,status\n" + "".join(f"{float(t)!r},{float(v)!r},ok\n" for t, v in
                                            zip(log.t, log.channels[:, 0], strict=True)))
    with pytest.warns(UserWarning, match=r"columns \['status'\] are not numbers"):
        assert read_log(path).names == ("q",)


@pytest.mark.parametrize("cmd", ["build", "classify", "crossval"])
def test_every_subcommand_help_shows_its_defaults(cmd, capsys):
    with pytest.raises(SystemExit):
        logs_main([cmd, "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "(default: s)" in out and "(default: cycles)" in out  # --time-unit, --phase-unit
    if cmd != "classify":
        assert "(default: 32)" in out  # --k
    if cmd == "crossval":
        assert "(default: 5)" in out and "(default: 4.0)" in out


def test_a_table_that_is_not_a_table_says_so(tmp_path, capsys):
    log = tmp_path / "run.csv"
    _two_channel_csv(log, value="0.5")
    for name, data in (("notes.txt", b"just some text\n"), ("fake.npz", b"PK\x03\x04junk"),
                       ("run_copy.csv", log.read_bytes())):
        bad = tmp_path / name
        bad.write_bytes(data)
        assert logs_main(["classify", str(log), "--table", str(bad)]) == 2
        err = capsys.readouterr().err
        assert str(bad) in err and "not a table" in err and "pickled" not in err


def test_torch_is_imported_only_to_train():
    """``wrappers`` and the logs CLI import without torch; the learned matchers import it
    when they train."""
    import subprocess
    import sys

    code = ("import sys, wrappers, wrappers.logs, wrappers.logs.cli, wrappers.logs.baseline; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_auto_without_torch_falls_back_to_lda(monkeypatch):
    from wrappers.logs import build_table, log_table
    from wrappers.logs.synthetic import synthetic_logs

    monkeypatch.setattr(log_table, "torch_available", lambda: False)
    with pytest.warns(UserWarning, match="without torch"):
        t = build_table(synthetic_logs(4, seed=0, grounds=3), align_channel=0)
    assert t.fit_info()["chosen"] == "learned"


def test_outputs_are_checked_before_the_work_and_a_negative_seed_is_refused(tmp_path, capsys):
    log = synthetic_log(1, channels=2, rate=20.0, strides=3.0, rng=np.random.default_rng(0))
    path = tmp_path / "g0" / "run.csv"
    path.parent.mkdir()
    write_log(JointLog(log.t, log.channels, ("hip", "knee")), path)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert logs_main(["build", str(tmp_path / "g0"), "--out", str(blocker / "t.npz")]) == 2
    err = capsys.readouterr().err
    assert f"--out '{blocker / 't.npz'}' cannot be written" in err and ".partial" not in err
    assert logs_main(["classify", str(path), "--table", "grounds", "--json",
                      str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        logs_main(["crossval", str(tmp_path), "--seed", "-1"])
    assert "must be a whole number >= 0, got -1" in capsys.readouterr().err
