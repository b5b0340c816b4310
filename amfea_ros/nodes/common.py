"""What every node process shares: rclpy start-up with our own signal handling, and a clean spin loop.

rclpy's default SIGINT handler can miss a signal while blocked in rcl_wait (seen with processes started in the
background). Nodes here install their own SIGINT/SIGTERM handlers that only set a flag, and spin in short
``spin_once`` slices, so a stop request is seen within one slice.
"""

from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.signals import SignalHandlerOptions


class Stopper:
    def __init__(self) -> None:
        self.requested = False
        signal.signal(signal.SIGINT, self._handle)
        signal.signal(signal.SIGTERM, self._handle)

    def _handle(self, signum, frame) -> None:
        self.requested = True


def run_node(make_node, argv: list[str] | None = None, *, slice_s: float = 0.05) -> int:
    """Start rclpy, build the node, spin until it finishes or a signal arrives; returns the exit code."""
    argv = sys.argv if argv is None else argv
    stopper = Stopper()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        node = make_node()
        while rclpy.ok() and not stopper.requested and not getattr(node, "finished", False):
            # A node with work in hand only polls; an idle one waits up to one slice for events.
            rclpy.spin_once(node, timeout_sec=0.0 if getattr(node, "busy", False) else slice_s)
            step = getattr(node, "step", None)
            if step is not None:
                step()
        code = int(getattr(node, "exit_code", 0))
    except KeyboardInterrupt:
        code = 130
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
