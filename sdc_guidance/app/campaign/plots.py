"""Plots of a campaign aggregate: each metric against the swept parameter, 95 % CI bars.

One PNG per metric (``<metric>.png``).  The x axis is the first swept parameter; every law,
and every combination of the other swept parameters, is one line.  Without a swept
parameter the laws are the x axis.  The Fig. 5.5 config gives Fig. 5.5 as ``hit_within.png``.
With a swept parameter and two or more laws, ``<metric>_difference.png`` shows the paired
differences law - baseline with +- 1.96 SE bars.
"""
from __future__ import annotations

import os
import textwrap

import numpy as np


def _bars(err: np.ndarray) -> np.ndarray:
    """Error bar lengths: NaN (no interval) as 0, round-off below 0 (a proportion of 1) as 0."""
    return np.maximum(np.nan_to_num(err), 0.0)


def plot_campaign(result: dict, folder: str) -> list[str]:
    """Write one PNG per metric of ``result`` (:func:`~.results.aggregate`) into ``folder``;
    returns the paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    os.makedirs(folder, exist_ok=True)
    campaign = result['campaign']
    swept = campaign['swept']
    laws = campaign['laws']
    paths = []
    for metric in result['metrics']:
        name = metric['name']
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        if swept:
            x_name, others = swept[0], swept[1:]
            series: dict = {}
            for row in result['results']:
                label = ', '.join([row['law']] + [f'{k}={row["parameters"][k]}'
                                                  for k in others])
                series.setdefault(label, []).append((row['parameters'][x_name],
                                                     row['metrics'][name]))
            for label, items in series.items():
                items.sort(key=lambda item: item[0])
                x = np.array([float(i[0]) for i in items])
                e = [i[1] for i in items]
                y = np.array([v['value'] for v in e], dtype=float)
                err = np.array([[v['value'] - v['ci_low'] for v in e],
                                [v['ci_high'] - v['value'] for v in e]], dtype=float)
                ax.errorbar(x, y, yerr=_bars(err), marker='o', capsize=3,
                            label=label)
            ax.set_xlabel(x_name)
        else:
            e = {row['law']: row['metrics'][name] for row in result['results']}
            y = np.array([e[law]['value'] for law in laws], dtype=float)
            err = np.array([[e[law]['value'] - e[law]['ci_low'] for law in laws],
                            [e[law]['ci_high'] - e[law]['value'] for law in laws]])
            ax.errorbar(np.arange(len(laws)), y, yerr=_bars(err), fmt='o', capsize=4)
            ax.set_xticks(np.arange(len(laws)), laws)
            ax.set_xlabel('law')
        runs = campaign['runs']
        ax.set_ylabel(f"{name} [{metric['unit']}]")
        _title(ax, campaign, f"{metric['label']}; {runs} runs per point and law, 95 % CI")
        ax.grid(True, alpha=0.3)
        if swept:
            ax.legend(fontsize=8)
        fig.tight_layout()
        path = os.path.join(folder, f'{name}.png')
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
        if swept and result['differences']:
            paths.append(_plot_differences(result, metric, folder, plt))
    return paths


def _title(ax, campaign: dict, text: str) -> None:
    head = campaign['title'] or campaign['scenario']
    ax.set_title('\n'.join(textwrap.wrap(f'{head}: {text}', 80)), fontsize=9)


def _plot_differences(result: dict, metric: dict, folder: str, plt) -> str:
    campaign = result['campaign']
    x_name, others = campaign['swept'][0], campaign['swept'][1:]
    name = metric['name']
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    series: dict = {}
    for row in result['differences']:
        label = ', '.join([f"{row['law']} - {row['baseline']}"]
                          + [f'{k}={row["parameters"][k]}' for k in others])
        series.setdefault(label, []).append((row['parameters'][x_name], row['metrics'][name]))
    for label, items in series.items():
        items.sort(key=lambda item: item[0])
        x = np.array([float(i[0]) for i in items])
        y = np.array([i[1]['difference'] for i in items], dtype=float)
        se = np.array([i[1]['se'] for i in items], dtype=float)
        ax.errorbar(x, y, yerr=_bars(1.959963984540054 * se), marker='o', capsize=3,
                    label=label)
    ax.axhline(0.0, color='k', lw=0.8)
    ax.set_xlabel(x_name)
    ax.set_ylabel(f"difference of {name} [{metric['unit']}]")
    _title(ax, campaign, f"{metric['label']}: paired difference, +- 1.96 SE")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(folder, f'{name}_difference.png')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
