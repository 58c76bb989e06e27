"""Leaving a Markov chain at extra Poisson rates: how one plane of a hybrid chain sees the others.

A hybrid problem (dissertation §4.3.1) is a stack of planes -- one per value of a discrete or
clock-like
variable such as the time since the last observation tau -- each carrying an ordinary upwind
chain in the continuous state, and linked by events that happen at rates: the target is lost
(rate lambda_12), tau advances by one step (rate 1 / dtau, the implicit treatment of a
time-like variable, Kushner & Dupuis §12.4), the target is found again (rate lambda_21).

Seen from one plane, every such event is an *exit*: the chain leaves the plane and collects the
value the other plane assigns to the point of departure.  Adding exit rates Lambda to a chain
with interval dt = 1 / Q is exact uniformisation of the continuous-time chain,

    dt'   = 1 / (Q + Lambda) = dt / (1 + Lambda dt)
    p'(y) = p(y) Q / (Q + Lambda)              (in-plane moves, self-transition included)
    p'(e) = lambda_e dt'                       (exit e),

with discount exp(-beta dt') and step cost k dt'.  The in-plane mean and covariance per step
stay f dt' and g g^T dt', so local consistency is kept.

Exits are stored as extra "absorbing" entries of the chain's extended value vector, one per
exit and active cell, so the plain solvers of :mod:`sdc_guidance.mca.solver` solve a plane
without knowing that it is part of a larger problem; :func:`set_exit_values` fills them in.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np

from sdc_guidance.mca.transitions import MarkovChain


def attach_exits(chain: MarkovChain, rates: Sequence) -> MarkovChain:
    """The chain ``chain`` with extra exits at the given rates.

    Parameters
    ----------
    chain : MarkovChain
        A chain from :func:`~sdc_guidance.mca.transitions.build_chain` (no exits yet).
    rates : sequence of array_like
        One rate per exit, 1/s, each a scalar or broadcastable to
        (n_controls, n_active); rates must be finite and >= 0.

    Returns
    -------
    MarkovChain
        A chain whose moves are the old moves followed by one move per exit.  Its exit values
        start at zero: set them with :func:`set_exit_values` before solving.
    """
    shape = chain.interval.shape
    exit_rates = [np.broadcast_to(np.asarray(r, dtype=float), shape) for r in rates]
    if not exit_rates:
        return chain
    if any(not np.all(np.isfinite(r)) or np.any(r < 0) for r in exit_rates):
        raise ValueError('exit rates must be finite and >= 0')
    if not np.all(np.isfinite(chain.interval)):
        raise ValueError('the chain has cells that never move (infinite interval): give the '
                         'problem a finite max_interval')
    factor = 1.0 / (1.0 + np.sum(exit_rates, axis=0) * chain.interval)
    interval = chain.interval * factor
    n_active, count = chain.n_active, len(exit_rates)
    base = chain.n_active + chain.absorbing.size
    exit_targets = base + np.arange(count)[None, :] * n_active + np.arange(n_active)[:, None]
    exit_probability = np.stack([r * interval for r in exit_rates], axis=-1)
    return replace(
        chain,
        targets=np.concatenate([chain.targets, exit_targets], axis=1),
        offsets=np.concatenate([chain.offsets, np.zeros((count, chain.grid.ndim))]),
        probability=np.concatenate([chain.probability * factor[..., None], exit_probability],
                                   axis=-1),
        interval=interval,
        discount_factor=chain.discount_factor ** factor,     # exp(-beta dt')
        step_cost=chain.step_cost * factor,
        absorbing_value=np.concatenate([chain.absorbing_value, np.zeros(count * n_active)]))


def n_exits(chain: MarkovChain) -> int:
    """Number of exits attached to ``chain``."""
    extra = chain.absorbing_value.size - chain.absorbing.size
    return extra // chain.n_active


def set_exit_values(chain: MarkovChain, values: Sequence[np.ndarray]) -> MarkovChain:
    """The same chain with the value collected at each exit.

    Parameters
    ----------
    values : sequence of ndarray, each shape (n_active,)
        For exit e and active cell a, the value of leaving through e from a, in the order the
        rates were given to :func:`attach_exits`.
    """
    if len(values) != n_exits(chain):
        raise ValueError(f'chain has {n_exits(chain)} exits, got {len(values)} value arrays')
    arrays = [np.asarray(v, dtype=float).reshape(chain.n_active) for v in values]
    real = chain.absorbing_value[:chain.absorbing.size]
    return replace(chain, absorbing_value=np.concatenate([real] + arrays))
