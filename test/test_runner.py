"""run_node (nodes/runner.py): exit codes and clean stops."""
import pytest
import rclpy

from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.runner import EXIT_BAD_PARAMETER, run_node


class _Node:
    """Stands in for a node: records that it was reported and destroyed."""

    def __init__(self):
        self.events = []

    def get_name(self):
        return 'stand_in'

    def shutdown_report(self):
        self.events.append('report')
        return 'report'

    def destroy_node(self):
        self.events.append('destroyed')


def test_error_after_a_signal_shut_the_context_down_is_a_clean_stop():
    node = _Node()

    def spin(_):
        rclpy.shutdown()      # what rclpy's SIGINT handler does, mid-spin
        raise RuntimeError('failed to initialize wait set: the given context is not valid')

    assert run_node(lambda: node, [], spin) == 0
    assert node.events == ['report', 'destroyed']


def test_error_while_running_still_propagates():
    node = _Node()

    def spin(_):
        raise RuntimeError('a real bug')

    with pytest.raises(RuntimeError, match='a real bug'):
        run_node(lambda: node, [], spin)
    assert node.events == ['report', 'destroyed'] and not rclpy.ok()


def test_bad_parameter_exits_2():
    def factory():
        raise ParameterError("parameter 'x': bad")

    assert run_node(factory, []) == EXIT_BAD_PARAMETER
