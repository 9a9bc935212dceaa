"""Offline classification of joint logs (``wrappers.logs``), measured.

    python experiments/studies/offline_logs.py [--out results/offline_logs.json] [--seeds 6]

1. Round trip: the env's walks (Table I and the mixed track) written as CSV, read back and
   classified (``classify_env_log``) against the wrapper's online labels.
2. The steady test of logs against the paper's Eq. 3 detector, on four walks, for several
   ``STEADY_REL`` (how its default was chosen).
3. The env's walks as another robot's logs: the two hip angles only, no reference and no
   phase channel, resampled to 100 and 20 Hz; a table built from labelled logs (one uniform
   Table I ground per log), cross-validated by log.
4. Synthetic logs (``wrappers.logs.synthetic``): 8 grounds; accuracy per log in 5-fold
   cross-validation by log against sensor noise, sample rate and channel count; and the
   estimated period's error.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from rhex_gym.bridge.walk_logs import walk_log  # noqa: E402
from rhex_gym.results_io import write_json_atomic  # noqa: E402
from rhex_gym.world.track import TABLE1_STIFFNESS  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402
from wrappers.gym.observation import DEFAULT_TABLE  # noqa: E402
from wrappers.logs import (  # noqa: E402
    JointLog,
    classify_env_log,
    cross_validate,
    estimate_period,
    log_strides,
    read_log,
    write_log,
)
from wrappers.logs import classify as log_classify  # noqa: E402
from wrappers.logs.synthetic import synthetic_log, synthetic_logs  # noqa: E402


def round_trip() -> list[dict]:
    table = MarkerTable.load(DEFAULT_TABLE)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for track, gait in (("table1", "default"), ("mixed", "slow")):
            log, online = walk_log(track, gait, 0)
            path = Path(tmp) / f"{track}.csv"
            write_log(log, path)
            labs = classify_env_log(read_log(path), table)
            same = sum(a.stride_label == o["stride_label"] and a.steady == o["steady"]
                       and a.held_label == o["held_label"]
                       for a, o in zip(labs, online, strict=True))
            rows.append({"track": track, "gait": gait, "strides": len(online), "same": same})
            print(f"round trip {track}: {same} of {len(online)} strides labelled as online")
    return rows


def hips_only(log: JointLog, rate: float | None, label: str | None = None) -> JointLog:
    """The hip angles, without references or phase, optionally resampled to ``rate`` [Hz]."""
    t, x = log.t, log.channels[:, :2]
    if rate is not None:
        grid = np.arange(t[0], t[-1], 1.0 / rate)
        x = np.stack([np.interp(grid, t, x[:, c]) for c in range(2)], axis=1)
        t = grid
    return JointLog(t, x, log.names[:2], label=label, source=log.source)


def steady_agreement(rels: tuple[float, ...]) -> dict:
    walks = [("table1", "default", 0), ("mixed", "slow", 0), ("random", "default", 3),
             ("random", "fast", 5)]
    agree: dict[str, list[float]] = {f"{r:g}": [] for r in rels}
    default = log_classify.STEADY_REL
    try:
        for track, gait, seed in walks:
            log, online = walk_log(track, gait, seed)
            paper = np.array([o["steady"] for o in online])
            sub = JointLog(log.t, log.channels[:, :2], log.names[:2], log.refs[:, :2],
                           log.phase, source=log.source)
            st = log_strides(sub)
            for r in rels:
                log_classify.STEADY_REL = r
                _, steady, _ = log_classify.steady_flags(sub, st)
                n = min(len(steady), len(paper))
                agree[f"{r:g}"].append(float(np.mean(steady[:n] == paper[:n])))
    finally:
        log_classify.STEADY_REL = default
    for r, v in agree.items():
        print(f"STEADY_REL {r}: agrees with Eq. 3 on {100 * np.mean(v):.1f}% of strides")
    return {"walks": [list(w) for w in walks], "agreement": agree, "default": default}


def env_as_robot(seeds: int, strides: int) -> list[dict]:
    walks = []
    for k in TABLE1_STIFFNESS:
        for seed in range(seeds):
            log, _ = walk_log(f"uniform:{k:g}", "default", seed, max_strides=strides)
            walks.append((log, f"k{k:.0f}"))
    rows = []
    for rate in (100.0, 20.0):
        logs = [hips_only(log, rate, label) for log, label in walks]
        for matcher in ("template", "learned", "auto"):
            r = cross_validate(logs, 5, 0, matcher=matcher)
            rows.append({"rate_hz": rate, "matcher": matcher, "logs": r["logs"],
                         "per_log_accuracy": r["per_log_accuracy"],
                         "per_stride_accuracy": r["per_stride_accuracy"],
                         "steady_strides": r["steady_strides"]})
            print(f"env as a robot, {rate:g} Hz, {matcher}: {100 * r['per_log_accuracy']:.1f}% "
                  f"of {r['logs']} logs, {100 * r['per_stride_accuracy']:.1f}% of "
                  f"{r['steady_strides']} steady strides")
    return rows


def synthetic(per_ground: int) -> list[dict]:
    cases = [{"noise": n, "rate": 20.0, "channels": 3} for n in (0.05, 0.1, 0.2, 0.4)]
    cases += [{"noise": 0.1, "rate": r, "channels": 3} for r in (10.0, 100.0)]
    cases += [{"noise": 0.1, "rate": 20.0, "channels": c} for c in (1, 24)]
    rows = []
    for case in cases:
        logs = synthetic_logs(per_ground, seed=0, strides=(3.0, 3.0), **case)
        for matcher in ("template", "learned", "auto"):
            r = cross_validate(logs, 5, 0, matcher=matcher)
            rows.append({**case, "strides_per_log": 3.0, "matcher": matcher,
                         "logs": r["logs"], "per_log_accuracy": r["per_log_accuracy"],
                         "per_stride_accuracy": r["per_stride_accuracy"]})
            print(f"synthetic {case}, {matcher}: {100 * r['per_log_accuracy']:.1f}% of "
                  f"{r['logs']} logs")
    return rows


def period_accuracy(logs_per_case: int = 200) -> list[dict]:
    """``estimate_period`` on synthetic logs at 20 Hz (noise 0.05, no jitter, so the true
    period is 1 s): the relative error, median and largest, for 3 and 20 strides a log."""
    rng = np.random.default_rng(0)
    rows = []
    for strides in (3.0, 20.0):
        err = [abs(estimate_period(synthetic_log(i % 8, strides=strides, jitter=0.0,
                                                 noise=0.05, rate=20.0, rng=rng)) - 1.0)
               for i in range(logs_per_case)]
        rows.append({"strides": strides, "logs": logs_per_case,
                     "median_relative_error": float(np.median(err)),
                     "max_relative_error": float(np.max(err))})
        print(f"period of {strides:g}-stride logs: {100 * np.median(err):.4f}% from the truth "
              f"in the median, {100 * np.max(err):.4f}% at most")
    return rows


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0].replace("``", ""),
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, default=ROOT / "results" / "offline_logs.json",
                   help="write the results here")
    p.add_argument("--seeds", type=int, default=6, help="env logs per Table I ground")
    p.add_argument("--strides", type=int, default=24, help="strides per env log")
    p.add_argument("--per-ground", type=int, default=10, help="synthetic logs per ground")
    a = p.parse_args(argv)
    for name in ("seeds", "strides", "per_ground"):
        if getattr(a, name) < 2:
            p.error(f"--{name.replace('_', '-')} must be >= 2, got {getattr(a, name)}")
    out = {"command": "python experiments/studies/offline_logs.py", "round_trip": round_trip(),
           "steady_rel": steady_agreement((0.01, 0.02, 0.03, 0.05, 0.1)),
           "period_accuracy": period_accuracy(),
           "env_as_robot": env_as_robot(a.seeds, a.strides),
           "synthetic": synthetic(a.per_ground)}
    write_json_atomic(a.out, out)
    print(f"wrote {a.out}")
    return out


if __name__ == "__main__":
    main()
