"""Process entry point shared by the nodes: init, build, spin, clean shutdown, exit code."""
from __future__ import annotations

import sys
from typing import Callable, Optional

import rclpy
from rclpy.executors import ExternalShutdownException

from sdc_guidance.nodes.parameters import ParameterError

#: Exit code of a node stopped at start-up by an invalid parameter.
EXIT_BAD_PARAMETER = 2


def run_node(factory: Callable[[], rclpy.node.Node], args: Optional[list] = None,
             spin: Optional[Callable[[rclpy.node.Node], None]] = None) -> int:
    """Create the node and spin it until shutdown (SIGINT/SIGTERM).

    A :class:`ParameterError` at construction stops the process with a message naming the
    parameter and exit code 2.  ``spin`` replaces ``rclpy.spin`` for nodes that drive their own
    loop (the lockstep simulator); returning from it ends the process normally.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        (spin or rclpy.spin)(node)
    except ParameterError as exc:
        print(f'[FATAL] {exc}', file=sys.stderr)
        code = EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            report = getattr(node, 'shutdown_report', None)
            if report is not None:
                # rosout may already be gone during shutdown: print as well
                print(f'[{node.get_name()}] {report()}', flush=True)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
