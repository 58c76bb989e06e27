"""sdc_guidance.sim.elementary: accurate, and the same bits under NumPy and compiled.

The Monte Carlo kernels equal their NumPy reference paths bit for bit only if these functions
round identically in both: any fused multiply-add or reassociation by the compiler, or a libm
call slipped in, shows as a differing bit on some of the million arguments below.  Accuracy is
checked against NumPy's functions (themselves within 1 ulp of the true value).
"""
import numpy as np
import pytest

from sdc_guidance.sim import elementary

numba = pytest.importorskip('numba')


def _arguments(n=400_000, seed=0):
    rng = np.random.default_rng(seed)
    # bearings of relative positions at every scale the loops meet, and the edge cases: axes,
    # diagonals, the 0.66 switch of the reduction, equal magnitudes, zero
    x = np.concatenate([rng.uniform(-200.0, 200.0, n), rng.normal(0.0, 1.0, n),
                        [0.0, 1.0, -1.0, 0.0, 0.0, 1.0, -1.0, 1.0, -1.0, 1.0, 3.0, -2.0]])
    y = np.concatenate([rng.uniform(-200.0, 200.0, n),
                        rng.normal(0.0, 1.0, n) * rng.choice([1e-9, 1.0, 1e9], n),
                        [0.0, 0.0, 0.0, 1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 0.66, 1.98, 2.0]])
    return x, y


@pytest.fixture(scope='module')
def compiled():
    """The kernels' compiled versions of the three functions (the registration of the scalar
    _select comes with their module), applied in a compiled loop."""
    from sdc_guidance.sim.kernel_math import atan2, chord_ratio, hypot, sincos

    @numba.njit(error_model='numpy')
    def apply(y, x, out):
        for i in range(x.size):
            out[0, i] = atan2(y[i], x[i])
            out[1, i], out[2, i] = sincos(x[i])
            out[3, i] = hypot(x[i], y[i])
            out[4, i] = chord_ratio(x[i])
    return apply


def test_compiled_gives_the_same_bits_as_numpy(compiled):
    x, y = _arguments()
    x = np.concatenate([x, np.linspace(-1.0, 1.0, 10001), [np.pi / 4, -np.pi / 4]])
    y = np.concatenate([y, np.ones(10003)])
    out = np.empty((5, x.size))
    compiled(y, x, out)
    sine, cosine = elementary.sincos(x)
    for row, numpy_value in zip(out, (elementary.arctan2(y, x), sine, cosine,
                                      elementary.hypot(x, y), elementary.chord_ratio(x))):
        np.testing.assert_array_equal(row.view(np.int64), numpy_value.view(np.int64))


def _ulp(value, reference):
    return np.abs(value - reference) / np.spacing(np.abs(reference))


def test_arctan2_within_2_ulp_of_numpy():
    x, y = _arguments(seed=1)
    reference = np.arctan2(y, x)
    value = elementary.arctan2(y, x)
    nonzero = reference != 0.0
    assert np.max(_ulp(value[nonzero], reference[nonzero])) <= 2.0
    assert np.all(value[~nonzero] == 0.0)
    # quadrants and the axes exactly where NumPy has them
    np.testing.assert_array_equal(elementary.arctan2(np.array([1.0, -1.0, 0.0, 0.0]),
                                                     np.array([0.0, 0.0, 1.0, -1.0])),
                                  [np.pi / 2, -np.pi / 2, 0.0, np.pi])


@pytest.mark.parametrize('bound', [4.0, 200.0, 2.0 ** 20])
def test_sincos_within_2_ulp_of_numpy(bound):
    x = np.random.default_rng(2).uniform(-bound, bound, 400_000)
    sine, cosine = elementary.sincos(x)
    # 2 ulp of the result, or of 1 near the zeros (an absolute error of 2.2e-16)
    assert np.max(np.abs(sine - np.sin(x)) / np.maximum(np.spacing(np.abs(np.sin(x))),
                                                        np.spacing(0.5))) <= 2.0
    assert np.max(np.abs(cosine - np.cos(x)) / np.maximum(np.spacing(np.abs(np.cos(x))),
                                                          np.spacing(0.5))) <= 2.0
    assert elementary.sincos(0.0) == (0.0, 1.0)


def test_chord_ratio_within_3_ulp_of_sin_over_half():
    half = np.concatenate([np.random.default_rng(4).uniform(-3.0, 3.0, 400_000),
                           np.linspace(-0.8, 0.8, 100_001)])
    reference = np.divide(np.sin(half), half, out=np.ones_like(half), where=half != 0.0)
    assert np.max(np.abs(elementary.chord_ratio(half) - reference)
                  / np.maximum(np.spacing(np.abs(reference)), np.spacing(0.5))) <= 3.0
    assert elementary.chord_ratio(0.0) == 1.0


def test_hypot_within_1_ulp_of_numpy():
    x, y = _arguments(seed=3)
    assert np.max(_ulp(elementary.hypot(x, y), np.hypot(x, y))) <= 1.0


def test_editing_an_inlined_helper_invalidates_the_cached_kernels(tmp_path):
    """numba revalidates a cached kernel against the kernel's own file only; the kernels
    inline this module, so its content hash is part of their cache stamp."""
    from sdc_guidance.jit import CachedJit
    from sdc_guidance.sim import backend, tracking_kernel
    assert backend.jit.depends and elementary.__file__ in [
        __import__('os').path.abspath(p) for p in backend.jit.depends]
    stamp = tracking_kernel.tracking_block._cache._cache_file._source_stamp
    assert stamp[1] == backend.jit.fingerprint()
    helper = tmp_path / 'helper.py'
    helper.write_text('x = 1\n')
    before = CachedJit('test kernels', depends=[str(helper)]).fingerprint()
    helper.write_text('x = 2\n')
    assert CachedJit('test kernels', depends=[str(helper)]).fingerprint() != before
