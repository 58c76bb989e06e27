"""Units are a field of the parameter specs: known units, on numbers, the one the text says."""
from __future__ import annotations

import re

import pytest

from sdc_guidance.nodes.entry import NODES
from sdc_guidance.parameter_spec import UNITS, Spec, ros_type


def _specs(node: str) -> tuple:
    import importlib

    from sdc_guidance.nodes.managed import declared_parameters

    return declared_parameters(importlib.import_module(f'sdc_guidance.nodes.{node}'))


def test_a_unit_outside_the_known_set_is_refused_when_declared():
    assert Spec('speed', 1.0, 'vehicle speed, m/s', unit='m/s').unit == 'm/s'
    assert Spec('seed', 1, 'random seed').unit is None
    for wrong in ('meters', 'm/s ', 'km/h', ''):
        with pytest.raises(ValueError, match="parameter 'speed': unit"):
            Spec('speed', 1.0, 'vehicle speed', unit=wrong)


@pytest.mark.parametrize('node', sorted(NODES))
def test_declared_units_are_known_on_numbers_and_the_ones_the_description_says(node):
    with_unit = [spec for spec in _specs(node) if spec.unit is not None]
    for spec in with_unit:
        assert spec.unit in UNITS
        assert ros_type(spec) in ('double', 'integer', 'double_array', 'integer_array'), \
            spec.name
        # the description states it for `ros2 param describe` ('vehicle speed, m/s'): the
        # two must not drift apart
        assert re.search(r',\s*' + re.escape(spec.unit) + r'(?=$|[\s;,(:])', spec.description), \
            (spec.name, spec.description)


def test_parameter_units_are_the_declared_ones():
    from sdc_guidance.app.node_specs import parameter_units

    units = parameter_units('simulator')
    assert units['speed'] == 'm/s' and units['max_turn_rate'] == 'rad/s'
    assert units['step'] == 's' and units['vehicle_heading'] == 'rad'
    assert units['target_noise'] == 'm/sqrt(s)'
    assert 'target_model' not in units and 'frame_id' not in units and 'seed' not in units
    assert parameter_units('self_trigger')['L_m'] == '1/s^2'
    assert parameter_units('tracker')['trigger_tolerance'] == 'm^2'
    assert all(spec.unit is None for spec in _specs('recorder'))
