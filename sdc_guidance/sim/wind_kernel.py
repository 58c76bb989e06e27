"""Compiled kernel of the wind Monte Carlo (:func:`~sdc_guidance.sim.wind_run.simulate_wind`).

One call advances every run still flying over a block of steps: the relative state, the law
(a ``wind_w1`` / ``wind_w2`` :class:`~sdc_guidance.policy.wind_law.TableWindLaw`, nearest or
multilinear, with its far law and its zero command inside the disc, or the analytic GPP /
GPN), the exact arc, the W1 gust or the W2 wind-direction step, the chord and Brownian-bridge
hit tests, and the removal of the runs that hit.  Every formula is the NumPy path's, operation
for operation and in the same order; arctan2, hypot, sin and cos are
:mod:`sdc_guidance.sim.elementary`'s in both paths, so they round alike.

The random numbers are drawn from the caller's NumPy generator by the kernel itself
(:func:`wind_horizon`, numba's ``np.random.Generator``: NumPy's numbers bit for bit), in the
NumPy path's order, one block of steps at a time
(:data:`~sdc_guidance.sim.wind_run.NOISE_BLOCK`: each run flying at the start of a block gets a
column of normals, and of bridge uniforms, for every step of the block).  Two functions remain
where NumPy and libm may round differently in the last bit: ``exp`` of the bridge probability
and GPN's ``arctan2``, ``cos`` and ``sin`` (the law's own,
:func:`sdc_guidance.laws.dubins.gpn_control`); both only feed a comparison (a uniform draw against
the probability, the sign of an angle),
which a 1-ulp difference flips with probability ~1e-16 per evaluation.

The parameters are named records, read by name (:class:`Step`, :class:`Law`, :class:`Flying`,
:class:`Outcome`; built by keyword only, :mod:`sdc_guidance.sim.kernel_records`), so a
swapped parameter does not compile.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sdc_guidance.sim.backend import jit, jit_inline
from sdc_guidance.sim.elementary import hypot as _hypot_numpy, sincos as _sincos_numpy
from sdc_guidance.sim.kernel_math import (arc, atan2, clip, hypot, imod, sincos,
                                          wrap_to_pi_inclusive)
from sdc_guidance.sim.kernel_records import keyword_only
from sdc_guidance.sim.kernel_table import (LAYOUT_3D, LINEAR, NEAREST, table_geometry,
                                           table_layout, table_value)

# law kinds of the kernel
TABLE_NEAREST, TABLE_LINEAR, GPP, GPN = 0, 1, 2, 3


@keyword_only
class Step(NamedTuple):
    """The time grid, the vehicle's step, the wind's noise and the hit test
    (:func:`~sdc_guidance.sim.wind_run.simulate_wind`)."""

    steps: int              # steps of the horizon
    noise_block: int        # steps per noise block (NOISE_BLOCK of sim/wind_run.py)
    time_step: float        # control period and integration step, s
    length: float           # v dt, m
    turn_step: float        # the turn-rate bound times dt, rad
    target_radius: float    # delta of the true wind, m
    reach: float            # farthest start from which a step can touch the disc, m
    gust_scale: float       # W1: sigma_W sqrt(dt), m
    direction_scale: float  # W2: the wind direction's sigma sqrt(dt), rad
    half_wind: float        # W2: half the wind displacement of a step, v_w dt / 2, m
    bridge_scale: float     # W1: 2 / (sigma_W^2 dt) of the bridge probability, 1/m^2
    w2: bool                # wind model W2 (else W1)
    bridge: bool            # the Brownian-bridge hit test (W1)


@keyword_only
class Law(NamedTuple):
    """The law (:func:`_law`): a table law with its table, or the analytic GPP / GPN."""

    kind: int               # TABLE_NEAREST, TABLE_LINEAR, GPP or GPN
    r_first: float          # a table's first solved ring and last ring, m
    r_max: float
    target_radius: float    # the disc inside which a table law commands 0, m
    speed: float            # the law's vehicle speed, m/s (GPN; the far law of a W2 table)
    wind_speed: float       # the law's wind speed, m/s (likewise)
    axes: tuple             # :func:`~sdc_guidance.sim.kernel_table.table_geometry`
    inverse_step: tuple     # 1 / spacing of every axis (the nearest-cell lookup), 1/unit
    field: np.ndarray       # the flattened control
    layout: int             # :func:`~sdc_guidance.sim.kernel_table.table_layout`


@keyword_only
class Flying(NamedTuple):
    """The runs still flying, in their first ``m`` slots, updated in place.

    ``state`` rows: x, y, heading, W2 wind direction, r = hypot(x, y) (m, rad); then what a
    run carries from step to step to skip work that would give the same bits: its last turn
    and chord ratio (NaN: none yet), and the sine and cosine of its W2 wind direction.
    """

    state: np.ndarray       # (9, n), rows as above
    abeam: np.ndarray       # (n,) bool: the target came abeam
    ids: np.ndarray         # (n,) int64: the run number of each slot


@keyword_only
class Outcome(NamedTuple):
    """What the runs give, filled in place (by run number)."""

    hitting_time: np.ndarray  # (n_runs,) s
    first_pass: np.ndarray    # (n_runs,) bool
    rec_x: np.ndarray         # (steps + 1, n_recorded): positions of the first runs, m
    rec_y: np.ndarray


@jit_inline
def _gpp(phi):
    """:func:`sdc_guidance.laws.dubins.gpp_control`."""
    phi = wrap_to_pi_inclusive(phi)
    if phi > 0.0:
        return -1.0
    if phi < 0.0:
        return 1.0
    return 0.0


@jit_inline
def _gpn(phi, gamma, speed, wind_speed):
    """:func:`sdc_guidance.laws.dubins.gpn_control`."""
    wx = wind_speed * math.cos(gamma)
    wy = -wind_speed * math.sin(gamma)
    return _gpp(wrap_to_pi_inclusive(phi + math.atan2(wy, speed + wx)))


@jit_inline
def _nearest(r, phi, gamma, law, three):
    """``TableWindLaw._nearest``: r clamped to the solved rings, angles wrapped."""
    a0, a1, a2 = law.axes              # the grid's axes in its order
    v0, v1, v2 = law.inverse_step
    field = law.field
    flat = min(max(np.int64(np.rint((r - a0.lower) * v0)), 1), a0.size - 1) * a0.stride
    flat += imod(np.int64(np.rint((phi - a1.lower) * v1)), a1.size) * a1.stride
    if three:
        flat += imod(np.int64(np.rint((gamma - a2.lower) * v2)), a2.size) * a2.stride
    return field[flat]


@jit_inline
def _command(r, phi, gamma, law):
    """u of the law (a :class:`Law`) at one state."""
    kind, r_first, r_max = law.kind, law.r_first, law.r_max
    speed, wind_speed, layout = law.speed, law.wind_speed, law.layout
    three = (layout & LAYOUT_3D) != 0
    if kind == GPP:
        return _gpp(phi)
    if kind == GPN:
        return _gpn(phi, gamma, speed, wind_speed)
    if kind == TABLE_NEAREST:
        u = _nearest(r, phi, gamma, law, three)
    else:
        u = table_value(min(max(r, r_first), r_max), phi, gamma, law.axes, law.field, layout)
    if r > r_max:
        u = _gpn(phi, gamma, speed, wind_speed) if three else _gpp(phi)
    if r <= law.target_radius:
        return 0.0
    return u


@jit
def wind_block(k0, k1, m, step, law, flying, outcome, columns, normals, uniforms):
    """Advance the first ``m`` (flying) runs over steps k0 .. k1 - 1, in place; returns the
    runs still flying and the vehicle-steps done.

    Parameters
    ----------
    step, law, flying, outcome : records
        :class:`Step`, :class:`Law`, :class:`Flying` (compacted in place: the survivors first),
        :class:`Outcome`.
    columns : ndarray of int64 (n,)
        Each slot's column in the block's noise (its slot at k0).
    normals : ndarray (k1 - k0, 2, m) for W1, (k1 - k0, 1, m) for W2
    uniforms : ndarray (k1 - k0, m)
        The bridge draws (W1 with the bridge; else empty).
    """
    # every field read once, into a local, before the loops
    dt, length, turn_step, delta = step.time_step, step.length, step.turn_step, \
        step.target_radius
    reach, w2, bridge = step.reach, step.w2, step.bridge
    noise, direction_noise = step.gust_scale, step.direction_scale
    half_wind, bridge_scale = step.half_wind, step.bridge_scale
    runs, flags, ids = flying.state, flying.abeam, flying.ids
    hitting_time, first_pass = outcome.hitting_time, outcome.first_pass
    rec_x, rec_y = outcome.rec_x, outcome.rec_y
    n_rec = rec_x.shape[1]
    vehicle_steps = 0
    for i in range(m):
        columns[i] = i
    for k in range(k0, k1):
        if m == 0:
            break
        j = k - k0
        t = k * dt
        vehicle_steps += m
        kept = 0
        for i in range(m):
            x0 = runs[0, i]
            y0 = runs[1, i]
            h0 = runs[2, i]
            wd = runs[3, i]
            r = runs[4, i]
            run = ids[i]
            column = columns[i]
            if run < n_rec:
                rec_x[k, run] = x0
                rec_y[k, run] = y0
            phi = wrap_to_pi_inclusive(h0 - atan2(y0, x0) + math.pi)
            abeam = flags[i] or abs(phi) >= 0.5 * math.pi
            gamma = wrap_to_pi_inclusive(h0 - wd) if w2 else 0.0
            u = clip(_command(r, phi, gamma, law), 1.0)
            # arc; the laws here are mostly bang-bang (GPP, GPN, the tables' +-1 cells), so
            # a run's command repeats and so does its chord ratio
            turn = u * turn_step
            x1, y1, h1, runs[6, i] = arc(x0, y0, h0, length, turn, runs[5, i], runs[6, i])
            runs[5, i] = turn
            w1 = wd
            sine1 = cosine1 = 0.0
            if w2:
                w1 = wd + direction_noise * normals[j, 0, column]
                sine0, cosine0 = runs[7, i], runs[8, i]
                sine1, cosine1 = sincos(w1)
                x1 = x1 + half_wind * (cosine0 + cosine1)
                y1 = y1 + half_wind * (sine0 + sine1)
            else:
                x1 = x1 + noise * normals[j, 0, column]
                y1 = y1 + noise * normals[j, 1, column]
            hit = False
            when = 0.0
            if r < reach:
                # _chord_hit
                dx = x1 - x0
                dy = y1 - y0
                a = dx * dx + dy * dy
                b = x0 * dx + y0 * dy
                c = x0 * x0 + y0 * y0 - delta * delta
                disc = b * b - a * c
                s = (-b - math.sqrt(max(disc, 0.0))) / a if a > 0 else 0.0
                inside0 = c <= 0.0
                hit = inside0 or (disc >= 0.0 and s >= 0.0 and s <= 1.0)
                when = t + (0.0 if inside0 else min(max(s, 0.0), 1.0)) * dt
                if bridge and not w2:
                    d0 = r - delta
                    d1 = hypot(x1, y1) - delta
                    if not hit and uniforms[j, column] < math.exp(-bridge_scale * d0 * d1):
                        hit = True
                        when = t + 0.5 * dt
            if hit:
                hitting_time[run] = when
                first_pass[run] = not abeam
                if run < n_rec:
                    rec_x[k + 1, run] = x1
                    rec_y[k + 1, run] = y1
                continue
            # compact the survivors in place (kept <= i: slot i is read before it is written)
            runs[0, kept] = x1
            runs[1, kept] = y1
            runs[2, kept] = h1
            runs[3, kept] = w1
            runs[4, kept] = hypot(x1, y1)
            runs[5, kept] = runs[5, i]
            runs[6, kept] = runs[6, i]
            runs[7, kept] = sine1
            runs[8, kept] = cosine1
            flags[kept] = abeam
            ids[kept] = run
            columns[kept] = column
            kept += 1
        m = kept
    return m, vehicle_steps


@jit
def wind_horizon(rng, m, step, law, flying, outcome):
    """Fly the first ``m`` runs over steps 0 .. ``step.steps`` - 1, in place: the noise of
    ``step.noise_block`` steps at a time drawn from ``rng`` in the NumPy path's order (the
    block's normals of the runs flying at its start, then its bridge uniforms), then
    :func:`wind_block` over them.  Returns the runs still flying and the vehicle-steps done.

    numba's ``np.random.Generator`` methods give NumPy's numbers bit for bit from the
    caller's generator (as in :func:`sdc_guidance.sim.tracking_kernel.draw_noise`), about 3x
    faster than NumPy's array calls, and without a return to Python per block.

    Parameters
    ----------
    rng : numpy.random.Generator
    m : int
        Runs flying at the start (the first ``m`` slots of ``flying``).

    The records are :func:`wind_block`'s.
    """
    steps, noise_block, w2 = step.steps, step.noise_block, step.w2
    axes = 1 if w2 else 2
    uniform = step.bridge and not w2
    normals = np.empty((noise_block, axes, m))
    uniforms = np.empty((noise_block if uniform else 0, m))
    columns = np.empty(m, dtype=np.int64)
    vehicle_steps = 0
    for k0 in range(0, steps, noise_block):
        if m == 0:
            break
        k1 = min(k0 + noise_block, steps)
        # the order of rng.standard_normal((k1 - k0, axes, m)), then rng.random((k1 - k0, m))
        for j in range(k1 - k0):
            for a in range(axes):
                for i in range(m):
                    normals[j, a, i] = rng.standard_normal()
        if uniform:
            for j in range(k1 - k0):
                for i in range(m):
                    uniforms[j, i] = rng.random()
        m, done = wind_block(k0, k1, m, step, law, flying, outcome, columns, normals,
                             uniforms)
        vehicle_steps += done
    return m, vehicle_steps


# ------------------------------------------------------------------------- Python interface
def _law(law) -> Law:
    """The :class:`Law` record of a supported law, in the field types the kernel is compiled
    for (one signature for every law)."""
    from sdc_guidance.mca.grid import Axis, Grid
    from sdc_guidance.policy.wind_law import AnalyticWindLaw
    if isinstance(law, AnalyticWindLaw):
        dummy = Grid([Axis('r', 0.0, 1.0, 3), Axis.periodic_angle('phi', 4),
                      Axis.periodic_angle('gamma', 4)])
        return Law(kind=GPP if law.name == 'gpp' else GPN, r_first=0.0, r_max=0.0,
                   target_radius=0.0, speed=law.speed, wind_speed=law.wind_speed,
                   axes=table_geometry(dummy), inverse_step=(1.0, 1.0, 1.0), field=np.zeros(1),
                   layout=0)
    grid = law.table.grid
    if law.interpolation == 'nearest':
        kind, field = TABLE_NEAREST, np.ascontiguousarray(law._flat_control, dtype=np.float64)
        layout = table_layout(grid, NEAREST)
    else:
        kind, field = TABLE_LINEAR, np.ascontiguousarray(law._control, dtype=np.float64).ravel()
        layout = table_layout(grid, LINEAR)
    return Law(kind=kind, r_first=law.r_first, r_max=law.r_max,
               target_radius=law.target_radius, speed=law.speed, wind_speed=law.wind_speed,
               axes=table_geometry(grid),
               inverse_step=tuple(float(v) for v in law._inverse_step) + (1.0,) * (3 - law.ndim),
               field=field, layout=layout)


def simulate(law, rng, *, x, y, heading, wind_dir, abeam, ids, hitting_time, first_pass,
             rec_x, rec_y, **step):
    """Fly the runs (arrays of the runs not already inside the disc) with the kernel; fills
    ``hitting_time``, ``first_pass``, ``rec_x``, ``rec_y``; returns the vehicle-steps done.
    ``rng`` is drawn from exactly as the NumPy loop of :func:`simulate_wind` draws, a block of
    ``noise_block`` steps at a time; ``step`` are the fields of :class:`Step`."""
    step = Step(**step)
    m = ids.size
    runs = np.empty((9, m))
    runs[0], runs[1], runs[2] = x, y, heading
    runs[3] = wind_dir if step.w2 else 0.0
    runs[4] = _hypot_numpy(x, y)
    runs[5] = np.nan
    runs[7], runs[8] = _sincos_numpy(runs[3])
    flying = Flying(state=runs, abeam=np.array(abeam, dtype=bool),
                    ids=np.array(ids, dtype=np.int64))
    m, vehicle_steps = wind_horizon(rng, m, step, _law(law), flying,
                                    Outcome(hitting_time=hitting_time, first_pass=first_pass,
                                            rec_x=rec_x, rec_y=rec_y))
    n_rec = rec_x.shape[1]
    slots = flying.ids
    if n_rec and m:
        shown = slots[:m] < n_rec
        rec_x[step.steps, slots[:m][shown]] = runs[0, :m][shown]
        rec_y[step.steps, slots[:m][shown]] = runs[1, :m][shown]
    return vehicle_steps
