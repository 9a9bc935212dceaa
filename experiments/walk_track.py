"""Walk one episode over a track with a fixed gait; per segment: strides, speed, CoT, reward.

The logic is ``rhex_gym.bridge.walks`` (also ``rhex-gym walk``).

    python experiments/walk_track.py [--track table1|FILE.toml|uniform:K] [--gait default]
                                     [--seed 0] [--json OUT]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rhex_gym.bridge.cli import add_walk_args  # noqa: E402
from rhex_gym.bridge.walks import print_walk, walk  # noqa: E402
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_walk_args(p)
    a = p.parse_args(argv)
    out = walk(a.track, a.gait, a.seed)
    print_walk(out)
    out["machine"] = machine()
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
