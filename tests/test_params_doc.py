"""Every parameter a user can set has its meaning, unit and default where ``help()`` shows them
(issue 33): the robot, the integration, the sensors, a segment, a gait, the variation ranges."""

from __future__ import annotations

import pydoc
from dataclasses import MISSING, dataclass, fields

import pytest

import rhex_gym.world.variation as variation
from rhex_gym import Gait, RobotParams, Segment, SimParams
from rhex_gym.world.field_docs import document_fields
from rhex_gym.world.sensors import SensorModel


@pytest.mark.parametrize("cls", [RobotParams, SimParams, SensorModel, Segment, Gait])
def test_help_lists_each_field_with_its_unit_and_default(cls):
    text = pydoc.render_doc(cls, renderer=pydoc.plaintext)
    for f in fields(cls):
        default = "required" if f.default is MISSING else repr(f.default)
        unit = cls.field_docs[f.name][0]
        assert f"- {f.name} [{unit}] = {default}: " in text, f.name


def test_the_variation_ranges_are_in_the_modules_help():
    text = pydoc.render_doc(variation, renderer=pydoc.plaintext)
    for name in variation.DEFAULT_VARIATION:
        assert f"- {name} x [" in text and RobotParams.field_docs[name][0] in text


def test_a_field_without_a_doc_is_refused_at_import():
    with pytest.raises(TypeError, match=r"fields without a row \['b'\]"):
        @document_fields({"a": ("m", "a length")})
        @dataclass
        class Two:
            a: float = 1.0
            b: float = 2.0
