"""Shared fixtures: every test session gets its own ROS domain, discovery kept on localhost."""
import os

import pytest

# Set before any test imports rclpy: rmw reads these when a context is created.
os.environ['ROS_DOMAIN_ID'] = str(120 + os.getpid() % 100)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture(scope='session')
def ros_domain_env():
    """Environment for node subprocesses: same isolated domain as this test session."""
    return dict(os.environ)
