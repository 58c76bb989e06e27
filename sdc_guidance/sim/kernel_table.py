"""Policy-table lookup inside the compiled Monte Carlo kernels.

:func:`table_value` is :func:`sdc_guidance.mca.interpolation.interpolate` at one state
(nearest or multilinear, periodic axes wrapping, others clamping) on a 2-D or 3-D table,
operation for operation.  A table enters a kernel as :func:`table_geometry`'s axes (three
:class:`TableAxis` records of scalars) and a flat field; :func:`table_layout` says what the
lookup is compiled for.

See Also
--------
sdc_guidance.sim.kernel_math : the scalar arithmetic the lookup and the kernels share.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sdc_guidance.sim.backend import jit_inline
from sdc_guidance.sim.kernel_math import imod, mod
from sdc_guidance.sim.kernel_records import keyword_only

@keyword_only
class TableAxis(NamedTuple):
    """One axis of a table as the kernels read it (:func:`table_geometry`)."""

    lower: float        # first grid value (m, rad or s)
    spacing: float      # step between grid values, in the axis's unit
    size: int           # number of grid values
    stride: int         # C stride of the axis in the flattened field


#: Interpolation methods of :func:`table_layout`.
NEAREST, LINEAR = 0, 1


@jit_inline
def _axis_position(value, lower, spacing, n, periodic):
    """Fractional grid index of ``value`` on one axis: wrapped or clamped, as
    :func:`sdc_guidance.mca.interpolation.interpolate` computes it."""
    s = (value - lower) / spacing
    if periodic:
        return mod(s, float(n))
    return min(max(s, 0.0), n - 1.0)


@jit_inline
def _nearest_index(s, n, periodic):
    i = np.int64(np.rint(s))
    if periodic:
        return imod(i, n)
    return min(max(i, 0), n - 1)


@jit_inline
def _lower_index(s, n, periodic):
    i = np.int64(math.floor(s))
    if periodic:
        return i
    return min(max(i, 0), n - 2)


@jit_inline
def _corner(i, c, n, periodic):
    i = i + c
    if periodic:
        return imod(i, n)
    return i


@jit_inline
def table_value(r, phi, tau, axes, field, layout):
    """:func:`sdc_guidance.mca.interpolation.interpolate` at one state (r, phi[, tau]) of a
    table over (r, phi) or (r, phi, tau); tau is ignored by a 2-D table.

    ``axes`` is :func:`table_geometry`'s tuple of three :class:`TableAxis`, scalars only:
    arrays passed between compiled functions are reference counted at every call, which cost
    more than the lookup itself.
    ``layout`` (:func:`table_layout`) is a compile-time constant in the kernels of the common
    layouts (:data:`sdc_guidance.sim.tracking_kernel.SPECIALIZED`): the method, the dimension
    and the periodic axes are then known to the compiler, which drops the branches of the other
    layouts and keeps the rest in registers (the 2-D multilinear lookup of the tracking Monte
    Carlo took ~27 ns per run-step with them, ~12 without).
    """
    a0, a1, a2 = axes                  # the grid's axes in its order
    l0, h0, n0, c0 = a0.lower, a0.spacing, a0.size, a0.stride
    l1, h1, n1, c1 = a1.lower, a1.spacing, a1.size, a1.stride
    l2, h2, n2, c2 = a2.lower, a2.spacing, a2.size, a2.stride
    three = (layout & LAYOUT_3D) != 0
    p0 = (layout & LAYOUT_PERIODIC[0]) != 0
    p1 = (layout & LAYOUT_PERIODIC[1]) != 0
    p2 = (layout & LAYOUT_PERIODIC[2]) != 0
    s0 = _axis_position(r, l0, h0, n0, p0)
    s1 = _axis_position(phi, l1, h1, n1, p1)
    s2 = _axis_position(tau, l2, h2, n2, p2) if three else 0.0
    if (layout & LAYOUT_LINEAR) == 0:
        flat = _nearest_index(s0, n0, p0) * c0 + _nearest_index(s1, n1, p1) * c1
        if three:
            flat += _nearest_index(s2, n2, p2) * c2
        return field[flat]
    i0 = _lower_index(s0, n0, p0)
    i1 = _lower_index(s1, n1, p1)
    t0 = s0 - i0
    t1 = s1 - i1
    i2 = _lower_index(s2, n2, p2) if three else 0
    t2 = s2 - i2
    result = 0.0
    # corners in itertools.product((0, 1), repeat=ndim) order (first axis slowest), each weight
    # built as the product over the axes in axis order, summed in that order
    for a in range(2):
        w0 = t0 if a else 1.0 - t0
        f0 = _corner(i0, a, n0, p0) * c0
        for b in range(2):
            w1 = w0 * (t1 if b else 1.0 - t1)
            f1 = f0 + _corner(i1, b, n1, p1) * c1
            if three:
                for c in range(2):
                    w2 = w1 * (t2 if c else 1.0 - t2)
                    f2 = f1 + _corner(i2, c, n2, p2) * c2
                    result = result + w2 * field[f2]
            else:
                result = result + w1 * field[f1]
    return result


#: Bits of :func:`table_layout`: multilinear (else nearest), 3-D (else 2-D), periodic axes.
LAYOUT_LINEAR, LAYOUT_3D, LAYOUT_PERIODIC = 1, 2, (4, 8, 16)


def table_layout(grid, method):
    """What the kernels compile a table lookup for, as one int: ``method`` NEAREST or LINEAR,
    the dimension (2 or 3) and which axes of ``grid`` are periodic (:data:`LAYOUT_LINEAR`,
    :data:`LAYOUT_3D`, :data:`LAYOUT_PERIODIC`).  Each layout is a kernel of its own."""
    layout = (LAYOUT_LINEAR if method == LINEAR else 0) | (LAYOUT_3D if grid.ndim == 3 else 0)
    for k, axis in enumerate(grid.axes):
        if axis.periodic:
            layout |= LAYOUT_PERIODIC[k]
    return layout


def table_geometry(grid):
    """The axes of a 2-D or 3-D grid as :func:`table_value` reads them: a tuple of three
    :class:`TableAxis` in the grid's order (a dummy third axis for 2-D)."""
    axes = list(grid.axes)
    sizes = [a.n for a in axes]
    strides = [int(np.prod(sizes[k + 1:])) for k in range(len(axes))]
    geometry = [TableAxis(lower=a.lower, spacing=a.spacing, size=a.n, stride=strides[k])
                for k, a in enumerate(axes)]
    while len(geometry) < 3:
        geometry.append(TableAxis(lower=0.0, spacing=1.0, size=1, stride=0))
    return tuple(geometry)
