"""Every library gait reaches a steady period-1 gait on every Table I ground and near-rigid
ground, with one touchdown per leg per stride (``rhex_gym.gait_admission``); the admission
test itself refuses the clocks it should."""

import pytest

from rhex_gym.gait_admission import admission
from rhex_gym.world.gait import Gait
from rhex_gym.world.gaits import GAIT_LIBRARY, V1_GAITS
from rhex_gym.world.params import RobotParams


@pytest.mark.parametrize("name", list(GAIT_LIBRARY))
def test_library_clock_is_one_the_motors_can_follow(name):
    gait = GAIT_LIBRARY[name]
    assert max(gait.stance_rate, gait.recirculation_rate) < RobotParams().no_load_speed, name


@pytest.mark.parametrize("name", list(GAIT_LIBRARY))
def test_library_gait_is_admitted(name):
    assert admission(GAIT_LIBRARY[name]) == "ok", name


def test_admission_refuses_the_search_bests_that_bounce_on_firm_ground():
    # the grid's best clocks on sand and on ice without the admission test
    # (results/gait_search_v1.json): their feet bounce or never settle on firm ground
    sand = admission(Gait(0.50, 0.50, 0.90, -0.10))
    assert sand.startswith(("not steady on 30000 N/m", "touchdowns (2, 2) on 30000 N/m")), sand
    ice = admission(Gait(0.40, 0.55, 0.75, 0.20))
    assert ice.startswith("not steady on 10000 N/m: d = 0.0111"), ice


def test_version_1_library_is_the_first_nine_gaits_in_order():
    assert list(GAIT_LIBRARY)[:len(V1_GAITS)] == list(V1_GAITS)
    assert len(GAIT_LIBRARY) == 12
