"""Compiled kernel of the tracking Monte Carlo
(:func:`~sdc_guidance.sim.tracking_run.simulate_tracking`).

One call advances every run over a block of steps: the relative state (r, phi) to the
last-seen position, the policy-table lookup (nearest or multilinear, as
:func:`sdc_guidance.mca.interpolation.interpolate`, periodic axes wrapping, others clamping),
the approach / evade laws outside the table's r range (:mod:`sdc_guidance.laws.fallback`), the
command bounds, the record, the exact Dubins arc (:func:`sdc_guidance.sim.vehicle.step_dubins`),
the target's step, the observation's step and the last-seen bookkeeping of the next step.
Every formula is the NumPy path's, operation for operation and in the same order (no
fast-math, no fused multiply-add).  The bearing, distance and arc take arctan2, hypot, sin and
cos from :mod:`sdc_guidance.sim.elementary`, as the NumPy path does: built from IEEE
operations, they give the same bits in both, where NumPy's own arctan2 and libm's differ in
the last bit on some CPUs.

The kernel draws the random numbers itself from the caller's NumPy generator
(:func:`draw_noise`: numba's ``np.random.Generator`` methods, NumPy's algorithms on the same
bit generator), a block of steps at a time and in the order the NumPy path draws them (per
step: the target's two normals, then the observation's uniforms), so both paths consume the
same stream.  One call (:data:`SPECIALIZED`, :func:`run_any_layout`) runs the whole horizon.

The scalar helpers and the table lookup are shared with the wind kernel
(:mod:`sdc_guidance.sim.kernel_math`, :mod:`sdc_guidance.sim.kernel_table`).
"""
from __future__ import annotations

import math

import numpy as np

from sdc_guidance.laws.fallback import SATURATION_BAND
from sdc_guidance.sim.backend import jit, jit_inline
from sdc_guidance.sim.kernel_math import arc, atan2, clip, hypot, wrap_to_pi
from sdc_guidance.sim.kernel_table import (LAYOUT_3D, LAYOUT_LINEAR, LAYOUT_PERIODIC, LINEAR,
                                           NEAREST, table_geometry, table_layout, table_value)
from sdc_guidance.sim.observation import (AlternatingObservation, ExponentialObservation,
                                          ObservedOnlyAtStart)
from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget


# target kinds of the kernel: no motion, Brownian (normals per run), a common displacement
TARGET_STILL, TARGET_BROWNIAN, TARGET_SHARED = 0, 1, 2
# observation kinds: the same for every run (given per step), two-state Markov (uniforms)
OBSERVE_SHARED, OBSERVE_MARKOV = 0, 1
#: Runs advanced together through a block of steps (see :func:`tracking_block`).
TILE = 256
#: Rows of the float record array, in :class:`~sdc_guidance.sim.tracking_run.TrackingRuns` order.
RECORDED = ('vehicle_x', 'vehicle_y', 'heading', 'target_x', 'target_y', 'distance',
            'distance_to_last_seen', 'turn_rate')


