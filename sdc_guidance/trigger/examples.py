"""The two examples of the dissertation's §7.5 as plants with their feedback laws and rule constants
(ROS-free).

* ``linear``: Tabuada's system with noise ``1/2 (sigma + sigma_x |x|) dw`` (§7.5.1),
  ``u = x_1 - 4 x_2``; K = 7.5025, L_m = 34, theta = 0.0028, theta_d = 0.28, d_alpha = 1.
* ``cart``: the wheeled cart (7.52), ``u = [k1 x_1, k2 x_2]``, k1 = k2 = 0.5, sigma = 0.4;
  K = 0.25, theta = 0.009, d_alpha = theta_d^2 sigma^2 = 1 (§7.5.2).  The dissertation gives no L_m
  for
  the cart, whose noise does not vanish at 0 (only Theorem 7.4.1 applies); L_m = 1 is a
  placeholder that only the C/D rule would read.

:class:`SampledPlant` integrates one run of either system under a held input with a fixed
Euler-Maruyama step, on an integer-nanosecond clock, so a node serving samples at requested
times lands exactly on them and reproduces a run bit for bit from its seed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns

from .analytic import TriggerParams
from .simulation import CartSystem, LinearSystem

__all__ = ['EXAMPLES', 'Example', 'SampledPlant', 'example', 'make_plant']


@dataclass(frozen=True)
class Example:
    """One §7.5 example: the plant (noise included), its feedback law and rule constants.

    Attributes
    ----------
    name : str
    system : LinearSystem or CartSystem
    params : TriggerParams
    state_names, input_names : tuple of str
        Names of the state and input components, as published on ``state`` / ``control``.
    """

    name: str
    system: object
    params: TriggerParams
    state_names: tuple
    input_names: tuple

    def feedback(self, x) -> np.ndarray:
        """``k(x_i)``: input for the sampled state ``x`` (n,), shape (m,)."""
        return self.system.control(np.asarray(x, dtype=float)[None, :])[0]


def example(name: str, **overrides) -> Example:
    """The §7.5 example ``name`` ('linear' or 'cart'); ``overrides`` replace system fields
    (``sigma``, ``sigma_x``, ``k1``, ``k2``)."""
    if name == 'linear':
        system = LinearSystem(**{k: v for k, v in overrides.items() if k in ('sigma', 'sigma_x')})
        params = TriggerParams(K=7.5025, L_m=34.0, theta=0.0028, theta_d=0.28, d_alpha=1.0)
        return Example('linear', system, params, ('x1', 'x2'), ('u',))
    if name == 'cart':
        system = CartSystem(**{k: v for k, v in overrides.items() if k in ('k1', 'k2', 'sigma')})
        params = TriggerParams(K=0.25, L_m=1.0, theta=0.009, theta_d=2.5, d_alpha=1.0)
        return Example('cart', system, params, ('x1', 'x2'), ('v', 'phi_dot'))
    raise ValueError(f'unknown example {name!r}; choose one of {EXAMPLES}')


EXAMPLES = ('linear', 'cart')


@dataclass
class SampledPlant:
    """One run of a §7.5 plant under sample-and-hold input.

    Parameters
    ----------
    system : LinearSystem or CartSystem
    x0 : array_like (n,)
        Initial state.
    step : float
        Euler-Maruyama step, s (far below the inter-execution times; the last step before a
        requested time is shortened to land on it).
    seed : int
        Seed of the Wiener increments.
    """

    system: object
    x0: np.ndarray
    step: float
    seed: int = 0
    time_ns: int = 0
    steps: int = 0
    u: np.ndarray = field(default=None)

    def __post_init__(self) -> None:
        if not self.step > 0:
            raise ValueError(f'step must be > 0, got {self.step}')
        self.x = np.array(self.x0, dtype=float).reshape(1, -1)
        self._rng = np.random.default_rng(self.seed)
        self._step_ns = max(1, seconds_to_ns(self.step))
        if self.u is None:
            self.u = self.system.control(self.x)   # u(0) = k(x0): as if sampled at t = 0
        else:
            self.u = np.asarray(self.u, dtype=float).reshape(1, -1)

    @property
    def step_ns(self) -> int:
        """Euler-Maruyama step, integer ns."""
        return self._step_ns

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return ns_to_seconds(self.time_ns)

    @property
    def state(self) -> np.ndarray:
        """Current state, shape (n,)."""
        return self.x[0].copy()

    def hold(self, u) -> None:
        """Hold input ``u`` (m,) from now on."""
        u = np.asarray(u, dtype=float).reshape(1, -1)
        if not np.all(np.isfinite(u)):
            raise ValueError('input must be finite')
        self.u = u

    def advance_to(self, time_ns: int) -> None:
        """Integrate under the held input up to ``time_ns`` (integer ns, >= now)."""
        if time_ns < self.time_ns:
            raise ValueError(f'cannot go back in time: {time_ns} ns < {self.time_ns} ns')
        while self.time_ns < time_ns:
            self.advance_step(min(self._step_ns, time_ns - self.time_ns))

    def advance_step(self, step_ns: int | None = None) -> None:
        """One Euler-Maruyama step of ``step_ns`` (default: the plant's step)."""
        step_ns = self._step_ns if step_ns is None else int(step_ns)
        dt = ns_to_seconds(step_ns)
        dw = math.sqrt(dt) * self._rng.standard_normal(self.x.shape)
        self.x = self.x + self.system.drift(self.x, self.u) * dt + self.system.diffusion(self.x, dw)
        self.time_ns += step_ns
        self.steps += 1


def make_plant(ex: Example, step: float, seed: int, initial_norm: float = 5.0,
               initial_state=None) -> SampledPlant:
    """The plant of one seeded run: x(0) = ``initial_state`` or, if None, a random direction of
    norm ``initial_norm`` drawn from ``seed``; the Wiener increments from a seed drawn next.
    The ``sampled_plant`` node and :func:`sdc_guidance.app.self_trigger_demo.replay_run` both build
    their plant here, so a recorded run can be replayed exactly."""
    from .simulation import initial_states

    rng = np.random.default_rng(seed)
    n = len(ex.state_names)
    if initial_state is None:
        x0 = initial_states(rng, 1, n, initial_norm)[0]
    else:
        x0 = np.asarray(initial_state, dtype=float).reshape(n)
    return SampledPlant(ex.system, x0, step, seed=int(rng.integers(2**31)))
