"""A self-triggered run over DDS (sampled_plant + self_trigger + recorder) and its off-line twin.

:func:`run_self_trigger_demo` runs the three nodes as separate processes through the scenario
runner (:mod:`sdc_guidance.app.scenario_run`; the summary and picture of
:mod:`sdc_guidance.app.scenarios.self_trigger` use :func:`sampled_run_from_bag` and
:func:`plot_sampled_run`).
:func:`replay_run` computes the same run without ROS: the same plant, steps, feedback and
rule, so every sample of a lockstep run can be compared with it exactly.
No rclpy here: the nodes are other processes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sdc_guidance.contract import CONTROL, STATE, absolute_topic
from sdc_guidance.trigger.examples import example, make_plant
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns, stamp_to_ns
from sdc_guidance.trigger.solver import InterExecutionRule

__all__ = ['SampledRun', 'plot_sampled_run', 'replay_run', 'run_self_trigger_demo',
           'sampled_run_from_bag']


@dataclass
class SampledRun:
    """Samples of one self-triggered run.

    Attributes
    ----------
    stamp_ns : (N,) int ndarray
        Sample times t_i, ns.
    state : (N, n) ndarray
        Samples x_i.
    control : (N, m) ndarray
        Inputs k(x_i) held from t_i.
    next_ns : (N,) int ndarray
        Scheduled times t_i + tau_i, ns.
    duration : float
        Simulated time, s.
    """

    stamp_ns: np.ndarray
    state: np.ndarray
    control: np.ndarray
    next_ns: np.ndarray
    duration: float

    @property
    def tau(self) -> np.ndarray:
        """Scheduled inter-execution times tau_i, s."""
        return ns_to_seconds(self.next_ns - self.stamp_ns)

    def summary(self) -> dict:
        """Update counts and tau statistics; ``tau_time_average`` is the dissertation's mean(tau_i)
        (time average of the tau in force, see SimResult.time_averaged_tau)."""
        t = ns_to_seconds(self.stamp_ns)
        hold = np.minimum(self.tau, self.duration - t)
        return {'samples': int(t.size), 'duration_s': self.duration,
                'updates_per_second': t.size / self.duration,
                'tau_mean': float(self.tau.mean()), 'tau_min': float(self.tau.min()),
                'tau_max': float(self.tau.max()),
                'tau_time_average': float(np.sum(self.tau * hold) / self.duration),
                'final_state_norm': float(np.linalg.norm(self.state[-1]))}


def _rule(system: str, rule: str = 'ab', placement: str = 'outside'):
    import dataclasses

    ex = example(system)
    params = dataclasses.replace(ex.params, placement=placement)
    if rule == 'periodic':
        params = dataclasses.replace(params, d_alpha=0.0)
    return ex, InterExecutionRule(params, 'ab' if rule == 'ab' else 'cd')


def replay_run(system: str = 'cart', duration: float = 10.0, step: float = 1e-3, seed: int = 1,
               initial_norm: float = 5.0, rule: str = 'ab', placement: str = 'outside',
               max_interval: float = 10.0) -> SampledRun:
    """The run the nodes produce with these parameters (their defaults), computed in-process."""
    ex, tau_rule = _rule(system, rule, placement)
    plant = make_plant(ex, step, seed, initial_norm)
    end = seconds_to_ns(duration)
    stamps, states, controls, nexts = [], [], [], []
    while True:
        x = plant.state
        u = ex.feedback(x)
        tau = min(tau_rule.tau_scalar(math.hypot(*[float(v) for v in x])), max_interval)
        nxt = plant.time_ns + max(1, seconds_to_ns(tau))
        stamps.append(plant.time_ns), states.append(x), controls.append(u), nexts.append(nxt)
        plant.hold([float(v) for v in u])
        plant.advance_to(min(nxt, end))
        if plant.time_ns >= end:
            break
    return SampledRun(np.array(stamps, dtype=np.int64), np.array(states), np.array(controls),
                      np.array(nexts, dtype=np.int64), float(duration))


def sampled_run_from_bag(bag: str, duration: float, namespace: str = '') -> SampledRun:
    """Samples, controls and schedules of a recorded run, matched by stamp."""
    from sdc_guidance.bag.reader import read_messages

    states, controls, schedules = {}, {}, []
    for topic, _, msg in read_messages(bag, [absolute_topic(STATE, namespace),
                                             absolute_topic(CONTROL, namespace),
                                             absolute_topic('self_trigger/next_update',
                                                            namespace)]):
        if topic.endswith('next_update'):
            schedules.append(stamp_to_ns(msg))
            continue
        stamp = stamp_to_ns(msg.header.stamp)
        if topic.endswith('/state'):
            states[stamp] = list(msg.position)
        else:
            controls[stamp] = list(msg.effort)
    stamps = sorted(states)
    width = len(next(iter(controls.values()))) if controls else 1
    missing = [math.nan] * width     # a sample without a recorded answer
    return SampledRun(np.array(stamps, dtype=np.int64), np.array([states[s] for s in stamps]),
                      np.array([controls.get(s, missing) for s in stamps], dtype=float),
                      np.array(schedules, dtype=np.int64), float(duration))


def run_self_trigger_demo(output_root: str = 'runs', system: str = 'cart',
                          duration: float = 10.0, seed: int = 1,
                          plant_overrides: Optional[dict] = None,
                          trigger_overrides: Optional[dict] = None,
                          domain_id: Optional[int] = None, timeout: float = 300.0) -> dict:
    """The self-trigger scenario (:data:`sdc_guidance.app.scenarios.SCENARIOS`
    ``'self_trigger'``): sampled_plant + self_trigger + recorder over DDS; returns the
    summary."""
    from sdc_guidance.app.scenario_run import run_scenario

    plant = {'system': system, 'seed': int(seed), **(plant_overrides or {})}
    return run_scenario('self_trigger', output_root, duration,
                        {'sampled_plant': plant, 'self_trigger': dict(trigger_overrides or {})},
                        domain_id, timeout)


def plot_sampled_run(run: SampledRun, path: str, title: str = '') -> str:
    """|x| at the samples and the scheduled inter-execution times tau_i of a run, as PNG.

    Parameters
    ----------
    run : SampledRun
        The samples (e.g. :func:`sampled_run_from_bag`).
    path : str
        PNG file to write.
    title : str
        Figure title.

    See Also
    --------
    sdc_guidance.app.trigger_figures : the dissertation's Figs. 7.1, 7.2, 7.4 (Monte Carlo).
    """
    from sdc_guidance.app.plots import plt, save_figure

    t = run.stamp_ns * 1e-9
    fig, (ax_x, ax_tau) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax_x.plot(t, np.linalg.norm(run.state, axis=1), 'k.-', ms=3, lw=0.8)
    ax_x.set_ylabel('|x(t_i)|')
    ax_x.grid(True, alpha=0.3)
    ax_tau.step(t, run.tau, where='post', color='tab:blue')
    ax_tau.set_ylabel('tau_i [s]')
    ax_tau.set_xlabel('t [s]')
    ax_tau.grid(True, alpha=0.3)
    summary = run.summary()
    ax_x.set_title(f"{title}: {summary['samples']} samples in {run.duration:g} s, "
                   f"mean tau {summary['tau_mean']:.3g} s")
    return save_figure(fig, path)
