"""The experiment scripts' own logic, on tiny budgets."""

from experiments.gait_sweep import steady_on_ground


def test_gait_sweep_reports_a_stalled_approach_instead_of_looping():
    # 5 strides cannot cover the 3 m approach with any gait: truncation ends it
    cell = steady_on_ground("default", "k30000", 0.0005, 6, 0, max_steps=5)
    assert cell["status"] == "stalled"


def test_gait_sweep_cell_of_a_library_gait():
    cell = steady_on_ground("run", "sand", 0.0005, 6, 0)
    assert cell["status"] == "bogged" and cell["max_sink"] > 0.05
    cell = steady_on_ground("allround", "k30000", 0.0005, 6, 0)
    assert cell["status"] == "ok" and 0.3 < cell["speed"] < 0.6
