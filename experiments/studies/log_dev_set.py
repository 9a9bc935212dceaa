"""The log classifier on short runs from rest (``rhex_gym.bridge.run_logs``): the development set of
the hard case, measured for each matcher and the raw-window baseline, and what each choice
of ``wrappers.logs`` buys there.

    python experiments/studies/log_dev_set.py [--per-ground 200] [--json results/log_dev_set.json]
        [--write DIR]

Two sets of 14 grounds x ``--per-ground`` runs of 10 s at 10 Hz from rest: "clean" (each
ground's parameters as listed, the runs differing by placement, rough patches and sensor
noise) and "perturbed" (every ground parameter also drawn within +-10% per run). 5-fold
cross-validation by log. Rows:

- the defaults (``auto``: one clock found from the data, markers phased from each run's
  start, a matcher per stride from the start, LDA or logistic regression chosen on held-out
  training logs), with the raw-window baselines on the same folds;
- each matcher (learned, logistic, mlp, template) with the other defaults;
- 0.10.0's defaults (``learned``, each log's own period, phased from channel 0's peak), and
  the template so;
- ablations: no matcher per stride position (one for every stride, steadiness-weighted);
  each log's own period, phased from its start; the true period given; every stride
  weighted alike (positions kept); every log's periodic part standardised channel by channel
  before anything; the fixed shrinkage 0.2 of the wrapper's tables (``learned``); and 0.8's
  ``learned`` (shrinkage 0.2, the mean of the steady strides, phased from channel 0).

``--write DIR``: also write the clean set as CSV, one folder per ground, for ``rhex-logs``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from rhex_gym.bridge.run_logs import DEV_GAIT, dev_set  # noqa: E402
from rhex_gym.results_io import write_json_atomic  # noqa: E402
from wrappers.logs import (  # noqa: E402
    JointLog,
    cross_validate,
    log_table,  # noqa: E402
    write_log,
)
from wrappers.logs import classify as log_classify  # noqa: E402
from wrappers.logs.strides import periodic_part  # noqa: E402

SETS = {"clean": 0.0, "perturbed": 0.1}


def standardised(logs: list[JointLog]) -> list[JointLog]:
    """Each log's periodic part (``strides.periodic_part``: the turning legs less their
    clock) at zero mean and unit spread per channel: what per-log standardisation of the
    markers would do."""
    out = []
    for log in logs:
        x = periodic_part(log, DEV_GAIT.period)
        x = x - x.mean(axis=0)
        s = x.std(axis=0)
        out.append(JointLog(log.t, x / np.where(s > 0, s, 1.0), log.names, label=log.label,
                            source=log.source))
    return out


def steady_only(d, threshold, n_positions=0):
    """0.8's weights: the steady strides alike, the rest nothing (all when none is steady)."""
    w = (np.asarray(d) < threshold).astype(float)
    return w if w.sum() > 0 else np.ones(len(d))


def uniform_weights(d, threshold, n_positions=0):
    """The ablation: every stride alike, the first included (a log's mean marker)."""
    return np.ones(len(d))


def run(name: str, logs: list[JointLog], **kwargs) -> dict:
    t0 = time.perf_counter()
    r = cross_validate(logs, 5, 0, **kwargs)
    row = {"row": name, **{k: v for k, v in kwargs.items()},
           "per_log_accuracy": r["per_log_accuracy"],
           "per_stride_accuracy": r["per_stride_accuracy_all"], "strides": r["strides"],
           "steady_strides": r["steady_strides"], "logs": r["logs"], "lost": r["lost"],
           "period_sources": r["period_sources"], "consensus_period_s": r["consensus_period"],
           "align_channel": r["align_channel"], "start_concentration": r["start_concentration"],
           "seconds": time.perf_counter() - t0,
           "shrinkage": [t.get("shrinkage") for t in r["tables"]],
           "temperature": [t.get("temperature") for t in r["tables"]],
           "chosen": r.get("chosen"), "n_positions": r.get("n_positions")}
    if r["baseline"] is not None:
        row["baseline"] = {k: r["baseline"][k] for k in ("window_s", "samples", "logs",
                                                           "per_log_accuracy", "models")}
    base = ", baseline " + ", ".join(
        f"{m} {100 * v['per_log_accuracy']:.1f}%" for m, v in row["baseline"]["models"].items()
    ) if "baseline" in row else ""
    print(f"  {name:28s} logs {100 * row['per_log_accuracy']:5.1f}%  strides "
          f"{100 * row['per_stride_accuracy']:5.1f}% of {row['strides']}{base}  "
          f"({row['seconds']:.0f} s)", flush=True)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--per-ground", type=int, default=200, help="runs per ground and set")
    p.add_argument("--seed", type=int, default=2, help="seed of the runs")
    p.add_argument("--json", type=Path, default=ROOT / "results" / "log_dev_set.json",
                   help="write the results here")
    p.add_argument("--write", type=Path, default=None,
                   help="also write the clean set as CSV here, one folder per ground")
    a = p.parse_args()
    out = {"per_ground": a.per_ground, "seed": a.seed, "sets": {}}
    for set_name, perturb in SETS.items():
        logs = dev_set(a.per_ground, a.seed, perturb)
        print(f"{set_name}: {len(logs)} runs", flush=True)
        rows = [run("defaults (auto)", logs, baseline=4.0)]
        for matcher in ("learned", "logistic", "mlp", "template"):
            rows.append(run(matcher, logs, matcher=matcher))
        rows.append(run("0.10.0 defaults (learned, channel 0)", logs, matcher="learned",
                        align_channel=0))
        rows.append(run("template, channel 0", logs, matcher="template", align_channel=0))
        rows.append(run("auto, no positions", logs, n_positions=0))
        rows.append(run("auto, own periods, from start", logs, align_channel=None))
        rows.append(run("auto, true period", logs, period=DEV_GAIT.period))
        rows.append(run("auto, standardised logs", standardised(logs)))
        default = log_classify.stride_weights
        log_classify.stride_weights = uniform_weights
        try:
            rows.append(run("auto, strides alike", logs))
        finally:
            log_classify.stride_weights = default
        shrinkage = log_table.LOG_SHRINKAGE
        log_table.LOG_SHRINKAGE = 0.2  # the wrapper's own tables' fixed shrinkage
        try:
            rows.append(run("learned, shrinkage 0.2", logs, matcher="learned"))
            log_classify.stride_weights = steady_only
            rows.append(run("0.8's learned", logs, matcher="learned", align_channel=0))
        finally:
            log_table.LOG_SHRINKAGE = shrinkage
            log_classify.stride_weights = default
        out["sets"][set_name] = {"perturb": perturb, "rows": rows}
        if a.write is not None and set_name == "clean":
            for i, log in enumerate(logs):
                folder = a.write / log.label
                folder.mkdir(parents=True, exist_ok=True)
                write_log(log, folder / f"run{i:05d}.csv")
            print(f"wrote {len(logs)} logs under {a.write}")
    write_json_atomic(a.json, out)
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
