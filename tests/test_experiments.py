"""The experiment scripts' own logic, on tiny budgets."""

import gymnasium as gym

from experiments import gait_sweep
from experiments.gait_sweep import steady_on_ground


class CountSteps(gym.Wrapper):
    steps = 0

    def step(self, action):
        CountSteps.steps += 1
        return self.env.step(action)


def test_gait_sweep_stops_a_stalled_approach_at_the_step_limit(monkeypatch):
    # 5 strides cannot cover the 3 m approach with any gait: the approach must stop there
    make = gait_sweep.make_env
    monkeypatch.setattr(gait_sweep, "make_env", lambda *a, **k: CountSteps(make(*a, **k)))
    CountSteps.steps = 0
    cell = steady_on_ground("default", "k30000", 0.0005, 6, 0, max_steps=5)
    assert cell["status"] == "stalled" and CountSteps.steps == 5


def test_gait_sweep_cells_of_library_gaits():
    cell = steady_on_ground("run", "sand", 0.0005, 6, 0)
    assert cell["status"] == "bogged" and cell["max_sink"] > 0.05
    cell = steady_on_ground("allround", "k30000", 0.0005, 6, 0)
    assert cell["status"] == "ok" and 0.3 < cell["speed"] < 0.6