@jit_inline
def tracking_block(k0, k1, steps, dt, record_every, speed, max_turn_rate,
                   state, seen, law, geometry, field, layout,
                   target_kind, target_scale, normals, shared_step,
                   observe_kind, probabilities, uniforms, shared_seen, records, seen_record,
                   scratch):
    """Steps k0 .. k1 - 1 (of ``steps``) of every run, in place.

    Parameters
    ----------
    k0, k1 : int
        The block of steps; row j of the noise arrays is step k0 + j.
    state : ndarray (8, n_runs)
        Vehicle x, y, heading; target x, y; last-seen x, y and time (m, rad, s).
    seen : ndarray of bool (n_runs,)
        Whether each run sees its target at the start of step k0.
    law : ndarray (4,)
        r_min, r_max (m), the law's turn-rate bound (rad/s), the fallback saturation band
        (rad).
    geometry, field, layout
        The table: :func:`table_geometry` of its grid ((r, phi) or (r, phi, tau)), the
        flattened control, :func:`table_layout` (a compile-time constant: one kernel per
        layout).
    normals : ndarray (k1 - k0, 2, n_runs)
        TARGET_BROWNIAN: the standard normals of the target's x and y steps.
    shared_step : ndarray (k1 - k0, 2)
        TARGET_SHARED: the target displacement of each step, the same for every run, m.
    probabilities : ndarray (2,)
        OBSERVE_MARKOV: the probabilities of losing and of regaining the target in a step.
    uniforms : ndarray (k1 - k0, n_runs)
        OBSERVE_MARKOV: the uniform draws of the switch.
    shared_seen : ndarray of bool (k1 - k0,)
        OBSERVE_SHARED: whether the target is seen after each step.
    records, seen_record : ndarray (8, n_samples, n_runs), (n_samples, n_runs)
        Filled at the recorded steps (rows as :data:`RECORDED`).
    scratch : ndarray (3, n_runs)
        r, phi and the command of the current step.
    """
    n_runs = state.shape[1]
    r_min, r_max, law_bound, band = law[0], law[1], law[2], law[3]
    length = speed * dt
    # the runs a tile at a time, all steps of the block each: the table cells and the noise a
    # tile's runs touch stay in the caches (2000 runs' lookups of an (r, phi, tau) table in
    # one step do not); the runs are independent, so the order changes no result
    for lo in range(0, n_runs, TILE):
        hi = min(lo + TILE, n_runs)
        for k in range(k0, k1):
            j = k - k0
            t = k * dt
            record = k % record_every == 0
            row = k // record_every
            # relative state to the last-seen position (relative_state): arithmetic only, in a
            # loop of its own that the compiler can vectorise
            for i in range(lo, hi):
                if seen[i]:
                    state[5, i] = state[3, i]
                    state[6, i] = state[4, i]
                    state[7, i] = t
                dx = state[5, i] - state[0, i]
                dy = state[6, i] - state[1, i]
                scratch[0, i] = hypot(dx, dy)
                scratch[1, i] = wrap_to_pi(atan2(dy, dx) - state[2, i])
            # the table lookups in a loop of their own: the processor overlaps the lookups of
            # successive runs
            for i in range(lo, hi):
                scratch[2, i] = table_value(scratch[0, i], scratch[1, i], t - state[7, i], geometry,
                                       field, layout)
            for i in range(lo, hi):
                xa = state[0, i]
                ya = state[1, i]
                theta = state[2, i]
                xt = state[3, i]
                yt = state[4, i]
                s = seen[i]
                r = scratch[0, i]
                phi = scratch[1, i]
                u = scratch[2, i]
                if r > r_max:
                    u = law_bound * clip(wrap_to_pi(phi - 0.0) / band, 1.0)
                elif r < r_min:
                    u = law_bound * clip(wrap_to_pi(phi - math.pi) / band, 1.0)
                u = clip(clip(u, law_bound), max_turn_rate)
                if record:
                    records[0, row, i] = xa
                    records[1, row, i] = ya
                    records[2, row, i] = theta
                    records[3, row, i] = xt
                    records[4, row, i] = yt
                    # seen: the last-seen position is the target's, the same differences
                    records[5, row, i] = r if s else hypot(xt - xa, yt - ya)
                    records[6, row, i] = r
                    records[7, row, i] = u
                    seen_record[row, i] = s
                if k == steps:
                    continue
                x1, y1, heading, _ = arc(xa, ya, theta, length, u * dt, math.nan, 1.0)
                state[0, i] = x1
                state[1, i] = y1
                state[2, i] = wrap_to_pi(heading)
                if target_kind == TARGET_BROWNIAN:
                    state[3, i] = xt + target_scale * normals[j, 0, i]
                    state[4, i] = yt + target_scale * normals[j, 1, i]
                elif target_kind == TARGET_SHARED:
                    state[3, i] = xt + shared_step[j, 0]
                    state[4, i] = yt + shared_step[j, 1]
                if observe_kind == OBSERVE_MARKOV:
                    p = probabilities[0] if s else probabilities[1]
                    seen[i] = s ^ (uniforms[j, i] < p)
                else:
                    seen[i] = shared_seen[j]


