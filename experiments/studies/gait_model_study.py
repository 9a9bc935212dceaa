"""Can a table over many clocks be interpolated to any clock? The measurement behind
``rhex_gym.bridge.clock_entries`` (issue 16, markers for any gait).

    python experiments/studies/gait_model_study.py [--train 256] [--test 64]
        [--tables runs/gait_box] [--json results/gait_model_study.json]

1. Sensitivity: the Eq. 9 shift of the default gait's steady marker on 8000 N/m when one
   clock field moves by a small step, against the Eq. 9 distance between 8000 and
   10000 N/m (the closest pair of Table I grounds) under the same gait.
2. Interpolation: tables of ``--train`` and ``--test`` clocks spread over the continuous box
   (``marker_tables.box_gaits``, seeds 0 and 1: disjoint clocks) on every ground of
   ``rhex_gym/world/grounds.py``; each interpolator of ``gait_marker_model`` fitted on the
   first, and the steady markers of the second matched against the interpolated markers at their
   clock.

The tables are built once into ``--tables`` (about 5 min on 2 cores) and reused.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from experiments.studies.gait_marker_model import INTERPOLATORS, GaitMarkerModel, held_out_accuracy  # noqa: E402
from rhex_gym.bridge.marker_tables import box_gaits, build_entry, build_table  # noqa: E402
from rhex_gym.results_io import (  # noqa: E402
    machine,
    repo_relative,
    write_json_atomic,  # noqa: E402
)
from rhex_gym.world.gaits import GAIT_LIBRARY  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from wrappers.core.table import MarkerTable  # noqa: E402

STEPS = {"period": (0.005, 0.02, 0.06), "duty": (0.005, 0.02), "sweep": (0.02, 0.1),
         "offset": (0.02, 0.1)}  # [s], [-], [rad], [rad]


def eq9(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b, axis=1).sum())


def sensitivity() -> dict:
    base = GAIT_LIBRARY["default"]
    soft, stiff = ({"stiffness": k} for k in (8000.0, 10000.0))
    ref = build_entry(base, soft)[0]
    out = {"gait": dataclasses.asdict(base),
           "k8000_to_k10000": eq9(ref, build_entry(base, stiff)[0]),
           "marker_size": float(np.linalg.norm(ref, axis=1).sum()), "shifts": []}
    for field, steps in STEPS.items():
        for h in steps:
            moved = dataclasses.replace(base, **{field: getattr(base, field) + h})
            shift = eq9(build_entry(moved, soft)[0], ref)
            out["shifts"].append({"field": field, "step": h, "shift": shift})
            print(f"{field} + {h}: marker shift {shift:.1f} (8000 -> 10000 N/m: "
                  f"{out['k8000_to_k10000']:.1f})", flush=True)
    return out


def box_table(path: Path, n: int, seed: int) -> MarkerTable:
    if path.exists():
        return MarkerTable.load(path)
    print(f"building {path}: {n} clocks x {len(GROUNDS)} grounds", flush=True)
    table = build_table([], dict(GROUNDS), box=box_gaits(n, seed))
    table.save(path)
    return table


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--train", type=int, default=256, help="clocks of the fitted table")
    p.add_argument("--test", type=int, default=64, help="held-out clocks")
    p.add_argument("--tables", type=Path, default=Path("runs/gait_box"),
                   help="where the box tables are built once and reused")
    p.add_argument("--json", type=Path, default=Path("results/gait_model_study.json"))
    a = p.parse_args(argv)
    if a.train < 8 or a.test < 1:
        p.error(f"--train must be >= 8 and --test >= 1, got {a.train}, {a.test}")
    out = {"machine": machine(), "sensitivity": sensitivity()}
    train = box_table(a.tables / f"train{a.train}_seed0.npz", a.train, 0)
    test = box_table(a.tables / f"test{a.test}_seed1.npz", a.test, 1)
    out["tables"] = {"train": {"clocks": a.train, "seed": 0, "entries": len(train),
                               "path": repo_relative(a.tables / f"train{a.train}_seed0.npz")},
                     "test": {"clocks": a.test, "seed": 1, "entries": len(test)}}
    out["interpolation"] = []
    for name in INTERPOLATORS:
        model = GaitMarkerModel(train, name)
        for matcher in ("eq9", "lda"):
            r = held_out_accuracy(model, test, matcher)
            r.update(interpolator=name, matcher=matcher)
            out["interpolation"].append(r)
            print(f"{name:6s} {matcher}: {100 * r['accuracy']:.1f}% of {r['strides']} held-out "
                  f"steady markers right; median interpolation error "
                  f"{100 * r['median_relative_error']:.0f}% of the marker", flush=True)
    write_json_atomic(a.json, out)
    print(f"wrote {a.json}")
    return out


if __name__ == "__main__":
    main()
