"""When a tracker re-solves its table for the target's measured intensity, with hysteresis.

A table solved for sigma_t serves every target whose intensity is within the *band*
[sigma_t / (1 + b), sigma_t (1 + b)] (``band`` b, default 0.25).  The tracker re-solves only
when the estimate's whole confidence interval (:mod:`sdc_guidance.analysis.target_noise`)
lies outside that band -- the target is then, at 95 % confidence, more than b away from what
the table assumes -- and it re-solves for the estimate rounded to two significant digits
(at most 5 % off; repeated settings then find their table in the store).  That is the
hysteresis: after re-solving for sigma', the next re-solve needs the interval to leave the
band around sigma', so an estimate wandering within its own interval never re-solves, and a
target that changes re-solves once it has changed by more than the band.

What the band costs: the shipped campaign ``config/campaigns/tracking_standoff_sigma.yaml``
(200 runs per point) measures the RMS standoff error of the shipped table (sigma_t = 5)
against the matched one: 3 % more at sigma = 7.5 and 7 % at 2.5 (both 50 % off), 38 % at
sigma = 1.  A table within 25 % of the target's intensity so costs at most a few per cent.

See Also
--------
sdc_guidance.analysis.target_noise.TargetNoiseEstimator : the estimate and its interval.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['ADAPT_CHECK_S', 'NoiseAdaptation', 'TargetWatch', 'round_sigma']


def round_sigma(sigma: np.ndarray, floor: float = 0.1) -> np.ndarray:
    """``sigma`` (m/sqrt(s)) rounded to two significant digits, at least ``floor``."""
    s = np.maximum(np.asarray(sigma, dtype=float), floor)
    digits = 1 - np.floor(np.log10(s))
    return np.maximum(np.round(s * 10.0 ** digits) / 10.0 ** digits, floor)


@dataclass(frozen=True)
class NoiseAdaptation:
    """The rule.

    Parameters
    ----------
    band : float
        Relative half-width b of the band a table serves (> 0).
    min_count : int
        Triples the estimate needs before it may re-solve (its interval must be finite).
    floor : float
        Smallest sigma re-solved for, m/sqrt(s): a still target reads as 0, and an
        observation-loss table needs sigma > 0.
    """

    band: float = 0.25
    min_count: int = 50
    floor: float = 0.1

    def __post_init__(self) -> None:
        if not (self.band > 0 and math.isfinite(self.band) and self.min_count >= 6
                and self.floor > 0):
            raise ValueError('need band > 0, min_count >= 6 and floor > 0')

    def bounds(self, solved_for) -> tuple:
        """The band around ``solved_for`` (m/sqrt(s)): (low, high)."""
        s = np.asarray(solved_for, dtype=float)
        return s / (1.0 + self.band), s * (1.0 + self.band)

    def decide(self, solved_for, estimate) -> np.ndarray:
        """The sigma to re-solve for, per run (NaN: keep the table).

        Parameters
        ----------
        solved_for : float or ndarray
            The sigma the table in force was solved for, m/sqrt(s).
        estimate : NoiseEstimate
        """
        low, high = self.bounds(solved_for)
        floor_low = np.maximum(low, self.floor)   # below the floor, the floor's table serves
        outside = (estimate.count >= self.min_count) & (
            (estimate.high < floor_low) | (estimate.low > high))
        target = round_sigma(np.where(np.isfinite(estimate.sigma), estimate.sigma, 1.0),
                             self.floor)
        changed = outside & ~np.isclose(target, solved_for, rtol=1e-9, atol=0.0)
        return np.where(changed, target, np.nan)


#: Stamps of sightings between two checks of the rule, s.
ADAPT_CHECK_S = 1.0


class TargetWatch:
    """The tracker's target-noise watch, ROS-free (the node's ``NoiseWatch`` and the
    off-line twin :mod:`sdc_guidance.sim.adaptive_twin` both run this one): the estimate of
    one target's intensity from its sightings
    (:class:`~sdc_guidance.analysis.target_noise.TargetNoiseEstimator`, ``window`` s) and,
    once per :data:`ADAPT_CHECK_S` s of sighting stamps while no table is being made, the
    rule (:class:`NoiseAdaptation`, ``band``).  Deterministic in the sightings' stamps and
    positions.

    Parameters
    ----------
    window : float
        The sightings of the last ``window`` s make the estimate, s.
    band : float
        The rule's relative half-width b.
    """

    def __init__(self, window: float = 30.0, band: float = 0.25) -> None:
        from sdc_guidance.analysis.target_noise import TargetNoiseEstimator
        self.estimator = TargetNoiseEstimator(window=window)
        self.band = float(band)
        self.next_check = -math.inf

    def reset(self) -> None:
        """A new run."""
        self.estimator.reset()
        self.next_check = -math.inf

    def observe(self, stamp: float, x: float, y: float, solved_for: float, busy: bool,
                adapt: bool = True) -> float:
        """A sighting at (x, y) m stamped ``stamp`` s; the sigma (m/sqrt(s)) to re-solve for,
        or NaN.

        Parameters
        ----------
        solved_for : float
            The ``target_noise`` of the table in force, m/sqrt(s).
        busy : bool
            A table is being made (no decision, as if the check had been made).
        adapt : bool
            ``adapt_to_target``: False only estimates.
        """
        self.estimator.observe(stamp, x, y)
        if not adapt or stamp < self.next_check:
            return math.nan
        self.next_check = stamp + ADAPT_CHECK_S
        if busy:
            return math.nan
        return float(self.rule().decide(solved_for, self.estimator.estimate())[0])

    def rule(self) -> NoiseAdaptation:
        return NoiseAdaptation(band=self.band)