@jit_inline
def draw_noise(rng, brownian, markov, normals, uniforms, moves):
    """The noise of ``moves`` steps in the NumPy path's order: per step the target's x normals
    of every run, its y normals (``BrownianTarget.step``), then the switch's uniforms
    (``ExponentialObservation.step``); each kind only where the target or the observation
    draws it.

    numba's ``np.random.Generator`` methods run NumPy's algorithms (the ziggurat of
    ``standard_normal``, the 53-bit ``random``) on the caller's bit generator: the same numbers
    bit for bit, and the caller's generator advances as NumPy's calls would advance it
    (``test/test_tracking_kernel.py`` checks both).  They are also about 3x faster than
    NumPy's array methods (3.6 against 10.8 ns per normal here), which call the bit generator
    through a function pointer per number.

    Parameters
    ----------
    rng : numpy.random.Generator
    brownian, markov : bool
        Whether the target draws normals, and the observation uniforms.
    normals : ndarray (>= moves, 2, n_runs)
        Rows 0 .. moves - 1 filled with standard normals (if ``brownian``).
    uniforms : ndarray (>= moves, n_runs)
        Rows 0 .. moves - 1 filled with uniforms on [0, 1) (if ``markov``).
    """
    n_runs = normals.shape[2]
    for j in range(moves):
        if brownian:
            for axis in range(2):
                for i in range(n_runs):
                    normals[j, axis, i] = rng.standard_normal()
        if markov:
            for i in range(n_runs):
                uniforms[j, i] = rng.random()


@jit_inline
def tracking_horizon(layout, arguments):
    """Every step 0 .. ``steps`` of every run, in place: the noise of ``block`` steps at a time
    drawn from ``rng`` (:func:`draw_noise`), then :func:`tracking_block` over them.

    Parameters
    ----------
    layout : int
        The table's :func:`table_layout` (a constant in the kernels of :data:`SPECIALIZED`).
    arguments : tuple
        (rng, block, steps, dt, record_every, speed, max_turn_rate, state, seen, law, geometry,
        field, target_kind, target_scale, shared_step, observe_kind, probabilities,
        shared_seen, records, seen_record), as below.
    rng : numpy.random.Generator
        The run's generator, drawn from in the NumPy path's order.
    block : int
        Steps per noise block.  The order of the draws does not depend on it (the draws of a
        step are made before those of the next); it sets the size of the noise buffers,
        ``block`` x 3 x n_runs doubles, which stay in the caches.
    shared_step : ndarray (steps, 2)
        TARGET_SHARED: the target displacement of every step (m); else unused.
    shared_seen : ndarray of bool (steps,)
        OBSERVE_SHARED: whether the target is seen after every step.

    The other parameters are :func:`tracking_block`'s.
    """
    (rng, block, steps, dt, record_every, speed, max_turn_rate, state, seen, law, geometry,
     field, target_kind, target_scale, shared_step, observe_kind, probabilities, shared_seen,
     records, seen_record) = arguments
    n = state.shape[1]
    brownian = target_kind == TARGET_BROWNIAN
    markov = observe_kind == OBSERVE_MARKOV
    normals = np.empty((block if brownian else 0, 2, n))
    uniforms = np.empty((block if markov else 0, n))
    scratch = np.empty((3, n))
    for k0 in range(0, steps + 1, block):
        k1 = min(k0 + block, steps + 1)
        moves = min(k1, steps) - k0            # steps of the block that advance the state
        draw_noise(rng, brownian, markov, normals, uniforms, moves)
        tracking_block(k0, k1, steps, dt, record_every, speed, max_turn_rate, state, seen,
                       law, geometry, field, layout, target_kind, target_scale, normals,
                       shared_step[k0:], observe_kind, probabilities, uniforms,
                       shared_seen[k0:], records, seen_record, scratch)


@jit
def run_any_layout(arguments, layout):
    """:func:`tracking_horizon` for a table of any layout (its branches taken at run time)."""
    tracking_horizon(layout, arguments)


@jit
def run_linear_2d(arguments, layout):
    """:func:`tracking_horizon` for :data:`LINEAR_2D` tables (``layout`` is not read)."""
    tracking_horizon(LINEAR_2D, arguments)


