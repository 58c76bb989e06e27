"""Campaign config: the YAML a user writes, checked whole before any task runs.

::

    scenario: wind-w1            # tracking | observation-loss | wind-w1 | wind-w2 |
                                 # formation | self-trigger
    laws: [table, gpp]           # the first is the baseline of the paired differences
    runs: 2000                   # runs per grid point and law
    chunk_runs: 250              # runs per task (one vectorised batch)
    duration: 10.0               # simulated s per run
    seed: 55                     # master seed of every random stream
    parameters:                  # fixed value, list, or range: the grid is their product
      wind_intensity: [0.1, 0.3, 0.5]
      initial_r: 1.0
      within: 10.0
      # range: {start: 0.1, stop: 2.0, num: 20} (both ends included) or {start, stop, step}
    zip:                         # optional: lists that advance together, not crossed
      - [loss_rate, recovery_rate]
    table_cache: ~/tables        # optional; default: the table store (policy/store.py)

Anything wrong (unknown key, scenario, parameter or law; an empty grid; a value of the wrong
type; zipped lists of different lengths) raises :class:`CampaignConfigError` with one line
that names it.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from dataclasses import dataclass
from typing import Any, Mapping

import yaml

from sdc_guidance.app.campaign.scenarios import SCENARIOS, Scenario
from sdc_guidance.errors import CampaignConfigError  # noqa: F401 (re-exported)

KEYS = ('scenario', 'laws', 'runs', 'chunk_runs', 'duration', 'seed', 'parameters', 'zip',
        'table_cache', 'title')


@dataclass(frozen=True)
class Campaign:
    """A checked campaign.

    Attributes
    ----------
    scenario : Scenario
    laws : tuple of str
    runs, chunk_runs : int
    duration : float
        s per run.
    seed : int
        Master seed.
    points : tuple of dict
        Every grid point: all of the scenario's parameters, defaults filled in.
    swept : tuple of str
        Names of the parameters that take more than one value.
    table_cache : str
        Directory of the solved tables, shared by campaigns.
    title : str
    """

    scenario: Scenario
    laws: tuple
    runs: int
    chunk_runs: int
    duration: float
    seed: int
    points: tuple
    swept: tuple
    table_cache: str
    title: str = ''

    @property
    def n_chunks(self) -> int:
        """Chunks per point and law."""
        return math.ceil(self.runs / self.chunk_runs)

    def chunk_sizes(self) -> list[int]:
        """Runs in each chunk of a point and law (the last may be smaller)."""
        return [min(self.chunk_runs, self.runs - k * self.chunk_runs)
                for k in range(self.n_chunks)]

    def describe(self) -> dict:
        """JSON-able summary (written beside the results)."""
        return {'scenario': self.scenario.name, 'laws': list(self.laws), 'runs': self.runs,
                'chunk_runs': self.chunk_runs, 'duration': self.duration, 'seed': self.seed,
                'swept': list(self.swept), 'points': [dict(p) for p in self.points],
                'table_cache': self.table_cache, 'title': self.title}


def point_key(point: Mapping[str, Any]) -> str:
    """Content hash of a grid point's parameters (hex): names its chunks and seeds its
    streams, so they do not depend on the point's position in the grid."""
    return hashlib.sha256(json.dumps(dict(point), sort_keys=True).encode()).hexdigest()


def default_table_cache() -> str:
    """The table store's directory (:func:`sdc_guidance.policy.store.store_directory`), which
    the nodes and ``sdc-guidance solve`` share."""
    from sdc_guidance.policy.store import store_directory
    return store_directory()


def load_campaign(path: str) -> Campaign:
    """Read and check the campaign config at ``path``.

    Raises
    ------
    CampaignConfigError
        Unreadable file or anything :func:`parse_campaign` refuses.
    """
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise CampaignConfigError(f'cannot read campaign config {path!r}: {exc.strerror}')
    except yaml.YAMLError as exc:
        raise CampaignConfigError(f'{path}: not valid YAML: {str(exc).splitlines()[0]}')
    return parse_campaign(data)


