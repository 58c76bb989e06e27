"""The numerical core must run without ROS: import it with rclpy made unimportable."""
import subprocess
import sys

CORE = ['sdc_guidance.trigger.analytic', 'sdc_guidance.trigger.solver',
        'sdc_guidance.trigger.simulation', 'sdc_guidance.trigger.table_rule',
        'sdc_guidance.trigger.schedule', 'sdc_guidance.trigger.examples',
        'sdc_guidance.trigger.figures', 'sdc_guidance.trigger.run',
        'sdc_guidance.mca.solver', 'sdc_guidance.models.tracking', 'sdc_guidance.policy.table',
        'sdc_guidance.policy.tracking_law', 'sdc_guidance.policy.defaults',
        'sdc_guidance.laws.fallback', 'sdc_guidance.mca.exits', 'sdc_guidance.mca.hybrid',
        'sdc_guidance.mca.jumps', 'sdc_guidance.models.observation_loss',
        'sdc_guidance.analysis.observation_loss', 'sdc_guidance.policy.solve',
        'sdc_guidance.sim.tracking_run', 'sdc_guidance.sim.world', 'sdc_guidance.analysis.tracking',
        'sdc_guidance.analysis.bag_series', 'sdc_guidance.bag.writer', 'sdc_guidance.bag.reader',
        'sdc_guidance.input_gate', 'sdc_guidance.contract', 'sdc_guidance.plots',
        'sdc_guidance.bag.player', 'sdc_guidance.analysis.bag_metrics', 'sdc_guidance.rerun',
        'sdc_guidance.models.team', 'sdc_guidance.laws.flocking', 'sdc_guidance.smoothing.urts',
        'sdc_guidance.smoothing.reference', 'sdc_guidance.smoothing.path_integral',
        'sdc_guidance.sim.team_run', 'sdc_guidance.analysis.formation',
        'sdc_guidance.models.wind', 'sdc_guidance.laws.dubins', 'sdc_guidance.mca.first_exit',
        'sdc_guidance.policy.wind_law', 'sdc_guidance.sim.wind_run', 'sdc_guidance.plots_wind',
        'sdc_guidance.strict_json', 'sdc_guidance.bag_checks', 'sdc_guidance.jit']


def test_core_imports_without_rclpy():
    code = ('import sys\n'
            "for name in ('rclpy', 'rclpy.node'):\n"
            '    sys.modules[name] = None  # any import of it now raises ImportError\n'
            + ''.join(f'import {m}\n' for m in CORE))
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
