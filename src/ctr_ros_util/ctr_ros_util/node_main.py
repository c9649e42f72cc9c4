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


def drop_half_built_rclpy_futures(previous: Callable) -> Callable:
    """A ``sys.unraisablehook`` that drops one report and passes every other to ``previous``.

    The one: Ctrl-C's KeyboardInterrupt can land inside ``rclpy.task.Task.__init__`` before
    ``Future.__init__`` has set ``_exception``; the half-built task's ``__del__`` then fails
    with an AttributeError that Python prints as "Exception ignored ... Traceback" while the
    node shuts down normally. That is the interrupted construction, not an error of the node.
    """

    def hook(unraisable) -> None:
        function = unraisable.object
        if (unraisable.exc_type is AttributeError
                and getattr(function, "__module__", None) == "rclpy.task"
                and getattr(function, "__name__", None) == "__del__"):
            return
        previous(unraisable)

    hook.drops_half_built_rclpy_futures = True
    return hook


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
    if not getattr(sys.unraisablehook, "drops_half_built_rclpy_futures", False):
        sys.unraisablehook = drop_half_built_rclpy_futures(sys.unraisablehook)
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