def parse_campaign(data: Any) -> Campaign:
    """Check a campaign config (already parsed YAML) and expand its grid.

    Raises
    ------
    CampaignConfigError
        With one line naming the problem.
    """
    if not isinstance(data, Mapping):
        raise CampaignConfigError('a campaign config must be a mapping (scenario, laws, ...)')
    unknown = [k for k in data if k not in KEYS]
    if unknown:
        raise CampaignConfigError(f'unknown key {unknown[0]!r}; known: {", ".join(KEYS)}')
    name = data.get('scenario')
    if name not in SCENARIOS:
        raise CampaignConfigError(f'unknown scenario {name!r}; choose one of '
                                  f'{", ".join(SCENARIOS)}')
    scenario = SCENARIOS[name]
    laws = data.get('laws', list(scenario.laws))
    if isinstance(laws, str):
        laws = [laws]
    if not isinstance(laws, list) or not laws:
        raise CampaignConfigError("'laws' must be a non-empty list")
    for law in laws:
        if law not in scenario.laws:
            raise CampaignConfigError(f'unknown law {law!r} for scenario {name}; choose from '
                                      f'{", ".join(scenario.laws)}')
    if len(set(laws)) != len(laws):
        raise CampaignConfigError("'laws' lists a law twice")
    runs = _positive_int(data, 'runs', 1000)
    chunk_runs = _positive_int(data, 'chunk_runs', min(runs, 250))
    duration = data.get('duration', scenario.duration)
    if not isinstance(duration, (int, float)) or isinstance(duration, bool) or not duration > 0:
        raise CampaignConfigError(f"'duration' must be a positive number of seconds, got "
                                  f'{duration!r}')
    seed = data.get('seed', 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise CampaignConfigError(f"'seed' must be a non-negative integer, got {seed!r}")
    points, swept = _expand(scenario, data.get('parameters') or {}, data.get('zip') or [])
    for point in points:         # every point and table must build before anything runs
        if scenario.check is not None:
            try:
                scenario.check(point)
            except (TypeError, ValueError) as exc:
                raise CampaignConfigError(str(exc))
        for law in laws:
            _check_table(scenario, law, point)
    cache = data.get('table_cache') or default_table_cache()
    return Campaign(scenario, tuple(laws), runs, chunk_runs, float(duration), seed,
                    tuple(points), tuple(swept), os.path.expanduser(str(cache)),
                    str(data.get('title', '')))


def _positive_int(data: Mapping, key: str, default: int) -> int:
    value = data.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise CampaignConfigError(f'{key!r} must be a positive integer, got {value!r}')
    return value


def _coerce(name: str, value: Any, default: Any) -> Any:
    """``value`` as the type of the parameter's default (an int where a float is due is
    fine, a string where a number is due is not)."""
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool) \
                and math.isfinite(value):
            return float(value)
    elif isinstance(default, str):
        if isinstance(value, str):
            return value
    raise CampaignConfigError(f'parameter {name!r} must be a {type(default).__name__}, got '
                              f'{value!r}')


def _values(name: str, spec: Any, default: Any) -> list:
    """The values of one parameter: a scalar, a list, or a range mapping."""
    if isinstance(spec, list):
        values = spec
    elif isinstance(spec, Mapping):
        keys = set(spec)
        if not keys <= {'start', 'stop', 'num', 'step'} or not {'start', 'stop'} <= keys \
                or len(keys & {'num', 'step'}) != 1:
            raise CampaignConfigError(f'parameter {name!r}: a range is {{start, stop, num}} or '
                                      f'{{start, stop, step}}, got {dict(spec)}')
        start, stop = (_coerce(name, spec[k], 0.0) for k in ('start', 'stop'))
        if 'num' in spec:
            num = spec['num']
            if not isinstance(num, int) or isinstance(num, bool) or num < 0:
                raise CampaignConfigError(f'parameter {name!r}: range num must be an integer '
                                          f'>= 0, got {num!r}')
            values = [float(v) for v in _linspace(start, stop, num)]
        else:
            step = _coerce(name, spec['step'], 0.0)
            if not step > 0:
                raise CampaignConfigError(f'parameter {name!r}: range step must be > 0')
            # both ends included; the 1e-9 keeps a stop that is a whole number of steps
            n = int(math.floor((stop - start) / step + 1e-9)) + 1 if stop >= start else 0
            values = [round(start + k * step, 12) for k in range(n)]
    else:
        values = [spec]
    if not values:
        raise CampaignConfigError(f'parameter {name!r}: empty grid (no values)')
    return [_coerce(name, v, default) for v in values]


def _linspace(start: float, stop: float, num: int) -> list:
    if num == 1:
        return [start]
    return [round(start + (stop - start) * k / (num - 1), 12) for k in range(num)]


def _expand(scenario: Scenario, parameters: Any, zipped: Any) -> tuple[list, list]:
    if not isinstance(parameters, Mapping):
        raise CampaignConfigError("'parameters' must be a mapping of name: value, list or "
                                  'range')
    known = scenario.parameters
    for name in parameters:
        if name not in known:
            raise CampaignConfigError(f'unknown parameter {name!r} for scenario '
                                      f'{scenario.name}; known: {", ".join(known)}')
    values = {name: _values(name, spec, known[name]) for name, spec in parameters.items()}
    if not isinstance(zipped, list) or not all(isinstance(g, list) for g in zipped):
        raise CampaignConfigError("'zip' must be a list of lists of parameter names")
    groups, grouped = [], set()
    for group in zipped:
        for name in group:
            if name not in values:
                raise CampaignConfigError(f'zip: parameter {name!r} is not given under '
                                          "'parameters'")
            if name in grouped:
                raise CampaignConfigError(f'zip: parameter {name!r} is in two groups')
            grouped.add(name)
        lengths = {len(values[n]) for n in group}
        if len(lengths) > 1:
            raise CampaignConfigError(f'zip: lists of {", ".join(group)} differ in length '
                                      f'({", ".join(str(len(values[n])) for n in group)})')
        groups.append([dict(zip(group, combo)) for combo in zip(*(values[n] for n in group))])
    for name, vals in values.items():
        if name not in grouped:
            groups.append([{name: v} for v in vals])
    points = []
    for combo in itertools.product(*groups):
        point = dict(known)
        for part in combo:
            point.update(part)
        points.append(point)
    swept = [n for n, v in values.items() if len(set(map(repr, v))) > 1]
    return points, swept


def _check_table(scenario: Scenario, law: str, point: Mapping) -> None:
    from sdc_guidance.app.campaign.tasks import table_grid
    spec = scenario.table(law, point)
    if spec is None:
        return
    try:
        table_grid(*spec)
    except (TypeError, ValueError) as exc:
        raise CampaignConfigError(f'parameters of the {spec[0]} table: {exc}')

