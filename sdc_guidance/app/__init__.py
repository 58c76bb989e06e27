"""The application layer: the ``sdc-guidance`` CLI, the demos and their runner, campaigns, plots.

Everything here drives the ROS-free numerics and the nodes; nothing below ``sdc_guidance``
outside this subpackage imports from it.  The nodes run as other processes, so no module here
imports rclpy at module level.  Where the app needs what a node declares (its parameter specs,
to check a ``--set`` or to report a run's parameters and units) it reads it through
:func:`sdc_guidance.app.node_specs.declared_specs`, on first need; the generator of
docs/parameters.md and ``sdc-guidance replay`` (the replay node in this process) are the only
other places that import node code (test/test_core_is_ros_free_app.py keeps it so).
"""
