"""ROS-free rules of a new run (time going back) and the input QoS choice."""
import math

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from sdc_guidance.input_gate import BACKWARD_JUMP, InputGate, Rejection
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.qos import INPUT_DEPTH, NEWEST_DEPTH, input_qos
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.tracking_controller import TrackingController
from sdc_guidance.policy.tracking_law import TrackingLaw


def test_a_clock_behind_the_last_sample_is_a_new_run_a_late_sample_is_not():
    gate = InputGate('odom', max_age=0.5)
    assert gate.check(100.0, (0.0,), now=100.0) is None
    # late samples are dropped, whatever their lag; the clock has not gone back
    assert gate.check(100.0 - 0.1, (0.0,), now=100.0) == Rejection.OUT_OF_ORDER
    assert gate.check(50.0, (0.0,), now=100.0) == Rejection.STALE
    assert not gate.ahead_of(100.0) and not gate.ahead_of(100.0 - BACKWARD_JUMP)
    # the clock went back (a simulator restarted from t = 0)
    assert gate.ahead_of(0.0)
    gate.reset()
    assert gate.last_stamp is None and not gate.ahead_of(0.0)
    assert gate.check(0.0, (0.0,), now=0.0) is None
    assert gate.accepted == 2 and gate.rejected[Rejection.OUT_OF_ORDER] == 1


def test_a_reset_controller_commands_as_a_new_one():
    table, _ = load_default_tracking_table()
    law = TrackingLaw(table, 'linear')
    used, fresh = TrackingController(law, waiting_turn_rate=0.2), \
        TrackingController(law, waiting_turn_rate=0.2)
    used.observe(3.0, 4.0, 50.0)
    used.sample(50.0)
    used.command(50.0, -40.0, 0.0, 0.3, 50.0, True)
    used.reset()
    for c in (used, fresh):
        assert c.sample(0.0)
    assert used.command(0.0, -40.0, 0.0, 0.3, 0.0, True) == \
        fresh.command(0.0, -40.0, 0.0, 0.3, 0.0, True) == 0.2     # no sighting yet
    assert used.target is None and math.isnan(used.seen_at)


@pytest.mark.parametrize('choice, transient_local, reliable', [
    ('auto', False, False), ('auto', True, True), ('best_effort', False, False),
    ('reliable', False, True), ('reliable', True, True)])
def test_input_qos_choice(choice, transient_local, reliable):
    qos = input_qos(choice, transient_local)
    assert (qos.reliability == ReliabilityPolicy.RELIABLE) == reliable
    assert (qos.durability == DurabilityPolicy.TRANSIENT_LOCAL) == transient_local
    assert input_qos(choice, transient_local, newest=True).depth == NEWEST_DEPTH < INPUT_DEPTH


def test_best_effort_cannot_be_transient_local():
    with pytest.raises(ParameterError, match="parameter 'qos'"):
        input_qos('best_effort', transient_local=True)
