"""Where a clock's motor energy goes: positive and negative mechanical work of the hips, and the
windings' Joule loss, per stride in steady state.

    python experiments/studies/energy_breakdown.py [--cells k30000:0.45 k30000:0.65 sand:0.65 ...]
        [--duty 0.65] [--sweep 1.5] [--json results/energy_breakdown.json]

Each cell (ground:t_c) walks the clock (t_c, duty, sweep, 0) on 300 m of that ground: 10
strides to settle, then 8 measured. From each stride's trace at 1 kHz (hip torque tau, hip
speed w): positive work sum max(tau w, 0) T, negative (braking) work sum min(tau w, 0) T, the
windings' loss sum tau^2 R / k_t^2 T (``motor.electrical_power``), and the electrical energy
spent while braking (tau w < 0 but the power drawn > 0); beside the env's own energy count
(``info["energy"]``, max(P, 0) at every substep), the slip share, and the motor cost of
transport energy / (M g dx). Each cell is also run at half the substep, to tell physics from
a numerical artefact.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import gymnasium as gym  # noqa: E402

import rhex_gym  # noqa: E402,F401
from rhex_gym.results_io import machine, write_json_atomic  # noqa: E402
from rhex_gym.world.gait import Gait  # noqa: E402
from rhex_gym.world.gaits import continuous_from_gait  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from rhex_gym.world.params import GRAVITY, RobotParams, SimParams  # noqa: E402

SETTLE, MEASURED = 10, 8  # strides
CELLS = ("k30000:0.45", "k30000:0.55", "k30000:0.65", "k30000:0.9", "sand:0.65")


def breakdown(ground: str, period: float, duty: float, sweep: float,
              dt: float = 0.0005) -> dict:
    robot = RobotParams()
    env = gym.make("rhex_gym:BipedRHex-v2", track=[{"length": 300.0, **GROUNDS[ground]}],
                   action_mode="continuous", stall_time=0.0, sim=SimParams(dt=dt)).unwrapped
    env.reset(seed=0)
    action = continuous_from_gait(Gait(period, duty, sweep, 0.0))
    sums = dict.fromkeys(("energy", "positive_work", "negative_work", "winding_loss",
                          "spent_braking", "dx", "time", "slip_fraction"), 0.0)
    for k in range(SETTLE + MEASURED):
        *_, info = env.step(action)
        if k < SETTLE:
            continue
        st = info["stride"]
        tau, w, dt_s = st["torque"], st["hip_speed"], float(st["t"][1] - st["t"][0])
        mech = tau * w
        loss = tau * tau * robot.winding_loss_coefficient
        sums["energy"] += info["energy"]
        sums["positive_work"] += float(mech.clip(0.0).sum()) * dt_s
        sums["negative_work"] += float(mech.clip(None, 0.0).sum()) * dt_s
        sums["winding_loss"] += float(loss.sum()) * dt_s
        sums["spent_braking"] += float(((mech + loss) * ((mech < 0) & (mech + loss > 0)))
                                       .sum()) * dt_s
        sums["dx"] += info["forward_speed"] * info["sim_time"]
        sums["time"] += info["sim_time"]
        sums["slip_fraction"] += info["slip_fraction"]
    out = {k: v / MEASURED for k, v in sums.items()}  # per stride
    out["cost_of_transport_motor"] = sums["energy"] / (robot.total_mass * GRAVITY * sums["dx"])
    out["speed"] = sums["dx"] / sums["time"]
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--cells", nargs="+", default=list(CELLS), help="GROUND:PERIOD cells")
    p.add_argument("--duty", type=float, default=0.65, help="duty factor")
    p.add_argument("--sweep", type=float, default=1.5, help="stance sweep phi_s [rad]")
    p.add_argument("--json", type=Path, default=None, help="write the cells here (JSON)")
    a = p.parse_args(argv)
    rows = []
    for spec in a.cells:
        ground, _, period = spec.partition(":")
        if ground not in GROUNDS or not period:
            p.error(f"--cells: {spec!r} is not GROUND:PERIOD with GROUND one of {list(GROUNDS)}")
        row = {"ground": ground, "period": float(period), "duty": a.duty, "sweep": a.sweep,
               **breakdown(ground, float(period), a.duty, a.sweep)}
        row["cost_of_transport_motor_half_dt"] = breakdown(
            ground, float(period), a.duty, a.sweep, dt=0.00025)["cost_of_transport_motor"]
        rows.append(row)
        print(f"{ground} t_c {float(period):.2f} s: energy {row['energy']:.1f} J per stride = "
              f"winding loss {row['winding_loss']:.1f} + work {row['positive_work']:.1f} "
              f"(braking {row['negative_work']:.1f}, {row['spent_braking']:.1f} J drawn "
              f"while braking); slip {100 * row['slip_fraction']:.0f}%; motor CoT "
              f"{row['cost_of_transport_motor']:.2f} (half dt: "
              f"{row['cost_of_transport_motor_half_dt']:.2f})", flush=True)
    out = {"rows": rows, "settle": SETTLE, "measured": MEASURED, "machine": machine()}
    if a.json:
        write_json_atomic(a.json, out)
    return out


if __name__ == "__main__":
    main()
