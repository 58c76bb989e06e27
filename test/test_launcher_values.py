"""launcher.ros_args: every value arrives through rcl's YAML parsing with its own type."""
import pytest
import rclpy

from sdc_guidance.app.launcher import parameter_value, ros_args

VALUES = {
    'digit_string': '1', 'bool_word': 'true', 'map_like': 'a: b', 'empty': '',
    'quote': "it's", 'double_quote': 'say "hi"', 'path': '/a b/c.npz', 'builtin': 'builtin:x',
    'strings': ["it's", 'a: b', '1', 'odom=1'], 'floats': [1.0, 2.5e-3], 'ints': [1, 2],
    'flag': True, 'count': 3, 'rate': 0.05, 'null_word': 'null', 'hash': 'a #b',
}


@pytest.mark.parametrize('name', sorted(VALUES))
def test_value_round_trips_through_rcl(name):
    """Parsed by rcl itself (a context initialised with the arguments), the parameter
    override has the value and type it was given."""
    context = rclpy.context.Context()
    rclpy.init(args=ros_args({name: VALUES[name]}), context=context)
    try:
        node = rclpy.create_node('launcher_values', context=context,
                                 automatically_declare_parameters_from_overrides=True)
        got = node.get_parameter(name).value
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    want = VALUES[name]
    assert type(got if not isinstance(got, list) else list(got)) is type(want)
    assert (list(got) if isinstance(want, list) else got) == want


def test_plain_values_stay_readable():
    assert parameter_value(True) == 'true'
    assert parameter_value(0.5) == '0.5'
    assert parameter_value(['odom=1', '/clock=2']) == '[odom=1, /clock=2]'
