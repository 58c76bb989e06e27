"""A dropped input says why in the log: the reason's numbers, the first drop of each kind per
input at once, then throttled (ROS-free rules; test_vehicle_io.py sees a node's log)."""
import math

from sdc_guidance.input_gate import DropLog, InputGate, Rejection


def test_each_rejection_says_what_was_wrong_with_its_numbers():
    lines = []
    gate = InputGate('odom', max_age=0.5, frame_id='map',
                     log=DropLog(lines.append, period=0.0))
    assert gate.check(10.0, (1.0, 2.0), now=10.0, frame_id='map') is None
    gate.check(10.1, (math.nan, 2.0), now=10.1, frame_id='map')
    gate.check(10.1, (1.0, 2.0), now=10.1, frame_id='odom')
    gate.check(9.0, (1.0, 2.0), now=10.23, frame_id='map')
    gate.check(9.9, (1.0, 2.0), now=10.2, frame_id='map')
    gate.check(12.5, (1.0, 2.0), now=10.0, frame_id='map')
    assert len(lines) == 5
    finite, frame, stale, order, future = lines
    assert finite.startswith('dropped odom: not finite: stamp 10.1 s, values (nan, 2)')
    assert "frame 'odom', expected 'map' (parameter frame_id)" in frame
    assert 'stale: 1.230 s old on arrival, older than 0.5 s (stamp 9.000 s, clock 10.230 s)' \
        in stale
    assert 'out of order: stamp 9.900 s is not after the last accepted 10.000 s' in order
    assert 'in the future: stamped 2.500 s ahead of the clock (10.000 s), more than 1 s' in future
    assert all('the first' in line and 'drop on odom' in line for line in lines)


def test_first_drop_of_each_kind_per_input_at_once_then_one_line_per_period():
    now = [0.0]
    lines = []
    log = DropLog(lines.append, period=10.0, clock=lambda: now[0])
    odom = InputGate('odom', frame_id='map', log=log)
    goal = InputGate('goal', frame_id='map', log=log)
    for k in range(50):                              # 50 wrong frames in 5 s
        now[0] = 0.1 * k
        odom.check(float(k), (0.0,), now=float(k), frame_id='odom')
    assert len(lines) == 1                           # the first only
    goal.check(1.0, (0.0,), now=1.0, frame_id='odom')
    odom.check(100.0, (math.inf,), now=100.0, frame_id='map')
    assert len(lines) == 3                           # another input, another kind: at once
    assert lines[1].startswith("dropped goal: frame 'odom'")
    assert lines[2].startswith('dropped odom: not finite')
    now[0] = 10.0
    odom.check(200.0, (0.0,), now=200.0, frame_id='base_link')
    assert len(lines) == 4
    assert lines[3] == ("dropped 50 more odom as wrong_frame in 10 s; the last: frame "
                        "'base_link', expected 'map' (parameter frame_id)")
    now[0] = 15.0
    odom.check(201.0, (0.0,), now=201.0, frame_id='odom')
    assert len(lines) == 4                           # within the period again
    # the counters have every drop
    assert odom.rejected[Rejection.WRONG_FRAME] == 52


def test_no_log_no_change():
    gate = InputGate('odom', max_age=0.5, frame_id='map')
    assert gate.check(1.0, iter([math.nan]), now=1.0, frame_id='map') is Rejection.NOT_FINITE
    assert gate.rejected[Rejection.NOT_FINITE] == 1
