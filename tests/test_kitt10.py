"""``experiments/kitt10.py`` on a few synthetic runs in kitt10's format, in a git repository
made here (CI has no network and never sees the real data)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from experiments import kitt10  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
GROUNDS = ("carpet", "ice", "mud")
PERIOD_ROWS = 26.55  # the CPG's period [rows at 10 Hz]


def run_text(ground: int, rng: np.random.Generator, rows: int) -> str:
    """One run as kitt10 stores it: ``step;`` 18 angles, 6 contacts, from rest."""
    step = np.arange(1, rows + 1)
    t = (step - 1) / PERIOD_ROWS
    ramp = 1 - np.exp(-3 * t)  # the start-up from rest
    lines = []
    gain = 0.3 * (1 + 0.25 * ground)
    lag = 0.4 * ground
    for i, s in enumerate(step):
        joints = [gain * ramp[i] * np.sin(2 * np.pi * t[i] + lag + 0.5 * j) + 0.01 * j
                  for j in range(18)]
        joints = [v + 0.005 * rng.standard_normal() for v in joints]
        contacts = [float(np.sin(2 * np.pi * t[i] + j) > 0) for j in range(6)]
        lines.append(f"{s};" + ";".join(f"{v:g}" for v in joints + contacts) + ";")
    return "\n".join(lines) + "\n"


def make_repo(path: Path, per_ground: int = 6) -> str:
    """A git repository with ``data/<noise>/<prefix><ground>/`` runs, each stored twice
    (3-digit raw dump, 5-digit cleaned copy, same bytes), one 5-digit copy repeated under
    another job number, and a ``tiles`` ground; its commit id."""
    rng = np.random.default_rng(0)
    for noise, prefix in kitt10.NOISES.items():
        for g, ground in enumerate((*GROUNDS, "tiles")):
            folder = path / "data" / noise / f"{prefix}{ground}"
            folder.mkdir(parents=True)
            for job in range(1, per_ground + 1):
                text = run_text(g % 3, rng, int(rng.integers(95, 99)))
                for name in (f"{prefix}{ground}_tripod_job{job:05d}.txt",
                             f"{prefix}{ground}_tripod_job{job:03d}.txt"):
                    (folder / name).write_text(text)
            (folder / f"{prefix}{ground}_tripod_job{99:05d}.txt").write_text(text)  # a copy
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(path)]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "data"], check=True)
    subprocess.run([*git, "commit", "-qm", "runs"], check=True)
    return subprocess.run([*git, "rev-parse", "HEAD"], check=True, capture_output=True,
                          text=True).stdout.strip()


def test_converts_the_judged_layout_and_runs_the_benchmark(tmp_path):
    repo = tmp_path / "repo"
    commit = make_repo(repo)
    out = tmp_path / "csv"
    counts, diverged = kitt10.convert(repo, commit, out)
    assert counts == {noise: {g: 6 for g in GROUNDS} for noise in kitt10.NOISES}
    assert sum(diverged["no_noise"].values()) == 0
    assert sorted(p.name for p in (out / "no_noise").iterdir()) == list(GROUNDS)  # no tiles
    one = (out / "no_noise" / "ice" / "job00001.csv").read_text().splitlines()
    assert one[0] == "t," + ",".join(kitt10.ANGLES)
    assert one[0].startswith("t,TC_R0,") and one[0].endswith(",FTi_L2")
    assert [float(r.split(",")[0]) for r in one[1:4]] == [0.0, 0.1, 0.2]
    assert len(one[1].split(",")) == 19
    both = (out / "contacts" / "no_noise" / "ice" / "job00001.csv").read_text().splitlines()
    assert both[0].endswith(",contact_L2") and len(both[1].split(",")) == 25
    res = tmp_path / "kitt10.json"
    assert kitt10.main(["--skip-convert", "--commit", commit, "--out", str(out), "--folds", "3",
                        "--sets", "clean", "--json", str(res)]) == 0
    r = json.loads(res.read_text())
    assert r["commit"] == commit and "noisy" not in r
    for name in ("clean",):
        s = r[name]
        assert s["logs"] == 18 and s["lost"] == 0 and s["failures"] == []
        assert s["per_log_accuracy"] >= 0.8 and s["per_stride_accuracy_all"] is not None
        assert set(s["confusion"]) == set(GROUNDS) and set(s["per_ground"]) == set(GROUNDS)
        assert s["period_sources"] == {"consensus": 18}  # one clock, found from the data


def test_build_then_classify_one_run_with_the_tables_clock(tmp_path, capsys):
    from wrappers.logs import LogTable
    from wrappers.logs.cli import main as logs_main

    repo = tmp_path / "repo"
    out = tmp_path / "csv"
    kitt10.convert(repo, make_repo(repo), out)
    table = tmp_path / "t.npz"
    assert logs_main(["build", str(out / "no_noise"), "--out", str(table)]) == 0
    t = LogTable.load(table)
    assert t.one_clock and t.align_channel is None and t.n_positions == 3
    res = tmp_path / "one.json"
    assert logs_main(["classify", str(out / "no_noise" / "mud" / "job00002.csv"), "--table",
                      str(table), "--json", str(res)]) == 0
    r = json.loads(res.read_text())
    assert r["log_label"] == "mud" and r["period"] == t.period and len(r["labels"]) == 3


def test_a_run_in_another_format_is_named(tmp_path):
    with pytest.raises(kitt10.ConvertError, match=r"line 2: 3 fields"):
        kitt10.parse_run("1;" + ";".join(["0"] * 24) + ";\n1;2;3;\n", "x.txt")
    with pytest.raises(kitt10.ConvertError, match="no data/"):
        repo = tmp_path / "empty"
        repo.mkdir()
        (repo / "README").write_text("nothing\n")
        git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(repo)]
        subprocess.run([*git, "init", "-q"], check=True)
        subprocess.run([*git, "add", "README"], check=True)
        subprocess.run([*git, "commit", "-qm", "x"], check=True)
        kitt10.runs(repo, "HEAD")