@jit
def run_linear_3d(arguments, layout):
    """:func:`tracking_horizon` for :data:`LINEAR_3D` tables (``layout`` is not read)."""
    tracking_horizon(LINEAR_3D, arguments)


#: The multilinear layouts of the tracking tables ((r, phi) or (r, phi, tau), phi periodic),
#: each with a kernel compiled for it (on first use, ~10-20 s each, then cached on disk): with
#: the layout a constant the tracking Monte Carlo ran 15.5 instead of 12.7 M run-steps/s
#: (2-D) and 12.4 instead of 11.1 M (3-D) per CPU-second.  Other layouts, nearest-cell
#: lookups included (cheaper, and each specialization costs a compilation), run
#: :func:`run_any_layout`.
LINEAR_2D = LAYOUT_LINEAR | LAYOUT_PERIODIC[1]
LINEAR_3D = LAYOUT_LINEAR | LAYOUT_3D | LAYOUT_PERIODIC[1]
SPECIALIZED = {LINEAR_2D: run_linear_2d, LINEAR_3D: run_linear_3d}


# ------------------------------------------------------------------------- Python interface
def _table_args(law):
    grid = law.table.grid
    return (table_geometry(grid),
            np.ascontiguousarray(law.table.control, dtype=np.float64).ravel(),
            table_layout(grid, NEAREST if law.interpolation == 'nearest' else LINEAR))


def simulate(law, target_model, observation, rng, state, seen, steps, dt, speed,
             max_turn_rate, record_every):
    """Run the closed loop from ``state`` (8, n) and ``seen`` (n,) with the kernel; returns the
    float records (8, n_samples, n) and the seen record (n_samples, n).  ``rng`` is drawn from
    exactly as the NumPy loop of :func:`simulate_tracking` draws."""
    n = state.shape[1]
    n_samples = steps // record_every + 1
    records = np.empty((len(RECORDED), n_samples, n))
    seen_record = np.empty((n_samples, n), dtype=bool)
    law_args = np.array([law.r_min, law.r_max, law.max_turn_rate, SATURATION_BAND])
    table = _table_args(law)
    brownian = type(target_model) is BrownianTarget
    target_kind = TARGET_BROWNIAN if brownian else \
        TARGET_SHARED if type(target_model) is SinusoidalTarget else TARGET_STILL
    markov = type(observation) is ExponentialObservation
    # the Brownian step's scale, computed as BrownianTarget.step does
    scale = target_model.noise * np.sqrt(dt) if brownian else 0.0
    probabilities = np.array([-np.expm1(-observation.loss_rate * dt),
                              -np.expm1(-observation.recovery_rate * dt)]) if markov \
        else np.zeros(2)
    # the target displacement and the observation of every step where they are the same for
    # every run and draw nothing: the models' own steps, computed here once
    shared_step = np.zeros((0, 2))
    if target_kind == TARGET_SHARED:
        # the model's own step from the origin is its displacement (0 + d = d exactly)
        origin = np.zeros(1)
        shared_step = np.empty((steps, 2))
        for k in range(steps):
            tx, ty = target_model.step(origin, origin, k * dt, dt, rng)
            shared_step[k] = tx[0], ty[0]
    shared_seen = np.ones(steps, dtype=bool)
    if type(observation) is ObservedOnlyAtStart:
        shared_seen[:] = False
    elif type(observation) is AlternatingObservation:
        one = np.ones(1, dtype=bool)
        for k in range(steps):
            shared_seen[k] = observation.step(one, k * dt, dt, rng)[0]
    geometry, field, layout = table
    arguments = (rng, max(1, NOISE_BYTES // (24 * max(n, 1))), steps, float(dt),
                 int(record_every), float(speed), float(max_turn_rate), state, seen, law_args,
                 geometry, field, target_kind, float(scale), shared_step,
                 MARKOV_OR_SHARED[markov], probabilities, shared_seen, records, seen_record)
    SPECIALIZED.get(layout, run_any_layout)(arguments, layout)
    return records, seen_record


#: Bytes of the noise buffers of a block (three doubles per run and step at most).
NOISE_BYTES = 1 << 16
MARKOV_OR_SHARED = {True: OBSERVE_MARKOV, False: OBSERVE_SHARED}
