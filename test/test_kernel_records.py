"""The compiled Monte Carlo kernels take named records, so a swapped parameter is caught.

Every record of the kernels (:mod:`sdc_guidance.sim.kernel_records`) takes its fields by
keyword only, so no value lands in a field by its position; the kernels take one record per
kind of thing, so records passed in the wrong order do not compile.  That the kernels give the
NumPy path's numbers is test_tracking_kernel.py's and test_wind_kernel.py's.
"""
import copy
import pickle

import numpy as np
import pytest

from sdc_guidance.sim import backend as mc_backend

pytest.importorskip('numba')
if mc_backend.numba_problem() is not None:      # an older numba: the NumPy path runs
    pytest.skip(mc_backend.numba_problem(), allow_module_level=True)

from numba import typeof                                       # noqa: E402
from numba.core.errors import TypingError                      # noqa: E402

from sdc_guidance.policy.defaults import load_default_tracking_table  # noqa: E402
from sdc_guidance.policy.tracking_law import TrackingLaw       # noqa: E402
from sdc_guidance.policy.wind_law import TableWindLaw, load_default_wind_table  # noqa: E402
from sdc_guidance.sim import kernel_table, tracking_kernel, wind_kernel  # noqa: E402
from sdc_guidance.sim.observation import ExponentialObservation  # noqa: E402
from sdc_guidance.sim.targets import BrownianTarget             # noqa: E402


def _records(module):
    """The NamedTuple classes a kernel module defines: the records its kernels take."""
    return [value for value in vars(module).values()
            if isinstance(value, type) and issubclass(value, tuple)
            and hasattr(value, '_fields') and value.__module__ == module.__name__]


RECORDS = {cls.__module__.rpartition('.')[2] + '.' + cls.__name__: cls
           for module in (tracking_kernel, wind_kernel, kernel_table)
           for cls in _records(module)}


def test_every_kernel_module_has_its_records():
    assert set(RECORDS) == {
        'tracking_kernel.Horizon', 'tracking_kernel.Vehicle', 'tracking_kernel.Law',
        'tracking_kernel.Target', 'tracking_kernel.Observation', 'tracking_kernel.Runs',
        'wind_kernel.Step', 'wind_kernel.Law', 'wind_kernel.Flying', 'wind_kernel.Outcome',
        'kernel_table.TableAxis'}


@pytest.mark.parametrize('name', sorted(RECORDS))
def test_a_record_takes_its_fields_by_keyword_only(name):
    record = RECORDS[name]
    values = [object()] * len(record._fields)
    with pytest.raises(TypeError, match='by keyword only'):
        record(*values)
    with pytest.raises(TypeError, match='by keyword only'):
        record(values[0], **dict(zip(record._fields[1:], values[1:])))
    with pytest.raises(TypeError, match='missing'):
        record()


def test_scalar_fields_take_their_declared_type():
    """An int or a NumPy scalar becomes the field's type: one numba signature whatever the
    caller passes (an int time step would compile integer arithmetic)."""
    Vehicle, Horizon = tracking_kernel.Vehicle, tracking_kernel.Horizon
    vehicle = Vehicle(speed=10, max_turn_rate=np.float32(0.5))
    assert type(vehicle.speed) is float and vehicle.speed == 10.0
    assert type(vehicle.max_turn_rate) is float and vehicle.max_turn_rate == 0.5
    assert typeof(vehicle) == typeof(Vehicle(speed=10.0, max_turn_rate=0.5))
    horizon = Horizon(steps=np.int64(4000), dt=0.05, record_every=1, block=12)
    assert type(horizon.steps) is int and type(horizon.dt) is float
    step = {f: 0.0 for f in wind_kernel.Step._fields}
    step.update(steps=10, noise_block=64, time_step=1, w2=np.bool_(True), bridge=0)
    step = wind_kernel.Step(**step)
    assert type(step.time_step) is float and step.w2 is True and step.bridge is False


def test_a_record_pickles_and_copies():
    law = tracking_kernel._law(TrackingLaw(load_default_tracking_table()[0]))
    for again in (pickle.loads(pickle.dumps(law)), copy.deepcopy(law), law._replace()):
        assert type(again) is tracking_kernel.Law
        assert again.axes == law.axes and type(again.axes[0]) is kernel_table.TableAxis
        np.testing.assert_array_equal(again.field, law.field)


def _tracking_records(n=3, steps=20, dt=0.05):
    rng = np.random.default_rng(0)
    law = tracking_kernel._law(TrackingLaw(load_default_tracking_table()[0], 'nearest'))
    state = np.zeros((8, n))
    state[0] = 30.0
    runs = tracking_kernel.Runs(state=state, seen=np.ones(n, dtype=bool),
                                records=np.empty((8, steps + 1, n)),
                                seen_record=np.empty((steps + 1, n), dtype=bool))
    return dict(rng=rng, horizon=tracking_kernel.Horizon(steps=steps, dt=dt, record_every=1,
                                                         block=8),
                vehicle=tracking_kernel.Vehicle(speed=10.0, max_turn_rate=1.0), law=law,
                target=tracking_kernel._target(BrownianTarget(5.0), rng, steps, dt),
                observation=tracking_kernel._observation(ExponentialObservation(0.1, 0.3),
                                                         rng, steps, dt),
                runs=runs)


def test_tracking_records_in_the_wrong_order_do_not_compile():
    """The generic kernel (nearest lookups) with its records, then with two swapped: numba
    types a record's fields by name, and a Vehicle has no ``steps``.  (One swap only: every
    failed compile of the tracking kernel inlines it all again, ~10 s.)"""
    records = _tracking_records()
    tracking_kernel.run_any_layout(**records)
    assert np.isfinite(records['runs'].records).all()
    records = _tracking_records()
    records['horizon'], records['vehicle'] = records['vehicle'], records['horizon']
    with pytest.raises(TypingError, match="attribute 'steps' of type Vehicle"):
        tracking_kernel.run_any_layout(**records)


def test_wind_records_in_the_wrong_order_do_not_compile():
    law = wind_kernel._law(TableWindLaw(load_default_wind_table('wind_w1')[0]))
    n, steps = 4, 10
    step = {f: 0.01 for f in wind_kernel.Step._fields}
    step.update(steps=steps, noise_block=4, reach=0.0, w2=False, bridge=False)
    step = wind_kernel.Step(**step)
    flying = wind_kernel.Flying(state=np.ones((9, n)), abeam=np.zeros(n, dtype=bool),
                                ids=np.arange(n))
    outcome = wind_kernel.Outcome(hitting_time=np.full(n, np.inf),
                                  first_pass=np.zeros(n, dtype=bool),
                                  rec_x=np.empty((steps + 1, 0)), rec_y=np.empty((steps + 1, 0)))
    rng = np.random.default_rng(0)
    # far from the disc (reach 0): every run flies every step
    assert wind_kernel.wind_horizon(rng, n, step, law, flying, outcome) == (n, n * steps)
    with pytest.raises(TypingError, match="attribute 'steps' of type Law"):
        wind_kernel.wind_horizon(rng, n, law, step, flying, outcome)
