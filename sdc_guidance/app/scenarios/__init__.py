"""The recorded demo kinds, one module each, by the ``kind`` of a scenario file.

Each module describes its kind as a :class:`~sdc_guidance.app.scenario.Scenario`
(``SCENARIO``): its nodes and their parameters, what is recorded, what its nodes published,
its summary and its picture.  :func:`sdc_guidance.app.scenario_run.run_scenario` runs any of
them.
"""
from __future__ import annotations

from sdc_guidance.app.scenario import Scenario
from sdc_guidance.app.scenarios import formation, self_trigger, tracking, wind

__all__ = ['SCENARIOS']

#: Every demo kind, by the ``kind`` of its scenario file.
SCENARIOS: dict[str, Scenario] = {
    scenario.kind: scenario for scenario in (tracking.SCENARIO, wind.SCENARIO,
                                             formation.SCENARIO, self_trigger.SCENARIO)}
