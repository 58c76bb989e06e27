"""Wind-guidance feedback laws behind one interface: policy tables and the analytic laws.

A law maps the relative state to the normalised control u in [-1, 1] (turn rate
u v / rho_min) and, where it knows one, to the time-to-go:

* :class:`TableWindLaw` -- a ``wind_w1`` (r, phi) or ``wind_w2`` (r, phi, gamma) policy table;
  its value is the expected time to reach the target disc, s.
* :class:`AnalyticWindLaw` -- GPP, OPP (model W1 state) or GPN, OPN (model W2 state) of
  :mod:`sdc_guidance.laws.dubins`; OPP's time-to-go is T_DV.

States are arrays of shape (ndim, ...) in the table's axis order: r in m, angles in rad (the
the dissertation's phi = theta - atan2(y, x) + pi, gamma = theta - theta_w; any range, they are
wrapped).
No ROS here: a node converts odometry with
:func:`sdc_guidance.models.wind.relative_state` and calls :meth:`command`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from sdc_guidance.laws import dubins
from sdc_guidance.mca.interpolation import METHODS, interpolate
from sdc_guidance.models.wind import CHECKED_PARAMETERS
from sdc_guidance.policy.table import PolicyTable, PolicyTableError

#: State dimension of each wind model.
STATE_NAMES = {'wind_w1': ('r', 'phi'), 'wind_w2': ('r', 'phi', 'gamma')}
#: The analytic law used beyond r_max (far from the target pure pursuit is optimal).
FAR_LAW = {'wind_w1': 'gpp', 'wind_w2': 'gpn'}
ANALYTIC = {'gpp': 'wind_w1', 'opp': 'wind_w1', 'gpn': 'wind_w2', 'opn': 'wind_w2'}


def _as_state(state, ndim: int) -> np.ndarray:
    state = np.asarray(state, dtype=float)
    if state.shape[0] != ndim:
        raise ValueError(f'state must have {ndim} rows, got shape {state.shape}')
    return state


@dataclass
class AnalyticWindLaw:
    """GPP / OPP / GPN / OPN as a law.

    Parameters
    ----------
    name : {'gpp', 'opp', 'gpn', 'opn'}
    speed, min_turn_radius : float
        v (m/s), rho_min (m).
    wind_speed : float
        v_w (m/s), used by GPN and OPN.
    """

    name: str
    speed: float = 1.0
    min_turn_radius: float = 1.0
    wind_speed: float = 0.5

    def __post_init__(self) -> None:
        if self.name not in ANALYTIC:
            raise ValueError(f'analytic wind law must be one of {sorted(ANALYTIC)}, '
                             f'got {self.name!r}')
        self.model = ANALYTIC[self.name]
        self.ndim = len(STATE_NAMES[self.model])

    @property
    def max_turn_rate(self) -> float:
        return self.speed / self.min_turn_radius

    def command(self, state) -> np.ndarray:
        """u in {-1, 0, 1} at ``state`` (ndim, ...)."""
        x = _as_state(state, self.ndim)
        if self.name == 'gpp':
            return dubins.gpp_control(x[1])
        if self.name == 'opp':
            return dubins.opp_control(x[0], x[1], self.min_turn_radius)
        if self.name == 'gpn':
            return dubins.gpn_control(x[1], x[2], self.speed, self.wind_speed)
        return dubins.opn_control(x[0], x[1], x[2], self.speed, self.min_turn_radius,
                                  self.wind_speed)

    def turn_rate(self, state) -> np.ndarray:
        """Commanded turn rate u v / rho_min, rad/s."""
        return self.command(state) * self.max_turn_rate

    def time_to_go(self, state) -> np.ndarray:
        """T_DV (still air, to the point target) for OPP; NaN for the others, s."""
        x = _as_state(state, self.ndim)
        if self.name == 'opp':
            return dubins.markov_dubins_time(x[0], x[1], self.speed, self.min_turn_radius)
        return np.full(x.shape[1:], np.nan)


@dataclass
class TableWindLaw:
    """u(x) and expected time-to-go from a ``wind_w1`` or ``wind_w2`` policy table.

    Parameters
    ----------
    table : PolicyTable
    interpolation : {'nearest', 'linear'}
        Nearest cell (the dissertation's piecewise-constant law; keeps the bang-bang structure) or
        multilinear (smooths the switching curves into short ramps).  The time-to-go is
        always multilinear.
    expected : mapping, optional
        Parameters the user runs with (e.g. a node's ``speed``, ``wind_intensity``); the table is
        refused (:class:`PolicyTableError`) if any differs.

    Notes
    -----
    Below the first solved ring (delta < r < delta + Delta r) the control of that ring is used
    (the target ring itself holds no control); inside the target disc u = 0 and the time-to-go
    is 0.  Beyond r_max the far law (GPP or GPN) steers and the time-to-go is extended by the
    straight-line closing time (r - r_max) / (v - v_w).
    """

    table: PolicyTable
    interpolation: str = 'nearest'
    expected: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.interpolation not in METHODS:
            raise ValueError(f'interpolation must be one of {METHODS}, got {self.interpolation!r}')
        self.model = self.table.problem
        if self.model not in STATE_NAMES:
            raise PolicyTableError(f'not a wind policy table: problem {self.model!r}')
        if self.table.grid.names != STATE_NAMES[self.model]:
            raise PolicyTableError(f'{self.model} table needs axes {STATE_NAMES[self.model]}, '
                                   f'got {self.table.grid.names}')
        missing = [k for k in CHECKED_PARAMETERS[self.model] if k not in self.table.parameters]
        if missing:
            raise PolicyTableError(f'{self.model} table lacks parameters {missing}')
        if self.expected:
            self.table.check_parameters(self.expected)
        self.ndim = self.table.grid.ndim
        p = self.table.parameters
        self.speed = float(p['speed'])
        self.min_turn_radius = float(p['min_turn_radius'])
        self.wind_speed = float(p.get('wind_speed', 0.0))
        self.target_radius = float(p['target_radius'])
        r_axis = self.table.grid.axes[0]
        self.r_max = r_axis.upper
        self.r_first = r_axis.points[1]          # first solved ring
        control = np.array(self.table.control, dtype=float)
        control[0] = control[1]                  # the target ring holds no control
        if not np.all(np.isfinite(control)):
            raise PolicyTableError(f'{self.model} table has undefined controls off the target')
        self._control = control
        # nearest-cell lookup without the generic interpolator's per-axis bookkeeping: this is
        # the Monte Carlo hot path (one call per step for every run)
        axes = self.table.grid.axes
        self._flat_control = control.ravel()
        self._lower = np.array([a.lower for a in axes])
        self._inverse_step = np.array([1.0 / a.spacing for a in axes])
        self._sizes = np.array([a.n for a in axes])
        self._strides = np.array([int(np.prod(self._sizes[i + 1:])) for i in range(len(axes))])
        self._far = AnalyticWindLaw(FAR_LAW[self.model], self.speed, self.min_turn_radius,
                                    self.wind_speed)

    @property
    def max_turn_rate(self) -> float:
        return self.speed / self.min_turn_radius

    def command(self, state) -> np.ndarray:
        """u in [-1, 1] at ``state`` (ndim, ...)."""
        x = _as_state(state, self.ndim)
        r = x[0]
        if self.interpolation == 'nearest':
            u = self._nearest(x)
        else:
            lookup = np.concatenate([np.clip(r, self.r_first, self.r_max)[None], x[1:]])
            u = interpolate(self.table.grid, self._control, lookup, self.interpolation)
        far = r > self.r_max
        if np.any(far):
            u = np.where(far, self._far.command(x), u)
        return np.where(r <= self.target_radius, 0.0, u)

    def _nearest(self, x: np.ndarray) -> np.ndarray:
        """Control of the nearest cell (r clamped to the solved rings, angles wrapped)."""
        flat = np.zeros(x.shape[1:], dtype=np.int64)
        for axis in range(self.ndim):
            i = np.rint((x[axis] - self._lower[axis]) * self._inverse_step[axis]).astype(np.int64)
            if axis == 0:
                i = np.minimum(np.maximum(i, 1), self._sizes[0] - 1)
            else:
                i %= self._sizes[axis]
            flat += i * self._strides[axis]
        return self._flat_control[flat]

    def turn_rate(self, state) -> np.ndarray:
        """Commanded turn rate u v / rho_min, rad/s."""
        return self.command(state) * self.max_turn_rate

    def time_to_go(self, state) -> np.ndarray:
        """Expected time to reach the target disc, s (the table's value)."""
        x = _as_state(state, self.ndim)
        r = x[0]
        lookup = np.concatenate([np.clip(r, self.target_radius, self.r_max)[None], x[1:]])
        value = interpolate(self.table.grid, self.table.value, lookup, 'linear')
        beyond = np.maximum(r - self.r_max, 0.0) / (self.speed - self.wind_speed)
        return np.where(r <= self.target_radius, 0.0, value + beyond)


def load_wind_law(path: str, interpolation: str = 'nearest',
                  expected: Mapping[str, float] | None = None) -> TableWindLaw:
    """Load a wind policy table and wrap it as a law (refusing mismatching parameters)."""
    return TableWindLaw(PolicyTable.load(path), interpolation, dict(expected or {}))


def make_law(spec: str, table: PolicyTable | None = None, **parameters):
    """A law from a short name: ``'table'`` (needs ``table``) or an analytic law name."""
    if spec == 'table':
        if table is None:
            raise ValueError("law 'table' needs a policy table")
        return TableWindLaw(table, parameters.pop('interpolation', 'nearest'))
    return AnalyticWindLaw(spec, **parameters)


def initial_law(parameters) -> AnalyticWindLaw:
    """The deterministic-model law that seeds the solve: OPP for W1, OPN for W2 (both proper
    starts away from measure-zero sets; :func:`~sdc_guidance.mca.first_exit.proper_policy`
    repairs the rest)."""
    from sdc_guidance.models.wind import WindW1Parameters
    if isinstance(parameters, WindW1Parameters):
        return AnalyticWindLaw('opp', parameters.speed, parameters.min_turn_radius, 0.0)
    return AnalyticWindLaw('opn', parameters.speed, parameters.min_turn_radius,
                           parameters.wind_speed)


def compute_wind_table(parameters, tolerance: float = 1e-6, coarse_levels: int = 2,
                       evaluation: str = 'auto', progress=None,
                       level_progress=None) -> PolicyTable:
    """Solve the W1 or W2 problem of ``parameters`` and package it as a policy table.

    Raises
    ------
    sdc_guidance.mca.solver.ConvergenceError
        If the Bellman residual does not reach ``tolerance``: no table from a bad solve.
    """
    from sdc_guidance.mca.first_exit import solve_first_exit
    from sdc_guidance.models.wind import wind_problem

    problem = wind_problem(parameters)
    seed = initial_law(parameters)
    _, solution = solve_first_exit(problem, seed.command, tolerance=tolerance,
                                   coarse_levels=coarse_levels, evaluation=evaluation,
                                   progress=progress, level_progress=level_progress)
    report = solution.report()
    report.update(tolerance=float(tolerance), discount=0.0, initial_policy=seed.name,
                  value='expected time to reach the target disc [s]',
                  control='normalised turn rate u in [-1, 1]; turn rate = u v / rho_min')
    return PolicyTable(grid=problem.grid, control=solution.control, value=solution.value,
                       control_set=problem.controls, problem=problem.name,
                       parameters=dict(problem.parameters), solver=report)


# ---- shipped tables -----------------------------------------------------------------------------
# : Parameters of the shipped tables: the dissertation's cases (W1 sigma_W = 0.1, W2) at the
# dissertation's grids.
def default_wind_parameters(model: str):
    """WindW1Parameters() for ``'wind_w1'``, WindW2Parameters() for ``'wind_w2'``."""
    from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
    if model == 'wind_w1':
        return WindW1Parameters()
    if model == 'wind_w2':
        return WindW2Parameters()
    raise ValueError(f"model must be 'wind_w1' or 'wind_w2', got {model!r}")


DEFAULT_WIND_FILES = {'wind_w1': 'wind_w1_default.npz', 'wind_w2': 'wind_w2_default.npz'}


def default_wind_table_path(model: str) -> str:
    """Path of the shipped table of ``model`` ('wind_w1' or 'wind_w2')."""
    from importlib import resources
    default_wind_parameters(model)        # validates the name
    return str(resources.files('sdc_guidance') / 'data' / DEFAULT_WIND_FILES[model])


def load_default_wind_table(model: str) -> tuple[PolicyTable, str]:
    """The shipped table and its path; if this install lacks it, solve it (W1 about 5 s, W2
    about 30 s) into the table store (:mod:`sdc_guidance.policy.store`)."""
    from sdc_guidance.policy.store import TableStore
    return TableStore().get(default_wind_parameters(model))
