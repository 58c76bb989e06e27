"""Reproductions of the dissertation's Figs. 7.1, 7.2 and 7.4: Monte Carlo, numbers and PNG figures.

Each figure is a set of :class:`~sdc_guidance.trigger.simulation.SimResult` (one per row):
E|x|^2 against time with standard-deviation bands (inset: the last 10 % of the run),
E(tau_i) against time with bands, and the histogram of all tau_i.  ``sdc-guidance
trigger-figures`` writes them; the tests (``test/test_trigger_figures.py``) check the numbers.

mean(tau_i) is reported as the dissertation's figures give it: the time average of the curve
E(tau_i)(t), i.e. per run the time average of the tau in force, averaged over runs
(:meth:`SimResult.time_averaged_stats`); ``std`` is its spread over runs and ``min`` the
smallest tau_i of any run.
"""
from __future__ import annotations

import dataclasses
import os

import numpy as np

from sdc_guidance.app import strict_json

from sdc_guidance.trigger.examples import example
from sdc_guidance.trigger.simulation import (initial_states, rule_ab, rule_cd, rule_periodic,
                         simulate_self_triggered, switched_rule)

__all__ = ['SEED_NUMBERS', 'figure_runs', 'plot_figure', 'reproduce', 'statistics']

#: What the dissertation reports (captions of Figs. 7.1, 7.2, 7.4): mean, std, min of tau_i in s.
SEED_NUMBERS = {
    'fig7_1': {'mean': 0.0104, 'std': 7.54e-4, 'min': 3.78e-4},
    'fig7_2_ab': {'mean': 0.0143, 'std': 6.2e-4, 'min': 0.0054},
    'fig7_2_cd': {'mean': 0.0511, 'std': 0.002, 'min': 0.0056},
    'fig7_2_periodic': {'tau': 3.5e-5},
    'fig7_4': {'mean': 0.2375, 'std': 0.0282, 'min': 0.195},
}


def statistics(result) -> dict:
    """Numbers of one row: time-averaged mean/std of tau over runs, pooled min, E|x|^2."""
    ta = result.time_averaged_stats()
    pooled = result.tau_stats()
    tail = result.ms_t >= 0.8 * result.horizon
    return {'mean': ta['mean'], 'std': ta['std'], 'se_mean': ta['se_mean'],
            'min': pooled['min'], 'pooled_mean': pooled['mean'], 'samples': pooled['n'],
            'runs': result.n_runs, 'ms_start': float(result.ms[0]),
            'ms_end': float(result.ms[-1]), 'ms_tail_max': float(result.ms[tail].max()),
            'ms_tail_mean': float(result.ms[tail].mean()), 'ms_max': float(result.ms.max())}


def figure_runs(name: str, runs: int = 1000, seed: int = 1, horizon: float = 10.0) -> dict:
    """Monte Carlo rows of figure ``name`` ('fig7_1', 'fig7_2', 'fig7_4'): label -> SimResult.

    Euler-Maruyama steps: 4 per hold interval for the linear system (the means change by
    < 0.1 % from 4 to 30), 10 for the cart (holds up to 0.46 s); the periodic part of Fig. 7.2
    takes one step per 3.5e-5 s hold.
    """
    rng = np.random.default_rng(seed)
    if name == 'fig7_1':
        ex = example('linear', sigma=0.1, sigma_x=0.1)
        x0 = initial_states(rng, runs, 2, 5.0)
        return {'A/B rule': simulate_self_triggered(ex.system, rule_ab(ex.params), x0, horizon,
                                                    rng, n_sub=4)}
    if name == 'fig7_2':
        ex = example('linear', sigma=0.0, sigma_x=0.1)
        x0 = initial_states(rng, runs, 2, 1.0)
        periodic = dataclasses.replace(ex.params, d_alpha=0.0)
        switched = switched_rule(rule_cd(ex.params), rule_periodic(periodic), 0.8 * horizon)
        return {'A/B rule': simulate_self_triggered(ex.system, rule_ab(ex.params), x0, horizon,
                                                    rng, n_sub=4),
                'C/D rule': simulate_self_triggered(ex.system, rule_cd(ex.params), x0, horizon,
                                                    rng, n_sub=4),
                'C/D, periodic from 0.8 T': simulate_self_triggered(
                    ex.system, switched, x0, horizon, rng, max_step=2.5e-3)}
    if name == 'fig7_4':
        ex = example('cart')
        x0 = initial_states(rng, runs, 2, 5.0)
        return {'A/B rule': simulate_self_triggered(ex.system, rule_ab(ex.params), x0, horizon,
                                                    rng, n_sub=10)}
    raise ValueError(f'unknown figure {name!r}')


