"""A self-triggered run over DDS (sampled_plant + self_trigger + recorder) and its off-line twin.

:func:`run_self_trigger_demo` starts the three nodes as separate processes (like
:func:`sdc_guidance.app.demo.run_demo`), waits for the plant to finish and summarises the bag.
:func:`replay_run` computes the same run without ROS: the same plant, steps, feedback and
rule, so every sample of a lockstep run can be compared with it exactly.
No rclpy here: the nodes are other processes.
"""
from __future__ import annotations

import datetime as _dt
import math
import os
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sdc_guidance.app import strict_json
from sdc_guidance.contract import (RECORDED_SELF_TRIGGER, RECORDED_SELF_TRIGGER_PLANT,
                                   SELF_TRIGGER_TOPICS)

from sdc_guidance.trigger.examples import example, make_plant
from sdc_guidance.trigger.solver import InterExecutionRule

__all__ = ['SampledRun', 'replay_run', 'run_self_trigger_demo', 'sampled_run_from_bag']

_NS = 1_000_000_000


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
        return (self.next_ns - self.stamp_ns) * 1e-9

    def summary(self) -> dict:
        """Update counts and tau statistics; ``tau_time_average`` is the seed's mean(tau_i)
        (time average of the tau in force, see SimResult.time_averaged_tau)."""
        t = self.stamp_ns * 1e-9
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
    end = int(round(duration * 1e9))
    stamps, states, controls, nexts = [], [], [], []
    while True:
        x = plant.state
        u = ex.feedback(x)
        tau = min(tau_rule.tau_scalar(math.hypot(*[float(v) for v in x])), max_interval)
        nxt = plant.time_ns + max(1, int(round(tau * 1e9)))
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

    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    states, controls, schedules = {}, {}, []
    for topic, _, msg in read_messages(bag, [f'{ns}/state', f'{ns}/control',
                                             f'{ns}/self_trigger/next_update']):
        if topic.endswith('next_update'):
            schedules.append(msg.sec * _NS + msg.nanosec)
            continue
        stamp = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec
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
    """sampled_plant + self_trigger + recorder over DDS; writes
    ``<output_root>/<stamp>-self-trigger/{bag,summary.json,logs}`` and returns the summary."""
    from sdc_guidance.app.demo import _count_from_log, isolated_environment
    from sdc_guidance.app.domain import RunWatch
    from sdc_guidance.app.launcher import ProcessGroup, ros_args, wait_for_file
    from sdc_guidance.app.resources import config_file

    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S-%f-self-trigger')
    run_dir = os.path.abspath(os.path.join(output_root, stamp))
    os.makedirs(run_dir, exist_ok=True)
    bag = os.path.join(run_dir, 'bag')
    plant_params = {'system': system, 'duration': float(duration), 'seed': int(seed),
                    **RECORDED_SELF_TRIGGER_PLANT, **(plant_overrides or {})}
    trigger_params = {'system': system, 'use_sim_time': True, **RECORDED_SELF_TRIGGER,
                      **(trigger_overrides or {})}
    env = isolated_environment(domain_id)
    group = ProcessGroup(os.path.join(run_dir, 'logs'), env)
    with group, RunWatch(env, SELF_TRIGGER_TOPICS, duration, 'self-trigger demo') as watch:
        group.start('recorder', ros_args({'output': bag, 'topics': SELF_TRIGGER_TOPICS,
                                          'use_sim_time': True}))
        wait_for_file(os.path.join(bag, '.ready'), 60.0, group)
        group.start('self_trigger', ros_args(trigger_params,
                                             params_file=config_file('self_trigger.yaml')))
        plant = group.start('sampled_plant', ros_args(
            plant_params, params_file=config_file('sampled_plant.yaml')))
        watch.wait(plant, group, timeout)
        codes = group.stop()
    watch.check(bag)    # first: a stranger on the domain is the likelier cause of a failure
    if any(code != 0 for code in codes.values()):
        raise RuntimeError(f'a node failed: exit codes {codes}; logs in {run_dir}/logs')
    run = sampled_run_from_bag(bag, duration)
    summary = {'bag': bag, 'ros_domain_id': int(env['ROS_DOMAIN_ID']), 'system': system,
               'seed': seed, **run.summary(),
               'plant_parameters': plant_params, 'self_trigger_parameters': trigger_params,
               'lockstep_timeouts': _count_from_log(
                   os.path.join(run_dir, 'logs', 'sampled_plant.log'),
                   r'lockstep_timeouts=(\d+)'),
               'updates_reported': _count_from_log(
                   os.path.join(run_dir, 'logs', 'self_trigger.log'), r'(\d+) updates')}
    strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))
    return summary
