"""Closed-loop Monte Carlo of the Dubins vehicle flying to the target disc in wind W1 or W2.

Runs are array entries, advanced together; a run leaves the arrays when it reaches the disc,
so the cost follows the runs still flying.  The control is held for one step of ``time_step``
(zero-order hold, as a sampled controller), and within the step the motion is integrated as
follows.

* W1: the vehicle's own motion is the exact arc of a constant turn rate (as
  :func:`sdc_guidance.sim.vehicle.step_dubins`) and the wind adds sigma_W (W_x, W_y), an
  additive Brownian increment: the step is exact in distribution for any ``time_step``.
* W2: theta_w takes its Brownian increment; the wind displacement v_w int cos/sin theta_w dt is
  integrated by the trapezoidal rule (error O(v_w sigma_theta^2 dt^2) per step).

Hit detection: a run hits when the chord of its step comes within delta of the target (the
crossing time is interpolated along the chord) and, for W1, also with the Brownian-bridge
probability exp(-2 d_0 d_1 / (sigma_W^2 dt)) that the path between two outside end points
crossed the circle (d = r - delta; exact for a straight boundary, which the circle is on the
scale sigma_W sqrt(dt) << delta).  Without it a coarse step would miss grazing hits.

Noise order: the steps are taken in blocks of :data:`NOISE_BLOCK`.  At the start of a block
the runs still flying, in run order, get the normals of every step of the block (W1: the
block's x then y gusts, shape (block, 2, runs); W2: (block, 1, runs)) and, for W1 with the
bridge, one uniform per run and step (block, runs) drawn after them; a run that hits within
the block leaves its later draws unused.  How many numbers are drawn thus does not depend on
the state within a block, so the compiled kernel draws a block's noise at its start (the same
numbers from the same generator, numba's Generator running NumPy's algorithms) and runs every
block without returning to Python.

First pass (dissertation Fig. 5.11): a hit counts as first-pass if it happens before the target is
first abeam, |phi| >= pi / 2; after that the vehicle has flown past and must come round again.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sdc_guidance.models.geometry import wrap_to_pi_inclusive
from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters, cartesian_state
from sdc_guidance.sim.backend import compile_failed, resolve
from sdc_guidance.sim.elementary import arctan2, chord_ratio, hypot, sincos

#: Steps per noise block (see the module docstring): a few % of the draws are left unused by
#: runs that hit within a block.
NOISE_BLOCK = 64


@dataclass
class WindRuns:
    """Outcome of :func:`simulate_wind`.

    Attributes
    ----------
    hitting_time : ndarray (n_runs,)
        Time at which each run reached the target disc, s; inf if not within the horizon.
    first_pass : ndarray of bool (n_runs,)
        Hit before the target first came abeam (see the module docstring).
    time : ndarray (n_samples,)
        Sample times of the recorded trajectories, s.
    x, y : ndarray (n_samples, n_recorded)
        Positions of the first ``record`` runs, m (NaN after their hit).
    vehicle_steps : int
        Sum over steps of the runs still flying (the work done).
    elapsed_s : float
        Wall time of the simulation.
    horizon : float
        Simulated time limit, s.
    """

    hitting_time: np.ndarray
    first_pass: np.ndarray
    time: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vehicle_steps: int
    elapsed_s: float
    horizon: float

    @property
    def hit(self) -> np.ndarray:
        return np.isfinite(self.hitting_time)

    def hit_probability(self, within: float | None = None) -> float:
        """Fraction of runs that reached the target within ``within`` s (default: horizon)."""
        within = self.horizon if within is None else within
        return float(np.mean(self.hitting_time <= within))

    def time_statistics(self) -> tuple[float, float, float]:
        """Mean and standard deviation of the hitting time over the runs that hit, and the
        standard error of that mean, s."""
        t = self.hitting_time[self.hit]
        if t.size < 2:
            return float('nan'), float('nan'), float('nan')
        std = float(np.std(t, ddof=1))
        return float(np.mean(t)), std, std / np.sqrt(t.size)

    @property
    def steps_per_second(self) -> float:
        return self.vehicle_steps / max(self.elapsed_s, 1e-12)


def _arc(x, y, heading, length, turn):
    """Exact constant-turn-rate step (as :func:`sdc_guidance.sim.vehicle.step_dubins`, inlined
    for the hot loop): ``length`` = v dt, ``turn`` = heading change over the step."""
    half = 0.5 * turn
    # chord / arc length = sin(half) / half, 1 for a straight step; the sines are
    # sdc_guidance.sim.elementary's, which the compiled kernel rounds alike
    chord = length * chord_ratio(half)
    sine, cosine = sincos(heading + half)
    return x + chord * cosine, y + chord * sine, heading + turn


def _chord_hit(x0, y0, x1, y1, radius):
    """Does the segment from (x0, y0) to (x1, y1) meet the disc of ``radius`` at the origin,
    and at which fraction of the segment does it enter it?"""
    dx, dy = x1 - x0, y1 - y0
    a = dx * dx + dy * dy
    b = x0 * dx + y0 * dy
    c = x0 * x0 + y0 * y0 - radius * radius
    disc = b * b - a * c
    with np.errstate(invalid='ignore', divide='ignore'):
        s = np.where(a > 0, (-b - np.sqrt(np.maximum(disc, 0.0))) / a, 0.0)
    inside0 = c <= 0.0
    hit = inside0 | ((disc >= 0.0) & (s >= 0.0) & (s <= 1.0))
    return hit, np.where(inside0, 0.0, np.clip(s, 0.0, 1.0))


def _unsupported(law, ndim: int):
    """Why the step kernel cannot run ``law``, or None: it knows the table laws and the
    analytic GPP / GPN of :mod:`sdc_guidance.policy.wind_law`, not arbitrary objects."""
    from sdc_guidance.policy.wind_law import AnalyticWindLaw, TableWindLaw
    if type(law) is TableWindLaw and law.ndim == ndim:
        return None
    if type(law) is AnalyticWindLaw and law.name in ('gpp', 'gpn') and law.ndim == ndim:
        return None
    what = f"AnalyticWindLaw('{law.name}')" if type(law) is AnalyticWindLaw else \
        type(law).__name__
    return f'it runs TableWindLaw, GPP and GPN of the wind model, not {what}'


def _kernel():
    from sdc_guidance.sim import wind_kernel
    return wind_kernel


def simulate_wind(law, parameters, initial_state, n_runs: int, horizon: float = 20.0,
                  time_step: float = 0.01, seed: int = 0, record: int = 0,
                  bridge: bool = True, backend: str = 'auto') -> WindRuns:
    """Simulate ``n_runs`` closed loops from ``initial_state`` until each hits the disc or
    ``horizon`` s pass.

    Parameters
    ----------
    law : object with ``command(state) -> u``
        State (r, phi) for W1 or (r, phi, gamma) for W2, shape (ndim, n); u in [-1, 1].  E.g. a
        :class:`~sdc_guidance.policy.wind_law.TableWindLaw` or ``AnalyticWindLaw``.
    parameters : WindW1Parameters or WindW2Parameters
        The *true* wind the vehicle flies in (its speed, rho_min, delta and wind model).
    initial_state : array_like (ndim,) or (ndim, n_runs)
        Initial relative state; the vehicle starts with heading 0 (the problem is rotation
        invariant) and, for W2, the wind toward theta_w = -gamma.
    time_step : float
        Control period and integration step, s.
    seed : int
        Seed of the NumPy generator: the whole experiment is reproducible from it.
    record : int
        Keep the trajectories of the first ``record`` runs (for pictures like Fig. 5.11).
    bridge : bool
        Apply the Brownian-bridge hit correction (W1).
    backend : {'auto', 'compiled', 'numpy'}
        'compiled': the step kernel of :mod:`sdc_guidance.sim.wind_kernel` (needs numba and a
        :class:`~sdc_guidance.policy.wind_law.TableWindLaw` or the analytic GPP / GPN);
        'numpy': the vectorised reference loop; 'auto': the kernel where it applies (see
        :mod:`sdc_guidance.sim.backend`).  Both draw the same random numbers (the block order
        of the module docstring) and give the same results.

    See Also
    --------
    sdc_guidance.sim.backend
    """
    start_wall = time.perf_counter()
    w2 = isinstance(parameters, WindW2Parameters)
    if not (w2 or isinstance(parameters, WindW1Parameters)):
        raise TypeError('parameters must be WindW1Parameters or WindW2Parameters')
    ndim = 3 if w2 else 2
    kernel = resolve(backend, lambda: _unsupported(law, ndim), _kernel)
    state0 = np.asarray(initial_state, dtype=float)
    if state0.shape[0] != ndim:
        raise ValueError(f'initial_state needs {ndim} rows, got shape {state0.shape}')
    state0 = np.broadcast_to(state0.reshape(ndim, -1), (ndim, n_runs))
    rng = np.random.default_rng(seed)
    v, delta = parameters.speed, parameters.target_radius
    rate = v / parameters.min_turn_radius
    heading = np.zeros(n_runs)
    x, y = cartesian_state(state0[0], state0[1], heading)
    x, y = np.array(x, dtype=float), np.array(y, dtype=float)
    wind_dir = -state0[2].copy() if w2 else None
    ids = np.arange(n_runs)
    abeam = np.abs(state0[1]) >= 0.5 * np.pi
    hitting_time = np.full(n_runs, np.inf)
    first_pass = np.zeros(n_runs, dtype=bool)
    steps = int(np.ceil(horizon / time_step - 1e-9))
    n_rec = min(int(record), n_runs)
    rec_x = np.full((steps + 1, n_rec), np.nan)
    rec_y = np.full((steps + 1, n_rec), np.nan)
    noise = 0.0 if w2 else parameters.wind_intensity * np.sqrt(time_step)
    direction_noise = parameters.direction_intensity * np.sqrt(time_step) if w2 else 0.0
    bridge_scale = 2.0 / (parameters.wind_intensity ** 2 * time_step) if not w2 else 0.0
    # farthest start from which a step can touch the disc: the arc (v dt), the W2 wind
    # (v_w dt) and 8 standard deviations of the W1 gust (or a bridge excursion of probability
    # exp(-2 * 8^2) < 1e-55); runs beyond it skip the hit test
    reach = delta + v * time_step + (parameters.wind_speed * time_step if w2 else 8.0 * noise)
    vehicle_steps = 0
    # already inside the disc at t = 0
    inside = hypot(x, y) <= delta
    hitting_time[inside] = 0.0
    first_pass[inside] = True
    keep = ~inside
    ids, x, y, heading, abeam = ids[keep], x[keep], y[keep], heading[keep], abeam[keep]
    if w2:
        wind_dir = wind_dir[keep]
    if kernel is not None:
        start = rng.bit_generator.state
        try:
            vehicle_steps = kernel.simulate(
                law, rng, x=x, y=y, heading=heading, wind_dir=wind_dir, abeam=abeam, ids=ids,
                hitting_time=hitting_time, first_pass=first_pass, rec_x=rec_x, rec_y=rec_y,
                steps=steps, noise_block=NOISE_BLOCK, time_step=time_step,
                length=v * time_step, turn_step=rate * time_step, target_radius=delta,
                reach=reach, gust_scale=noise, direction_scale=direction_noise,
                half_wind=0.5 * parameters.wind_speed * time_step if w2 else 0.0,
                bridge_scale=bridge_scale, w2=w2, bridge=bridge)
            ids = ids[:0]                   # every run is done: skip the NumPy loop
        except Exception as exc:  # noqa: BLE001 -- numba's compile errors, re-raised otherwise
            if backend == 'compiled' or not compile_failed(exc):
                raise
            rng.bit_generator.state = start     # the NumPy path from the same noise
    for k in range(steps):
        if ids.size == 0:
            break
        t = k * time_step
        if k % NOISE_BLOCK == 0:
            block = min(NOISE_BLOCK, steps - k)
            normals = rng.standard_normal((block, 1 if w2 else 2, ids.size))
            uniforms = rng.random((block, ids.size)) if bridge and not w2 else None
            column = np.arange(ids.size)         # each run's column in the block's noise
        j = k % NOISE_BLOCK
        if n_rec:
            shown = ids < n_rec
            rec_x[k, ids[shown]] = x[shown]
            rec_y[k, ids[shown]] = y[shown]
        r = hypot(x, y)
        phi = wrap_to_pi_inclusive(heading - arctan2(y, x) + np.pi)
        abeam |= np.abs(phi) >= 0.5 * np.pi
        rel = (r, phi, wrap_to_pi_inclusive(heading - wind_dir)) if w2 else (r, phi)
        u = np.minimum(np.maximum(law.command(np.stack(rel)), -1.0), 1.0)
        x1, y1, heading1 = _arc(x, y, heading, v * time_step, u * (rate * time_step))
        if w2:
            wind1 = wind_dir + direction_noise * normals[j, 0, column]
            half = 0.5 * parameters.wind_speed * time_step
            sine0, cosine0 = sincos(wind_dir)
            sine1, cosine1 = sincos(wind1)
            x1 = x1 + half * (cosine0 + cosine1)
            y1 = y1 + half * (sine0 + sine1)
        else:
            x1 = x1 + noise * normals[j, 0, column]
            y1 = y1 + noise * normals[j, 1, column]
        # only runs that start the step within reach of the disc can hit (or cross by the
        # bridge, whose probability is below 1e-30 beyond it): test just those
        near = np.flatnonzero(r < reach)
        hit = np.zeros(ids.size, dtype=bool)
        when = np.empty(ids.size)
        if near.size:
            near_hit, fraction = _chord_hit(x[near], y[near], x1[near], y1[near], delta)
            near_when = t + fraction * time_step
            if bridge and not w2:
                d0 = r[near] - delta
                d1 = hypot(x1[near], y1[near]) - delta
                crossed = ~near_hit & (uniforms[j, column[near]] <
                                       np.exp(-bridge_scale * d0 * d1))
                near_hit |= crossed
                near_when = np.where(crossed, t + 0.5 * time_step, near_when)
            hit[near] = near_hit
            when[near] = near_when
        vehicle_steps += ids.size
        if hit.any():
            hitting_time[ids[hit]] = when[hit]
            first_pass[ids[hit]] = ~abeam[hit]
            if n_rec:
                shown = hit & (ids < n_rec)
                rec_x[k + 1, ids[shown]] = x1[shown]
                rec_y[k + 1, ids[shown]] = y1[shown]
            keep = ~hit
            ids, x1, y1, heading1, abeam, column = ids[keep], x1[keep], y1[keep], \
                heading1[keep], abeam[keep], column[keep]
            if w2:
                wind1 = wind1[keep]
        x, y, heading = x1, y1, heading1
        if w2:
            wind_dir = wind1
    if n_rec and ids.size:
        shown = ids < n_rec
        rec_x[steps, ids[shown]] = x[shown]
        rec_y[steps, ids[shown]] = y[shown]
    return WindRuns(hitting_time=hitting_time, first_pass=first_pass,
                    time=np.arange(steps + 1) * time_step, x=rec_x, y=rec_y,
                    vehicle_steps=int(vehicle_steps),
                    elapsed_s=time.perf_counter() - start_wall, horizon=float(horizon))
