"""A stride's reward and its scalar ``info`` fields, for one robot: the one formula that the
single env and every sub-env of the vector env compute (``STEP_INFO`` in ``env.py`` gives
each field's meaning and unit).

The reward is the env's design, not the paper's: progress, less the motors' energy and the idle
power over the stride, per unit weight (``BipedRHexEnv``'s docstring, "Rewards").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# stride_outcome's values, in order
OUTCOME_FIELDS = ("reward", "reward_forward", "reward_energy", "forward_speed", "sim_time",
                  "energy", "energy_total", "cost_of_transport", "max_sink", "slip_fraction",
                  "belly_fraction")


@dataclass(frozen=True)
class RewardWeights:
    """The env's reward arguments and its substep."""

    forward: float  # forward_reward_weight [1/m]
    energy: float  # energy_cost_weight [-]
    idle_power: float  # [W]
    dt: float  # substep [s]


def stride_outcome(w: RewardWeights, x_start: float, x_end: float, n_done: int, energy: float,
                   min_foot_height: float, slips: int, bellies: int, diverged: bool,
                   weight: float) -> tuple[float, ...]:
    """``OUTCOME_FIELDS`` of one stride: body x at its start and end [m], substeps simulated,
    motor energy [J], the deepest foot in contact [m] (inf: none), substeps with a foot
    sliding and with the belly on penetrable ground, whether the state diverged, and the
    robot's weight M g [N]. A diverged stride (or one with no finite progress) earns nothing.

    reward = forward * dx - energy * (E + P_idle T) / (M g), T = n_done dt.
    """
    dx = x_end - x_start
    duration = n_done * w.dt
    energy_total = energy + w.idle_power * duration
    if diverged or not math.isfinite(dx):
        dx, reward_forward, reward_energy = 0.0, 0.0, 0.0
    else:
        reward_forward = w.forward * dx
        reward_energy = -w.energy * energy_total / weight
    return (reward_forward + reward_energy, reward_forward, reward_energy,
            dx / duration if duration > 0 else 0.0, duration, energy, energy_total,
            energy_total / (weight * dx) if dx > 1e-9 else math.inf,
            max(0.0, -min_foot_height) if math.isfinite(min_foot_height) else 0.0,
            slips / max(1, n_done), bellies / max(1, n_done))
