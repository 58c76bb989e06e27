"""run_node (nodes/process.py): exit codes and clean stops."""
import os

import pytest
import rclpy

from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.errors import USAGE_EXIT_CODE
from sdc_guidance.nodes.process import run_node


class _Node:
    """Stands in for a node: records that it was reported and destroyed."""

    publishers = ()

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

    assert run_node(factory, []) == USAGE_EXIT_CODE


def test_a_node_interrupted_while_built_leaves_the_graph(ros_context):
    """A stop signal during construction leaves a half-built node in reference cycles; its
    DDS participant must still be destroyed (a peer sees the node leave), not left alive to
    be killed when the process ends."""
    from rclpy.executors import SingleThreadedExecutor
    from ros_helpers import spin_until

    observer = rclpy.create_node('runner_observer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(observer)
    name = f'half_built_{os.getpid()}'

    def on_graph() -> bool:
        return any(n == name for n, _ in observer.get_node_names_and_namespaces())

    class HalfBuilt(rclpy.node.Node):
        def __init__(self):
            super().__init__(name)
            self.timer = self.create_timer(1.0, self.tick)   # a cycle: node -> timer -> node
            assert spin_until(executor, on_graph, timeout=20.0)
            raise KeyboardInterrupt('SIGINT')

        def tick(self):
            pass

    assert run_node(HalfBuilt, []) == 0
    assert spin_until(executor, lambda: not on_graph(), timeout=2.0), \
        'the half-built node stayed on the graph'
    executor.shutdown()
    observer.destroy_node()
