"""ament_python build of sdc_guidance: `colcon build` on a ROS 2 install, or `pip install` in a
venv."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'sdc_guidance'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, PACKAGE + '.*']),
    package_data={PACKAGE: ['data/*.npz']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/config/campaigns', glob('config/campaigns/*.yaml')),
        ('share/' + PACKAGE + '/config/vehicles', glob('config/vehicles/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='sdc_guidance maintainers',
    maintainer_email='sdc-guidance@example.com',
    description='Uncertainty-anticipating stochastic optimal feedback guidance (ROS 2 Jazzy).',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'simulator = sdc_guidance.nodes.entry:simulator',
            'tracker = sdc_guidance.nodes.entry:tracker',
            'recorder = sdc_guidance.nodes.entry:recorder',
            'replay = sdc_guidance.nodes.entry:replay',
            'self_trigger = sdc_guidance.nodes.entry:self_trigger',
            'sampled_plant = sdc_guidance.nodes.entry:sampled_plant',
            'formation_agent = sdc_guidance.nodes.entry:formation_agent',
            'team_simulator = sdc_guidance.nodes.entry:team_simulator',
            'wind_guidance = sdc_guidance.nodes.entry:wind_guidance',
            'sdc-guidance = sdc_guidance.app.cli:main',
        ],
    },
)
