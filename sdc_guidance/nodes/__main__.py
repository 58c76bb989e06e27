"""``python -m sdc_guidance.nodes NODE [--ros-args ...]``: run a node as
``ros2 run sdc_guidance NODE`` does (:mod:`sdc_guidance.nodes.entry`; the app launcher starts
nodes so)."""
import sys

from sdc_guidance.nodes.entry import main

if __name__ == '__main__':
    sys.exit(main())
