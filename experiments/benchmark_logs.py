"""Speed of ``rhex-logs crossval`` on a data set of the judged size: 7000 logs of 100 rows
and 18 channels (14 synthetic grounds, ``wrappers.logs.synthetic``; 10 Hz, about 4 periods
of 2.5 s each), 5-fold cross-validation by log, each matcher; and, with ``--cli DIR``, the
wall time of the command itself on a folder of logs (reading included), as a user runs it.

    python experiments/benchmark_logs.py [--logs 7000] [--runs 3] [--matchers auto learned]
        [--cli /work/kitt10_csv/no_noise] [--json results/benchmark_logs.json]

Prints the seconds of each run (wall, and CPU: on a machine whose cores other jobs share,
the wall time grows with their load, the CPU time much less) and their median; the target
is under 60 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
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


def cli_times(folder: Path, runs: int) -> dict:
    """Wall seconds of ``rhex-logs crossval FOLDER --folds 5`` (defaults), ``runs`` times, in a
    fresh process each (one thread, as this machine's workers share its cores)."""
    exe = Path(sys.executable).with_name("rhex-logs")
    cmd = [str(exe), "crossval", str(folder), "--folds", "5"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    times, cpu, last = [], [], ""
    for run in range(runs):
        t0 = time.perf_counter()
        c0 = _children_cpu()
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
        times.append(time.perf_counter() - t0)
        cpu.append(_children_cpu() - c0)
        last = done.stdout.strip().splitlines()[0]
        print(f"cli: run {run + 1}: {times[-1]:.1f} s wall, {cpu[-1]:.1f} s CPU ({last})",
              flush=True)
    # the folder by its name only: a results file holds no path of this machine
    return {"command": "rhex-logs crossval DIR --folds 5", "folder": folder.name,
            "seconds": times,
            "median_s": statistics.median(times), "cpu_seconds": cpu,
            "median_cpu_s": statistics.median(cpu), "printed": last}


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's finished children."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--logs", type=int, default=7000, help="synthetic logs (14 grounds)")
    p.add_argument("--runs", type=int, default=3, help="timed runs of each, for the median")
    p.add_argument("--matchers", nargs="+", default=list(LOG_MATCHERS), choices=LOG_MATCHERS,
                   help="matchers to time on the synthetic logs (--logs 0: none)")
    p.add_argument("--cli", type=Path, default=None, metavar="DIR",
                   help="also time `rhex-logs crossval DIR --folds 5` (e.g. kitt10's clean "
                        "runs, experiments/kitt10.py)")
    p.add_argument("--json", type=Path, default=None,
                   help="write the times here (results/benchmark_logs.json); None: print")
    a = p.parse_args()
    rows = []
    for matcher in a.matchers if a.logs > 0 else []:
        times, cpu, acc = [], [], None
        for run in range(a.runs):
            logs = synthetic_logs(a.logs // GROUNDS, seed=run, grounds=GROUNDS,
                                  strides=(STRIDES, STRIDES), channels=CHANNELS, rate=RATE,
                                  period=PERIOD)
            t0, c0 = time.perf_counter(), time.process_time()
            r = cross_validate(logs, 5, 0, matcher=matcher)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            acc = r["per_log_accuracy"]
            print(f"{matcher}: run {run + 1}: {len(logs)} logs of {len(logs[0].t)} rows and "
                  f"{logs[0].channels.shape[1]} channels in {times[-1]:.1f} s "
                  f"({cpu[-1]:.1f} s CPU) "
                  f"({100 * acc:.1f}% of logs right)", flush=True)
        rows.append({"matcher": matcher, "logs": len(logs), "seconds": times,
                     "median_s": statistics.median(times), "cpu_seconds": cpu,
                     "median_cpu_s": statistics.median(cpu), "per_log_accuracy": acc})
        print(f"{matcher}: median {statistics.median(times):.1f} s of {a.runs} runs")
    cli = cli_times(a.cli, a.runs) if a.cli is not None else None
    if cli:
        print(f"cli: median {cli['median_s']:.1f} s of {a.runs} runs")
    if a.json:
        write_json_atomic(a.json, {"rows": rows, "cli": cli, "target_s": 60.0})


if __name__ == "__main__":
    main()
