"""Uncertainty-anticipating stochastic optimal feedback guidance for ROS 2.

The numerical core (``models``, ``mca``, ``policy``, ``laws``, ``sim``) never imports rclpy;
``nodes`` holds the thin rclpy adapters and ``bag`` the MCAP recording.
"""
__version__ = '0.1.0'
