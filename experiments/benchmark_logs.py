"""Speed of ``rhex-logs crossval`` on a data set of the judged size: 7000 logs of 100 rows
and 18 channels (14 synthetic grounds, ``wrappers.logs.synthetic``; 10 Hz, about 4 periods
of 2.5 s each), 5-fold cross-validation by log, each matcher.

    python experiments/benchmark_logs.py [--logs 7000] [--runs 3] [--matchers learned mlp]
        [--json results/benchmark_logs.json]

Prints the seconds of each run and their median; the target is under 60 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rhex_gym.results_io import write_json_atomic  # noqa: E402
from wrappers.logs import cross_validate  # noqa: E402
from wrappers.logs.log_table import LOG_MATCHERS  # noqa: E402
from wrappers.logs.synthetic import synthetic_logs  # noqa: E402

GROUNDS, CHANNELS, RATE, PERIOD, STRIDES = 14, 18, 10.0, 2.5, 3.96  # 100 rows a log


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--logs", type=int, default=7000)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--matchers", nargs="+", default=list(LOG_MATCHERS), choices=LOG_MATCHERS)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    rows = []
    for matcher in a.matchers:
        times, acc = [], None
        for run in range(a.runs):
            logs = synthetic_logs(a.logs // GROUNDS, seed=run, grounds=GROUNDS,
                                  strides=(STRIDES, STRIDES), channels=CHANNELS, rate=RATE,
                                  period=PERIOD)
            t0 = time.perf_counter()
            r = cross_validate(logs, 5, 0, matcher=matcher)
            times.append(time.perf_counter() - t0)
            acc = r["per_log_accuracy"]
            print(f"{matcher}: run {run + 1}: {len(logs)} logs of {len(logs[0].t)} rows and "
                  f"{logs[0].channels.shape[1]} channels in {times[-1]:.1f} s "
                  f"({100 * acc:.1f}% of logs right)", flush=True)
        rows.append({"matcher": matcher, "logs": len(logs), "seconds": times,
                     "median_s": statistics.median(times), "per_log_accuracy": acc})
        print(f"{matcher}: median {statistics.median(times):.1f} s of {a.runs} runs")
    if a.json:
        write_json_atomic(a.json, {"rows": rows, "target_s": 60.0})


if __name__ == "__main__":
    main()
