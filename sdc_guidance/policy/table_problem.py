"""The problem a node's parameters ask a policy table for.

A node runs a *base* table (its ``policy_table``: the shipped table, a built-in one or a
file) and parameters that *identify* a table (the tracker's speed, standoff distance,
turn-rate bound, the target's noise and the loss model; wind_guidance's vehicle and wind
statistics).  When they differ from what the base table was solved for, the node re-solves
the base table's problem for them (:mod:`sdc_guidance.nodes.table_resolve`); this module
says which problem that is, and whether a table already answers it.

Tracking (dissertation §4.2), from the base problem's parameters:

* ``speed``, ``nominal_distance`` and ``target_noise`` as asked;
* ``r_min = speed / max_turn_rate``: the turn-rate bound is u_max = v / r_min (§4.2), so the
  vehicle's smallest circle is the inner edge of the domain;
* ``r_max = max(base r_max, d + (base r_max - base d))``: the domain keeps at least the base
  table's margin beyond the standoff circle (40 m for the shipped table);
* the radial spacing of the base grid (0.5 m shipped), its angles, controls, cost and
  discount;
* ``loss_rate`` > 0 asks for the observation-loss problem (§4.3.1) with ``recovery_rate``;
  0 for the continuous-observation one.  From a base of the other kind the grid is the
  package's own for that kind (:data:`~sdc_guidance.policy.defaults.DEFAULT_TRACKING`,
  :data:`~sdc_guidance.policy.defaults.LOSS_TRACKING` and the built-in tables' clock), so
  the shipped table with ``loss_rate`` 0.01 and ``recovery_rate`` 0.1 asks for exactly the
  built-in ``observation_loss_0.01_0.1``.

With the base table's own values the problem is the base table's, so the shipped table is
never re-solved for the values it was solved for.

Wind (dissertation ch. 5): the base table's W1 or W2 problem with ``speed``,
``min_turn_radius``, ``target_radius`` and the wind's statistics as asked.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping, Optional

from sdc_guidance.errors import ParameterError
from sdc_guidance.models.observation_loss import PROBLEM_NAME as OBSERVATION_LOSS_PROBLEM
from sdc_guidance.models.observation_loss import ObservationLossParameters
from sdc_guidance.models.tracking import TrackingParameters

__all__ = ['TRACKING_IDENTIFIED', 'WIND_IDENTIFIED', 'identified_values', 'same_values',
           'tracking_problem_for', 'wind_problem_for']

#: The tracker's parameters that identify its table, in the order reasons name them.
TRACKING_IDENTIFIED = ('speed', 'nominal_distance', 'max_turn_rate', 'target_noise',
                       'loss_rate', 'recovery_rate')
#: wind_guidance's, per table model.
WIND_IDENTIFIED = {'wind_w1': ('speed', 'min_turn_radius', 'target_radius', 'wind_intensity'),
                   'wind_w2': ('speed', 'min_turn_radius', 'target_radius', 'wind_speed',
                               'direction_intensity')}


def identified_values(problem: str, parameters: Mapping) -> dict:
    """The identifying parameters a table of ``problem`` with physical ``parameters`` was
    solved for (a tracking table: ``loss_rate`` 0, and no ``recovery_rate``, for continuous
    observation); missing ones are left out."""
    if problem in WIND_IDENTIFIED:
        names = WIND_IDENTIFIED[problem]
    else:
        names = TRACKING_IDENTIFIED
    values = {k: float(parameters[k]) for k in names if k in parameters}
    if problem == 'tracking':
        values['loss_rate'] = 0.0
        values.pop('recovery_rate', None)
    return values


def same_values(a: Mapping, b: Mapping, names, rtol: float = 1e-6) -> bool:
    """Whether ``a`` and ``b`` agree on ``names`` (as a table check does: relative ``rtol``)."""
    for name in names:
        x, y = a.get(name), b.get(name)
        if x is None or y is None:
            if x is not y:
                return False
        elif not math.isclose(float(x), float(y), rel_tol=rtol, abs_tol=0.0):
            return False
    return True


def _fields(cls, values: Mapping) -> dict:
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in values.items() if k in names}


def tracking_problem_for(base_problem: str, base: Mapping, values: Mapping
                         ) -> TrackingParameters | ObservationLossParameters:
    """The tracking problem of the base table (its ``problem`` and physical parameters
    ``base``) solved for the tracker's ``values`` (:data:`TRACKING_IDENTIFIED`).

    Raises
    ------
    ParameterError
        Naming the parameter no table can be solved for (a standoff circle inside the
        vehicle's smallest turn, a loss table with a still target, ...), or the base table
        when it lacks the parameters to re-solve it.
    """
    from sdc_guidance.policy.defaults import BUILTIN_LOSS_TABLES, DEFAULT_TRACKING

    loss = values['loss_rate'] > 0
    same_kind = (base_problem == OBSERVATION_LOSS_PROBLEM) == loss
    if same_kind:
        try:
            grid = TrackingParameters(**_fields(TrackingParameters, base))
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"parameter 'policy_table': its table lacks what a re-solve "
                                 f'needs ({exc})') from exc
    else:
        builtin = next(iter(BUILTIN_LOSS_TABLES.values()))
        grid = builtin.tracking if loss else DEFAULT_TRACKING
    speed, distance = values['speed'], values['nominal_distance']
    r_min = speed / values['max_turn_rate']
    # the base's own vehicle keeps the base's domain (and so its table)
    if same_kind and math.isclose(r_min, grid.r_min, rel_tol=1e-9):
        r_min = grid.r_min
    spacing = (grid.r_max - grid.r_min) / (grid.n_r - 1)
    r_max = max(grid.r_max, distance + (grid.r_max - grid.nominal_distance))
    if not r_min < distance:
        raise ParameterError(f"parameter 'nominal_distance': {distance:g} m is inside the "
                             f"vehicle's smallest turn, speed / max_turn_rate = {r_min:g} m; "
                             'no table can be solved for it')
    n_r = grid.n_r if (r_min, r_max) == (grid.r_min, grid.r_max) else \
        max(3, int(round((r_max - r_min) / spacing)) + 1)
    try:
        tracking = dataclasses.replace(grid, speed=speed, nominal_distance=distance,
                                       target_noise=values['target_noise'], r_min=r_min,
                                       r_max=r_max, n_r=n_r)
    except ValueError as exc:
        raise ParameterError(f"parameter 'target_noise': {exc}") from exc
    if not loss:
        return tracking
    own = _fields(ObservationLossParameters, base) if same_kind else \
        {'tau_max': builtin.tau_max, 'tau_step': builtin.tau_step}
    own.pop('tracking', None)
    own.update(loss_rate=values['loss_rate'], recovery_rate=values['recovery_rate'])
    try:
        return ObservationLossParameters(tracking=tracking, **own)
    except ValueError as exc:
        name = 'target_noise' if 'target_noise' in str(exc) else 'recovery_rate'
        raise ParameterError(f"parameter '{name}': {exc}") from exc


def wind_problem_for(model: str, base: Mapping, values: Mapping):
    """The wind problem (``model`` 'wind_w1' or 'wind_w2') of the base table's physical
    parameters ``base`` solved for ``values`` (:data:`WIND_IDENTIFIED`).

    Raises
    ------
    ParameterError
        Naming what no table can be solved for (a wind as fast as the vehicle, ...).
    """
    from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
    cls = WindW1Parameters if model == 'wind_w1' else WindW2Parameters
    names = WIND_IDENTIFIED[model]
    try:
        return cls(**{**_fields(cls, base), **{k: values[k] for k in names}})
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"parameter '{_named(str(exc), names)}': no table can be "
                             f'solved for it: {exc}') from exc


def _named(message: str, names) -> str:
    """The parameter of ``names`` a check's ``message`` names first, as a whole word
    ('need 0 <= wind_speed < speed' names wind_speed); 'policy_table' if none."""
    import re
    found = [(m.start(), k) for k in names
             for m in [re.search(rf'\b{re.escape(k)}\b', message)] if m]
    return min(found)[1] if found else 'policy_table'


def base_problem(problem: str, parameters: Mapping) -> Optional[object]:
    """The parameter object of a table's own problem (None if its metadata lacks fields)."""
    values = identified_values(problem, parameters)
    try:
        if problem in WIND_IDENTIFIED:
            return wind_problem_for(problem, parameters, values)
        return tracking_problem_for(problem, parameters, {'recovery_rate': 0.0, **values})
    except ParameterError:
        return None