def plot_figure(rows: dict, path: str, title: str) -> str:
    """E|x|^2 (with std band and an inset of the end), E(tau_i) (with band) and the tau_i
    histogram of each row, as in the dissertation's figures; returns ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 3, figsize=(15, 3.6 * len(rows)), squeeze=False)
    for (label, res), (ax_x, ax_t, ax_h) in zip(rows.items(), axes):
        t = res.ms_t + 0.5 * (res.ms_t[1] - res.ms_t[0])
        m, s = res.ms, res.ms_std
        ax_x.plot(t, m, color='b', lw=1.2, label='E|x|^2')
        ax_x.fill_between(t, np.maximum(m - s, 0), m + s, color='c', alpha=0.4, lw=0,
                          label='± std')
        ax_x.set_xlabel('t [s]')
        ax_x.set_ylabel('E|x|^2')
        ax_x.set_title(f'{label}: mean square ({res.n_runs} runs)')
        ax_x.legend(loc='upper right')
        tail = res.ms_t >= 0.9 * res.horizon
        inset = ax_x.inset_axes([0.45, 0.3, 0.5, 0.35])
        inset.plot(t[tail], m[tail], color='b')
        inset.fill_between(t[tail], np.maximum(m - s, 0)[tail], (m + s)[tail], color='c',
                           alpha=0.4, lw=0)
        inset.tick_params(labelsize=7)
        mt, st = res.tau_mean_t, res.tau_runs.std(axis=0)
        ax_t.plot(t, mt, color='b', lw=1.2, label='E(tau_i)')
        ax_t.fill_between(t, np.maximum(mt - st, 0), mt + st, color='c', alpha=0.4, lw=0)
        ax_t.set_xlabel('t [s]')
        ax_t.set_ylabel('tau [s]')
        stats = statistics(res)
        ax_t.set_title(f"mean {stats['mean']:.4g} s, std {stats['std']:.3g} s, "
                       f"min {stats['min']:.3g} s")
        finite = res.tau[np.isfinite(res.tau)]
        ax_h.hist(finite, bins=60, color='gray')
        ax_h.set_xlabel('tau_i [s]')
        ax_h.set_ylabel('count')
        ax_h.set_yscale('log')
        ax_h.set_title('histogram of tau_i')
    fig.suptitle(title)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


_TITLES = {'fig7_1': 'Fig. 7.1: linear system, |x0| = 5, sigma = sigma_x = 0.1',
           'fig7_2': 'Fig. 7.2: linear system, |x0| = 1, sigma = 0, sigma_x = 0.1',
           'fig7_4': 'Fig. 7.4: wheeled cart, |x0| = 5, sigma = 0.4, theta = 0.009'}


def reproduce(output: str, runs: int = 1000, seed: int = 1, horizon: float = 10.0,
              figures=('fig7_1', 'fig7_2', 'fig7_4')) -> dict:
    """Run, plot (``<output>/<figure>.png``) and tabulate (``<output>/numbers.json``) the
    figures; returns the numbers beside the dissertation's (keys ``ours``,
    ``dissertation``, ``label``)."""
    numbers = {}
    for name in figures:
        rows = figure_runs(name, runs, seed, horizon)
        plot_figure(rows, os.path.join(output, f'{name}.png'), _TITLES[name])
        for label, res in rows.items():
            key = name if len(rows) == 1 else \
                f"{name}_{['ab', 'cd', 'periodic'][list(rows).index(label)]}"
            numbers[key] = {'ours': statistics(res),
                            'dissertation': SEED_NUMBERS.get(key, {}), 'label': label}
    strict_json.dump(numbers, os.path.join(output, 'numbers.json'))
    return numbers


def plot_summary(figure_paths: list, path: str) -> str:
    """The figures' PNGs side by side in one picture (a run folder's ``summary.png``)."""
    from sdc_guidance.app import plots  # sets the file-only backend
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(figure_paths), figsize=(6 * len(figure_paths), 4.5),
                             squeeze=False)
    for ax, figure in zip(axes[0], figure_paths):
        ax.imshow(mpimg.imread(figure))
        ax.set_axis_off()
    fig.tight_layout()
    return plots.save_figure(fig, path)


def run_trigger_figures(output_root: str = 'runs', runs: int = 1000, seed: int = 1,
                        horizon: float = 10.0, figures=('fig7_1', 'fig7_2', 'fig7_4')) -> dict:
    """:func:`reproduce` into a run folder of its own, laid out as the scenario runner's.

    ``<output_root>/<stamp>-trigger_figures/`` gets the figures, ``numbers.json``,
    ``summary.json`` (what ran and the numbers) and ``summary.png`` (the figures side by
    side); ``<output_root>/latest`` then points at it.  No nodes run, so there is no bag,
    no logs and no parameter file.

    Returns
    -------
    dict
        The summary, with ``run_dir``.

    See Also
    --------
    sdc_guidance.app.scenario_run.run_scenario : the runs with nodes.
    """
    from sdc_guidance.app.run_folder import new_run_dir, point_latest

    run_dir = new_run_dir(output_root, 'trigger_figures')
    numbers = reproduce(run_dir, runs, seed, horizon, figures)
    summary = {'status': 'complete', 'kind': 'trigger_figures', 'run_dir': run_dir,
               'runs': runs, 'seed': seed, 'horizon_s': horizon, 'figures': list(figures),
               'numbers': numbers}
    strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))
    plot_summary([os.path.join(run_dir, f'{name}.png') for name in figures],
                 os.path.join(run_dir, 'summary.png'))
    point_latest(output_root, run_dir)
    return summary
