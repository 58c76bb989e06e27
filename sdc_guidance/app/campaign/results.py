"""Aggregate of a campaign: per point and law, each metric with its confidence interval and run
count, and the paired differences between the laws.

The aggregate is computed from the stored chunks only, concatenated in the canonical order
(point, law, chunk), so it is the same bit for bit whichever process computed a chunk and in
whichever order the chunks arrived.

Confidence intervals (95 %):

* a mean (kind 'mean'): mean of the runs' finite values +- 1.96 standard errors,
  SE = std (ddof 1) / sqrt(n) -- runs are independent, so n is the number of runs with a value
  (a run's own samples are correlated and are not counted);
* a proportion: Wilson's score interval, with the binomial SE sqrt(p (1 - p) / n) beside it
  (Wilson stays inside [0, 1] and is not degenerate at p = 0 or 1);
* a spread (std over runs, ddof 1): +- 1.96 SE with SE = s / sqrt(2 (n - 1)), the normal
  approximation of the sampling error of a standard deviation.

Paired differences ``law - baseline`` (the baseline is the first law of the config) use
:func:`sdc_guidance.analysis.observation_loss.paired_difference` on the per-run values: the
laws saw the same noise run by run (:mod:`.tasks`), so the difference is far more precise
than the two intervals suggest.  A spread has no per-run values to pair: its difference is
that of the two values, with SE sqrt(SE_a^2 + SE_b^2) (conservative under positive
correlation).
"""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from sdc_guidance.app import strict_json
from sdc_guidance.analysis.observation_loss import paired_difference
from sdc_guidance.app.campaign.config import Campaign
from sdc_guidance.app.campaign.store import ChunkStore
from sdc_guidance.app.campaign.tasks import expand

Z95 = 1.959963984540054


def estimate(values: np.ndarray, kind: str) -> dict:
    """Value, standard error, 95 % interval and run count of one metric over runs."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return {'value': math.nan, 'se': math.nan, 'ci_low': math.nan, 'ci_high': math.nan,
                'runs': 0}
    value = float(v.mean())
    if kind == 'proportion':
        se = math.sqrt(value * (1.0 - value) / n)
        centre = (value + Z95 ** 2 / (2 * n)) / (1 + Z95 ** 2 / n)
        half = Z95 / (1 + Z95 ** 2 / n) * math.sqrt(value * (1 - value) / n
                                                   + Z95 ** 2 / (4 * n * n))
        low, high = centre - half, centre + half
    elif kind == 'spread':
        value = float(v.std(ddof=1)) if n > 1 else math.nan
        se = value / math.sqrt(2 * (n - 1)) if n > 1 else math.nan
        low, high = value - Z95 * se, value + Z95 * se
    else:
        se = float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        low, high = value - Z95 * se, value + Z95 * se
    return {'value': value, 'se': se, 'ci_low': float(low), 'ci_high': float(high), 'runs': n}


def aggregate(campaign: Campaign, store: ChunkStore) -> dict:
    """Metrics and paired differences of every point and law (see the module docstring).

    Raises
    ------
    RuntimeError
        If a chunk of the campaign is not in the store.
    """
    _, chunks = expand(campaign)
    raw: dict = {}
    for task in chunks:
        arrays = store.read(task)
        if arrays is None:
            raise RuntimeError(f'chunk {task.key} (point {task.point_index}, law {task.law}, '
                               f'chunk {task.chunk}) is missing from {store.directory}')
        slot = raw.setdefault((task.point_index, task.law), {})
        for name, value in arrays.items():
            slot.setdefault(name, []).append(value)
    scenario = campaign.scenario
    rows, differences, per_run = [], [], {}
    for index, point in enumerate(campaign.points):
        swept = {k: point[k] for k in campaign.swept}
        for law in campaign.laws:
            arrays = {k: np.concatenate(v) for k, v in raw[(index, law)].items()}
            values = scenario.per_run(arrays, point, campaign.duration)
            per_run[(index, law)] = values
            rows.append({'point': index, 'parameters': swept, 'law': law,
                         'metrics': {m.name: estimate(values[m.values], m.kind)
                                     for m in scenario.metrics}})
        base = campaign.laws[0]
        for law in campaign.laws[1:]:
            entry = {'point': index, 'parameters': swept, 'law': law, 'baseline': base,
                     'metrics': {}}
            estimates = {r['law']: r['metrics'] for r in rows if r['point'] == index}
            for m in scenario.metrics:
                a, b = per_run[(index, law)][m.values], per_run[(index, base)][m.values]
                both = int(np.sum(np.isfinite(a) & np.isfinite(b)))
                if m.kind == 'spread':
                    ea, eb = estimates[law][m.name], estimates[base][m.name]
                    mean, se = ea['value'] - eb['value'], math.hypot(ea['se'], eb['se'])
                elif both > 1:
                    mean, se = paired_difference(a, b)
                else:
                    mean, se = math.nan, math.nan
                entry['metrics'][m.name] = {'difference': mean, 'se': se, 'runs': both}
            differences.append(entry)
    return {'campaign': campaign.describe(),
            'metrics': [{'name': m.name, 'kind': m.kind, 'unit': m.unit, 'label': m.label,
                         'values': m.values} for m in scenario.metrics],
            'results': rows, 'differences': differences, 'per_run': per_run}


def write_results(result: dict, folder: str) -> list[str]:
    """``results.csv``/``.json`` (metrics), ``differences.csv`` and ``runs.csv`` (every
    run's metric values) into ``folder``; returns the paths."""
    swept = result['campaign']['swept']
    metrics = [m['name'] for m in result['metrics']]
    # runs.csv: one column per distinct per-run series (a spread reads its mean's values)
    series = list(dict.fromkeys(m['values'] for m in result['metrics']))
    paths = []
    path = os.path.join(folder, 'results.csv')
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['point', *swept, 'law', 'metric', 'value', 'se', 'ci_low', 'ci_high',
                    'runs'])
        for row in result['results']:
            for name in metrics:
                e = row['metrics'][name]
                w.writerow([row['point'], *(row['parameters'][k] for k in swept), row['law'],
                            name, *(repr(e[k]) for k in ('value', 'se', 'ci_low', 'ci_high')),
                            e['runs']])
    paths.append(path)
    path = os.path.join(folder, 'differences.csv')
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['point', *swept, 'law', 'baseline', 'metric', 'difference', 'se', 'runs'])
        for row in result['differences']:
            for name in metrics:
                e = row['metrics'][name]
                w.writerow([row['point'], *(row['parameters'][k] for k in swept), row['law'],
                            row['baseline'], name, repr(e['difference']), repr(e['se']),
                            e['runs']])
    paths.append(path)
    path = os.path.join(folder, 'runs.csv')
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['point', 'law', 'run', *series])
        for (index, law), values in result['per_run'].items():
            columns = [values[m] for m in series]
            for run in range(len(columns[0])):
                w.writerow([index, law, run, *(repr(float(c[run])) for c in columns)])
    paths.append(path)
    path = os.path.join(folder, 'results.json')
    strict_json.dump({k: v for k, v in result.items() if k != 'per_run'}, path, indent=1)
    paths.append(path)
    return paths
