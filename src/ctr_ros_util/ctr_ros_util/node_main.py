"""The life cycle of a node's ``main``: init, spin, and the ways out of it."""

from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ctr_core.interrupts import interrupted
from ctr_core.parameters import ParameterError


def run_node(make_node: Callable[[], Node], executable: str,
             args: list[str] | None = None) -> None:
    """Create the node and spin it until Ctrl-C or an external shutdown.

    A bad parameter at start-up is one line ``EXECUTABLE: error: ...`` on stderr and exit
    status 2, as a command-line tool's usage error. An error once the context is shut down
    (Ctrl-C or SIGTERM racing a timer callback that publishes) is part of the shutdown;
    anything else propagates.

    :param make_node: the node's constructor (it reads and checks its parameters)
    :param executable: the name the error line starts with
    :param args: ROS arguments (``None``: ``sys.argv``)
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (ParameterError, ParameterException) as error:
        print(f"{executable}: error: {error}", file=sys.stderr)
        sys.exit(2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # Ctrl-C, also while starting up
    except SystemError as error:  # Ctrl-C inside a compiled (numba) call arrives as this
        if not interrupted(error) and rclpy.ok():
            raise
    except Exception:
        # rclpy's signal handler shuts the context down first; a callback already running
        # then fails on its publisher ("publisher's context is invalid").
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
