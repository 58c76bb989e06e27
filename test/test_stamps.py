"""sdc_guidance.stamps: the ns-per-second constant and the stamp conversions."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sdc_guidance.stamps import (NS_PER_S, ns_to_sec_nanosec, ns_to_seconds, seconds_on_stamp,
                                 seconds_to_ns, stamp_to_ns, stamp_to_seconds)


def _stamp(sec, nanosec):
    return SimpleNamespace(sec=sec, nanosec=nanosec)


@pytest.mark.parametrize('ns', [0, 1, NS_PER_S - 1, NS_PER_S, -1, -NS_PER_S, -NS_PER_S - 1,
                                1_765_000_000_123_456_789, -1_765_000_000_123_456_789,
                                2 ** 31 * NS_PER_S + 7])
def test_ns_and_stamp_round_trip_exactly(ns):
    sec, nanosec = ns_to_sec_nanosec(ns)
    assert 0 <= nanosec < NS_PER_S
    assert stamp_to_ns(_stamp(sec, nanosec)) == ns


def test_negative_times_have_a_negative_sec_and_a_positive_nanosec():
    assert ns_to_sec_nanosec(-1) == (-1, NS_PER_S - 1)
    assert ns_to_sec_nanosec(-NS_PER_S) == (-1, 0)
    assert ns_to_sec_nanosec(-1_500_000_000) == (-2, 500_000_000)


def test_seconds_to_ns_rounds_to_the_nearest_nanosecond():
    assert seconds_to_ns(0.1) == 100_000_000
    assert seconds_to_ns(1.0000000004) == 1_000_000_000
    assert seconds_to_ns(1.0000000006) == 1_000_000_001
    assert seconds_to_ns(-0.1) == -100_000_000
    assert seconds_to_ns(-1.0000000006) == -1_000_000_001
    assert isinstance(seconds_to_ns(np.float64(0.25)), int)
    # large times stay within a nanosecond of the input (a float holds ~16 digits)
    big = 1_765_000_000.25
    assert abs(seconds_to_ns(big) - 1_765_000_000_250_000_000) <= 256


@pytest.mark.parametrize('seconds', [0.0, 0.05, 0.123456789, -0.123456789, 12.5, -3.0,
                                     1e5 + 0.001])
def test_seconds_round_trip_to_round_off(seconds):
    assert ns_to_seconds(seconds_to_ns(seconds)) == pytest.approx(seconds, abs=1e-9, rel=1e-15)
    sec, nanosec = ns_to_sec_nanosec(seconds_to_ns(seconds))
    assert stamp_to_seconds(_stamp(sec, nanosec)) == pytest.approx(seconds, abs=1e-9)
    assert seconds_on_stamp(seconds) == stamp_to_seconds(_stamp(sec, nanosec))


def test_the_documented_arithmetic_is_kept_bit_for_bit():
    """The callers' formulas (bit-identical DDS runs and twins depend on them)."""
    rng = np.random.default_rng(1)
    for ns in rng.integers(-10 ** 18, 10 ** 18, 200).tolist():
        assert ns_to_seconds(ns) == ns * 1e-9
        sec, nanosec = divmod(ns, 1_000_000_000)
        assert stamp_to_seconds(_stamp(sec, nanosec)) == sec + nanosec * 1e-9
        assert seconds_on_stamp(ns * 1e-9) == (round(ns * 1e-9 * 1e9) // 1_000_000_000
                                               + (round(ns * 1e-9 * 1e9) % 1_000_000_000)
                                               * 1e-9)


def test_arrays_and_lists():
    ns = np.array([0, 1_500_000_000, -2_000_000_000])
    np.testing.assert_array_equal(ns_to_seconds(ns), [0.0, 1.5, -2.0])
    np.testing.assert_array_equal(ns_to_seconds([0, 1_500_000_000]), [0.0, 1.5])
