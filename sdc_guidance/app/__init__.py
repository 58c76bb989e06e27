"""The application layer: the ``sdc-guidance`` CLI, the demos and their runner, campaigns, plots.

Everything here drives the ROS-free numerics and the nodes; nothing below ``sdc_guidance``
outside this subpackage imports from it.
"""
