"""What did the terrain label say when a label policy bogged down?

    python experiments/label_at_bogdown.py RUN_DIRS... [--tracks 12] [--seed 100000]
                                           [--json OUT]

Runs each ``label`` / ``label-dynamic`` policy on the held-out random tracks of
``evaluate_policies.py`` (seeds S, S+1, ...) and, at every bog-down, records the true ground
under the body, the label the wrapper held (``info["terrain_label"]["label"]``: a Table I
stiffness, sand, mud, ice, or unknown) and the gait the policy chose. A stale label (the ground
left behind, because the classifier needs a few steady strides to switch) shows as "firm" on
sand or mud.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments._common import machine, write_json_atomic  # noqa: E402
from experiments.arms import make_env  # noqa: E402
from experiments.train_sb3 import load_policy  # noqa: E402
from rhex_gym.grounds import ground_name  # noqa: E402
from wrappers.observation import DEFAULT_TABLE  # noqa: E402
from wrappers.table import MarkerTable  # noqa: E402


def label_class(label: int, names: dict[int, str]) -> str:
    if label < 0:
        return "unknown"
    name = names[label]
    return "firm" if name.startswith("k") else name


def bogdowns(run_dir: Path, tracks: int, seed: int) -> list[dict]:
    config = json.loads((run_dir / "config.json").read_text())
    if not config["arm"].startswith("label"):
        raise ValueError(f"{run_dir}: arm {config['arm']!r} has no terrain label")
    act = load_policy(run_dir)
    env = make_env(config["arm"])
    table = MarkerTable.load(DEFAULT_TABLE)
    names = {i: table.terrain_name(i) for i in table.terrain_ids}
    out = []
    for s in range(seed, seed + tracks):
        obs, info = env.reset(seed=s)
        while True:
            a = act(obs)
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        if info.get("bogged"):
            u = env.unwrapped
            out.append({"track_seed": s, "ground": ground_name(u.track.segment_at(info["x"])),
                        "label": label_class(int(info["terrain_label"]["label"]), names),
                        "gait": u.gait_names[a], "x": info["x"]})
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--tracks", type=int, default=12)
    p.add_argument("--seed", type=int, default=100000)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    if a.tracks < 1:
        p.error(f"--tracks must be >= 1, got {a.tracks}")
    events = {str(r): bogdowns(r, a.tracks, a.seed) for r in a.runs}
    counts = Counter((e["ground"], e["label"]) for ev in events.values() for e in ev)
    total = sum(counts.values())
    print(f"{total} bog-downs on {a.tracks} held-out tracks x {len(a.runs)} runs; "
          "(true ground, label held at the bog-down): count")
    for (ground, label), n in counts.most_common():
        print(f"  {ground:<8} {label:<8} {n}")
    out = {"events": events, "counts": {f"{g}/{lab}": n for (g, lab), n in counts.items()},
           "config": {k: str(v) for k, v in vars(a).items()}, "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
