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

Its parameters are named records, read by name (:class:`Horizon`, :class:`Vehicle`,
:class:`Law`, :class:`Target`, :class:`Observation`, :class:`Runs`; built by keyword only,
:mod:`sdc_guidance.sim.kernel_records`), so a swapped parameter does not compile.

The scalar helpers and the table lookup are shared with the wind kernel
(:mod:`sdc_guidance.sim.kernel_math`, :mod:`sdc_guidance.sim.kernel_table`).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sdc_guidance.laws.fallback import SATURATION_BAND
from sdc_guidance.sim.backend import jit, jit_inline
from sdc_guidance.sim.kernel_math import arc, atan2, clip, hypot, wrap_to_pi
from sdc_guidance.sim.kernel_records import keyword_only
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


@keyword_only
class Horizon(NamedTuple):
    """The time grid of a run (:func:`tracking_horizon`)."""

    steps: int              # control steps; the runs are recorded at steps 0 .. steps
    dt: float               # control period, s
    record_every: int       # one record every ``record_every`` steps
    block: int              # steps per noise block: sizes the buffers, not the draws' order


@keyword_only
class Vehicle(NamedTuple):
    """The Dubins vehicle."""

    speed: float            # m/s
    max_turn_rate: float    # the vehicle's turn-rate bound, rad/s


@keyword_only
class Law(NamedTuple):
    """The :class:`~sdc_guidance.policy.tracking_law.TrackingLaw` and its table."""

    r_min: float            # the table's r range, m: the evade law below it ...
    r_max: float            # ... and the approach law above it
    max_turn_rate: float    # the law's turn-rate bound, rad/s
    band: float             # the fallback laws' saturation band, rad
    axes: tuple             # :func:`table_geometry` of the grid ((r, phi) or (r, phi, tau))
    field: np.ndarray       # the flattened control (C order), rad/s
    layout: int             # :func:`table_layout` (a compile-time constant in SPECIALIZED)


@keyword_only
class Target(NamedTuple):
    """The target's motion."""

    kind: int               # TARGET_STILL, TARGET_BROWNIAN or TARGET_SHARED
    scale: float            # TARGET_BROWNIAN: the step's standard deviation per axis, m
    shared_step: np.ndarray  # TARGET_SHARED: (steps, 2) displacement of every step, m


@keyword_only
class Observation(NamedTuple):
    """The observation process."""

    kind: int               # OBSERVE_SHARED or OBSERVE_MARKOV
    p_loss: float           # OBSERVE_MARKOV: probability of losing the target in a step ...
    p_recovery: float       # ... and of regaining it
    shared_seen: np.ndarray  # OBSERVE_SHARED: (steps,) bool, seen after every step


@keyword_only
class Runs(NamedTuple):
    """The runs' state and records, updated in place."""

    state: np.ndarray       # (8, n): vehicle x, y, heading; target x, y; last-seen x, y, time
    seen: np.ndarray        # (n,) bool: whether each run sees its target now
    records: np.ndarray     # (8, n_samples, n): rows as :data:`RECORDED`
    seen_record: np.ndarray  # (n_samples, n) bool


