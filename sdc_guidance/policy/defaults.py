"""The tracking table the package ships, so the demo and `ros2 run` need no user step."""
from __future__ import annotations

import os
from importlib import resources

from sdc_guidance.models.tracking import TrackingParameters, tracking_problem
from sdc_guidance.policy.solve import compute_table
from sdc_guidance.policy.table import PolicyTable

#: Parameters of the shipped table: the seed's §4.3.2 case, epsilon = 0.
DEFAULT_TRACKING = TrackingParameters()
DEFAULT_TRACKING_FILE = 'tracking_default.npz'


def default_tracking_table_path() -> str:
    """Path of the table installed with the package."""
    return str(resources.files('sdc_guidance') / 'data' / DEFAULT_TRACKING_FILE)


def load_default_tracking_table() -> tuple[PolicyTable, str]:
    """The shipped table and its path; if it is missing from this install, solve it (about a
    second) and cache it under ``$XDG_CACHE_HOME/sdc_guidance``."""
    path = default_tracking_table_path()
    if os.path.isfile(path):
        return PolicyTable.load(path), path
    cache = os.path.join(os.environ.get('XDG_CACHE_HOME', os.path.expanduser('~/.cache')),
                         'sdc_guidance', DEFAULT_TRACKING_FILE)
    if os.path.isfile(cache):
        return PolicyTable.load(cache), cache
    table = compute_table(tracking_problem(DEFAULT_TRACKING))
    return table, table.save(cache)
