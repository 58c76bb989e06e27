"""The package's angle wraps (sdc_guidance.models.geometry) and their compiled twins."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sdc_guidance.models.geometry import TWO_PI, wrap_to_2pi, wrap_to_pi, wrap_to_pi_inclusive

PI = math.pi
# the boundaries, either side of them by one ulp, several turns away, negative angles
BOUNDARY = np.array([0.0, -0.0, PI, -PI, TWO_PI, -TWO_PI, 3 * PI, -3 * PI, 100 * TWO_PI,
                     np.nextafter(PI, 0.0), np.nextafter(PI, 4.0), np.nextafter(-PI, 0.0),
                     np.nextafter(-PI, -4.0), -1e-300, 1e-300, -0.5, 0.5, -7.0, 7.0, 1e6])


def _random_angles():
    return np.random.default_rng(3).uniform(-50.0, 50.0, 2000)


def test_wrap_to_pi_is_half_open_at_plus_pi():
    assert wrap_to_pi(PI) == -PI
    assert wrap_to_pi(-PI) == -PI
    assert wrap_to_pi(TWO_PI) == 0.0
    assert wrap_to_pi(-0.5) == -0.5
    assert wrap_to_pi(3 * PI) == -PI
    wrapped = wrap_to_pi(np.concatenate([BOUNDARY, _random_angles()]))
    assert np.all((wrapped >= -PI) & (wrapped <= PI))     # pi: round-off, next test


def test_round_off_at_the_closed_end_lands_on_the_open_one():
    """Documented in the docstrings: the float one ulp past the closed end wraps to the open
    end (mod(-tiny, b) rounds to b); no other input leaves the half-open interval."""
    assert wrap_to_pi(np.nextafter(-PI, -4.0)) == PI
    assert wrap_to_pi_inclusive(np.nextafter(PI, 4.0)) == -PI
    assert wrap_to_2pi(-1e-300) == TWO_PI
    angles = _random_angles()
    assert np.all((wrap_to_pi(angles) >= -PI) & (wrap_to_pi(angles) < PI))
    assert np.all((wrap_to_pi_inclusive(angles) > -PI) & (wrap_to_pi_inclusive(angles) <= PI))
    assert np.all((wrap_to_2pi(angles) >= 0.0) & (wrap_to_2pi(angles) < TWO_PI))


def test_wrap_to_pi_inclusive_is_half_open_at_minus_pi():
    assert wrap_to_pi_inclusive(-PI) == PI
    assert wrap_to_pi_inclusive(PI) == PI
    assert wrap_to_pi_inclusive(TWO_PI) == 0.0
    assert wrap_to_pi_inclusive(-0.5) == -0.5
    assert wrap_to_pi_inclusive(-3 * PI) == PI
    wrapped = wrap_to_pi_inclusive(np.concatenate([BOUNDARY, _random_angles()]))
    assert np.all((wrapped >= -PI) & (wrapped <= PI))


def test_wrap_to_2pi():
    assert wrap_to_2pi(TWO_PI) == 0.0
    assert wrap_to_2pi(-PI) == PI
    assert wrap_to_2pi(-0.5) == TWO_PI - 0.5
    wrapped = wrap_to_2pi(np.concatenate([BOUNDARY, _random_angles()]))
    assert np.all((wrapped >= 0.0) & (wrapped <= TWO_PI))


@pytest.mark.parametrize('wrap', [wrap_to_pi, wrap_to_pi_inclusive, wrap_to_2pi])
def test_wraps_keep_the_direction_and_the_shape(wrap):
    angles = _random_angles().reshape(40, 50)
    wrapped = wrap(angles)
    assert wrapped.shape == angles.shape
    # a multiple of a full turn away from the input, to round-off of |angle| <= 50 rad
    turns = (angles - wrapped) / TWO_PI
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-13)
    # interior points of the interval come back unchanged
    inner = np.array([-3.0, -1.0, 0.0, 1.0, 3.0]) + (PI if wrap is wrap_to_2pi else 0.0)
    np.testing.assert_array_equal(wrap(inner), inner)


def test_the_two_pi_intervals_differ_only_at_the_boundary():
    """Away from +-pi the two formulas agree to round-off, not necessarily bit for bit (which
    is why each caller keeps its own)."""
    angles = _random_angles()
    np.testing.assert_allclose(wrap_to_pi(angles), wrap_to_pi_inclusive(angles), atol=1e-13)
    # ... and they do differ in the last bit (about 2 in 3 angles of this range)
    assert np.mean(wrap_to_pi(angles) != wrap_to_pi_inclusive(angles)) > 0.3


def test_compiled_twins_are_bit_equal():
    """The Monte Carlo kernels' scalar wraps give the NumPy functions' bits (the kernels are
    compared bit for bit with the NumPy path)."""
    pytest.importorskip('numba')
    from sdc_guidance.sim import kernel_math
    angles = np.concatenate([BOUNDARY, _random_angles(), [np.inf, -np.inf]])
    for twin, reference in ((kernel_math.wrap_to_pi, wrap_to_pi),
                            (kernel_math.wrap_to_pi_inclusive, wrap_to_pi_inclusive)):
        got = np.array([twin(float(a)) for a in angles])
        with np.errstate(invalid='ignore'):          # mod(inf) is NaN, as in the kernels
            want = reference(angles)
        np.testing.assert_array_equal(got.view(np.int64)[np.isfinite(want)],
                                      want.view(np.int64)[np.isfinite(want)])
        assert np.all(np.isnan(got[~np.isfinite(want)]))