@jit_inline
def tracking_block(k0, k1, layout, horizon, vehicle, law, target, observation, runs, normals,
                   uniforms, scratch):
    """Steps k0 .. k1 - 1 (of ``horizon.steps``) of every run, in place.

    Parameters
    ----------
    k0, k1 : int
        The block of steps; row j of the noise arrays is step k0 + j.
    layout : int
        The table's :func:`table_layout`: ``law.layout``, or a compile-time constant (one
        kernel per layout, :data:`SPECIALIZED`).
    horizon, vehicle, law, target, observation, runs : records
        :class:`Horizon`, :class:`Vehicle`, :class:`Law`, :class:`Target`,
        :class:`Observation`, :class:`Runs`.
    normals : ndarray (k1 - k0, 2, n_runs)
        TARGET_BROWNIAN: the standard normals of the target's x and y steps.
    uniforms : ndarray (k1 - k0, n_runs)
        OBSERVE_MARKOV: the uniform draws of the switch.
    scratch : ndarray (3, n_runs)
        r, phi and the command of the current step.
    """
    # every field read once, into a local, before the loops
    steps, dt, record_every = horizon.steps, horizon.dt, horizon.record_every
    max_turn_rate = vehicle.max_turn_rate
    r_min, r_max, law_bound, band = law.r_min, law.r_max, law.max_turn_rate, law.band
    axes, field = law.axes, law.field
    target_kind, target_scale, shared_step = target.kind, target.scale, target.shared_step
    observe_kind, shared_seen = observation.kind, observation.shared_seen
    p_loss, p_recovery = observation.p_loss, observation.p_recovery
    state, seen, records, seen_record = runs.state, runs.seen, runs.records, runs.seen_record
    n_runs = state.shape[1]
    length = vehicle.speed * dt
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
                scratch[2, i] = table_value(scratch[0, i], scratch[1, i], t - state[7, i], axes,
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
                    state[3, i] = xt + shared_step[k, 0]
                    state[4, i] = yt + shared_step[k, 1]
                if observe_kind == OBSERVE_MARKOV:
                    p = p_loss if s else p_recovery
                    seen[i] = s ^ (uniforms[j, i] < p)
                else:
                    seen[i] = shared_seen[k]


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
def tracking_horizon(layout, rng, horizon, vehicle, law, target, observation, runs):
    """Every step 0 .. ``horizon.steps`` of every run, in place: the noise of ``horizon.block``
    steps at a time drawn from ``rng`` (:func:`draw_noise`), then :func:`tracking_block` over
    them.

    Parameters
    ----------
    layout : int
        The table's :func:`table_layout` (a constant in the kernels of :data:`SPECIALIZED`).
    rng : numpy.random.Generator
        The run's generator, drawn from in the NumPy path's order.  The order of the draws does
        not depend on ``horizon.block`` (the draws of a step are made before those of the
        next); the block sets the size of the noise buffers, ``block`` x 3 x n_runs doubles,
        which stay in the caches.

    The records are :func:`tracking_block`'s.
    """
    steps, block = horizon.steps, horizon.block
    n = runs.state.shape[1]
    brownian = target.kind == TARGET_BROWNIAN
    markov = observation.kind == OBSERVE_MARKOV
    normals = np.empty((block if brownian else 0, 2, n))
    uniforms = np.empty((block if markov else 0, n))
    scratch = np.empty((3, n))
    for k0 in range(0, steps + 1, block):
        k1 = min(k0 + block, steps + 1)
        moves = min(k1, steps) - k0            # steps of the block that advance the state
        draw_noise(rng, brownian, markov, normals, uniforms, moves)
        tracking_block(k0, k1, layout, horizon, vehicle, law, target, observation, runs,
                       normals, uniforms, scratch)


@jit
def run_any_layout(rng, horizon, vehicle, law, target, observation, runs):
    """:func:`tracking_horizon` for a table of any layout (its branches taken at run time)."""
    tracking_horizon(law.layout, rng, horizon, vehicle, law, target, observation, runs)


@jit
def run_linear_2d(rng, horizon, vehicle, law, target, observation, runs):
    """:func:`tracking_horizon` for :data:`LINEAR_2D` tables (``law.layout`` is not read)."""
    tracking_horizon(LINEAR_2D, rng, horizon, vehicle, law, target, observation, runs)


@jit
def run_linear_3d(rng, horizon, vehicle, law, target, observation, runs):
    """:func:`tracking_horizon` for :data:`LINEAR_3D` tables (``law.layout`` is not read)."""
    tracking_horizon(LINEAR_3D, rng, horizon, vehicle, law, target, observation, runs)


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
def _law(law) -> Law:
    grid = law.table.grid
    return Law(r_min=law.r_min, r_max=law.r_max, max_turn_rate=law.max_turn_rate,
               band=SATURATION_BAND, axes=table_geometry(grid),
               field=np.ascontiguousarray(law.table.control, dtype=np.float64).ravel(),
               layout=table_layout(grid, NEAREST if law.interpolation == 'nearest' else LINEAR))


def _target(target_model, rng, steps, dt) -> Target:
    """The target's kind and what it needs: the Brownian step's scale, computed as
    ``BrownianTarget.step`` does, or the displacement of every step where it is the same for
    every run and draws nothing (the model's own steps, computed here once)."""
    if type(target_model) is BrownianTarget:
        return Target(kind=TARGET_BROWNIAN, scale=target_model.noise * np.sqrt(dt),
                      shared_step=np.zeros((0, 2)))
    if type(target_model) is not SinusoidalTarget:
        return Target(kind=TARGET_STILL, scale=0.0, shared_step=np.zeros((0, 2)))
    # the model's own step from the origin is its displacement (0 + d = d exactly)
    origin = np.zeros(1)
    shared_step = np.empty((steps, 2))
    for k in range(steps):
        tx, ty = target_model.step(origin, origin, k * dt, dt, rng)
        shared_step[k] = tx[0], ty[0]
    return Target(kind=TARGET_SHARED, scale=0.0, shared_step=shared_step)


def _observation(observation, rng, steps, dt) -> Observation:
    """The observation's kind and what it needs: the switch probabilities of a step, or whether
    the target is seen after every step where that is the same for every run and draws
    nothing (the process's own steps, computed here once)."""
    shared_seen = np.ones(steps, dtype=bool)
    if type(observation) is ExponentialObservation:
        return Observation(kind=OBSERVE_MARKOV,
                           p_loss=-np.expm1(-observation.loss_rate * dt),
                           p_recovery=-np.expm1(-observation.recovery_rate * dt),
                           shared_seen=shared_seen)
    if type(observation) is ObservedOnlyAtStart:
        shared_seen[:] = False
    elif type(observation) is AlternatingObservation:
        one = np.ones(1, dtype=bool)
        for k in range(steps):
            shared_seen[k] = observation.step(one, k * dt, dt, rng)[0]
    return Observation(kind=OBSERVE_SHARED, p_loss=0.0, p_recovery=0.0,
                       shared_seen=shared_seen)


def simulate(law, target_model, observation, rng, *, state, seen, steps, dt, speed,
             max_turn_rate, record_every):
    """Run the closed loop from ``state`` (8, n) and ``seen`` (n,) with the kernel; returns the
    float records (8, n_samples, n) and the seen record (n_samples, n).  ``rng`` is drawn from
    exactly as the NumPy loop of :func:`simulate_tracking` draws (``dt`` s, ``speed`` m/s,
    ``max_turn_rate`` rad/s)."""
    n = state.shape[1]
    n_samples = steps // record_every + 1
    runs = Runs(state=state, seen=seen, records=np.empty((len(RECORDED), n_samples, n)),
                seen_record=np.empty((n_samples, n), dtype=bool))
    kernel_law = _law(law)
    horizon = Horizon(steps=steps, dt=dt, record_every=record_every,
                      block=max(1, NOISE_BYTES // (24 * max(n, 1))))
    vehicle = Vehicle(speed=speed, max_turn_rate=max_turn_rate)
    # the models' steps are called with the generator, the target's first (neither of the
    # shared kinds draws from it)
    target = _target(target_model, rng, steps, dt)
    seen_after = _observation(observation, rng, steps, dt)
    SPECIALIZED.get(kernel_law.layout, run_any_layout)(rng, horizon, vehicle, kernel_law,
                                                       target, seen_after, runs)
    return runs.records, runs.seen_record


#: Bytes of the noise buffers of a block (three doubles per run and step at most).
NOISE_BYTES = 1 << 16
