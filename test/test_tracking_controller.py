"""The tracker's per-sample decisions without ROS (policy/tracking_controller.py)."""
import math

import numpy as np
import pytest

from sdc_guidance.models.geometry import relative_state
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.tracking_controller import TrackingController
from sdc_guidance.policy.tracking_law import Regime, TrackingLaw
from sdc_guidance.trigger.table_rule import TableTrigger, problem_for_table


@pytest.fixture(scope='module')
def law():
    return TrackingLaw(load_default_tracking_table()[0], 'linear')


def test_circles_before_the_first_sighting_then_follows_the_law(law):
    c = TrackingController(law, waiting_turn_rate=0.2)
    assert c.sample(0.0)
    assert c.command(0.0, -60.0, 5.0, 1.2, now=0.0, recompute=True) == 0.2
    assert c.regime is None and math.isnan(c.last_state[0])
    c.observe(3.0, -4.0, seen_at=0.05)
    assert c.sample(0.05)
    u = c.command(0.05, -60.0, 5.0, 1.2, now=0.05, recompute=True)
    r, phi = relative_state(-60.0, 5.0, 1.2, 3.0, -4.0)
    assert u == float(law.command(r, phi)[0])
    assert c.regime == Regime.TABLE and c.last_state == (float(r), float(phi), 0.0)
    assert c.schedule.updates == 2


def test_tau_is_time_since_the_sighting_on_the_callers_clock(loss_tables):
    law = TrackingLaw(loss_tables['observation_loss_0.01_0.1'], 'linear')
    c = TrackingController(law)
    c.observe(0.0, 0.0, seen_at=10.0)
    c.sample(22.5)
    u = c.command(22.5, -40.0, 0.0, -2.0, now=22.5, recompute=True)
    r, phi = relative_state(-40.0, 0.0, -2.0, 0.0, 0.0)
    assert c.last_state[2] == 12.5
    assert u == float(law.command(r, phi, 12.5)[0]) != float(law.command(r, phi, 0.0)[0])
    # a sighting stamped after the sample (clock skew) gives tau = 0, not a negative tau
    c.observe(0.0, 0.0, seen_at=30.0)
    c.command(22.55, -40.0, 0.0, -2.0, now=22.55, recompute=True)
    assert c.last_state[2] == 0.0


def test_self_triggered_holds_between_scheduled_updates(law):
    trigger = TableTrigger(problem_for_table(law.table), law.table, tolerance=100.0,
                           horizon=1.0)
    c = TrackingController(law, trigger, max_update_interval=1.0)
    c.observe(0.0, 0.0, seen_at=0.0)
    # on the standoff circle, heading along it: the rule grants a hold of several samples
    pose = (50.0, 0.0, math.pi / 2)
    held = [c.command(0.05 * k, *pose, now=0.05 * k, recompute=c.sample(0.05 * k))
            for k in range(40)]
    assert 1 < c.schedule.updates < 40
    assert c.schedule.last_interval > 0.05
    assert held[1] == held[0]                   # the first command held at the next sample
    # the command changes only at updates
    assert sum(a != b for a, b in zip(held, held[1:])) <= c.schedule.updates - 1


def test_non_finite_command_keeps_the_held_one_and_the_schedule(law):
    c = TrackingController(law)
    c.observe(0.0, 0.0, seen_at=0.0)
    u = c.command(0.0, -60.0, 5.0, 1.2, now=0.0, recompute=c.sample(0.0))
    with np.errstate(invalid='ignore'):          # the node's input gate never passes NaN
        assert not math.isfinite(c.command(0.05, math.nan, 5.0, 1.2, now=0.05,
                                           recompute=c.sample(0.05)))
    assert c.held == u and c.schedule.updates == 1
