"""The environment the demo launch files give their nodes (separate processes in lockstep).

Imported by ``launch/*.launch.py`` only; ``launch`` is imported when called, so the module
stays importable without it.
"""
from __future__ import annotations

import os

__all__ = ['LOCKSTEP_VARIABLES', 'lockstep_environment_actions', 'lockstep_variables']


def lockstep_variables(config_dir: str) -> dict[str, str]:
    """What lockstep nodes in separate processes need, by environment variable: the shipped
    Fast DDS profile (``config/fastdds_lockstep.xml``: heartbeats every 50 ms, so a source's
    final wait for acknowledgements is short) and synchronous publication (a source's
    messages of one instant leave in call order).  As
    :func:`sdc_guidance.app.launcher.lockstep_environment` for the processes it starts."""
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': os.path.join(config_dir, 'fastdds_lockstep.xml'),
            'RMW_FASTRTPS_PUBLICATION_MODE': 'SYNCHRONOUS'}


#: The variables :func:`lockstep_environment_actions` sets.
LOCKSTEP_VARIABLES = tuple(lockstep_variables(''))


def lockstep_environment_actions(config_dir: str) -> list:
    """``SetEnvironmentVariable`` actions for :func:`lockstep_variables`, each keeping a value
    the user already set."""
    from launch.actions import SetEnvironmentVariable
    from launch.substitutions import EnvironmentVariable

    return [SetEnvironmentVariable(name, EnvironmentVariable(name, default_value=value))
            for name, value in lockstep_variables(config_dir).items()]
