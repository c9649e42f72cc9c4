"""The life cycle of a node's ``main``: init, spin, and the ways out of it."""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager
from typing import Callable, Iterator

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ctr_core.interrupts import interrupted
from ctr_core.parameters import ParameterError
from ctr_ros_util.publishing import published_line


def drop_interrupted_destructor_reports(previous: Callable) -> Callable:
    """A ``sys.unraisablehook`` that drops two kinds of report and passes every other on.

    Both are Ctrl-C landing where Python cannot raise it, while the node shuts down normally
    (rclpy's C handler has already shut the context down):

    - a KeyboardInterrupt inside any destructor (seen in ``rclpy.task.Task.__del__`` run by
      the garbage collector during spin): Python cannot propagate it from ``__del__``, so it
      prints it as "Exception ignored ... Traceback";
    - an AttributeError from the ``__del__`` of an rclpy task that the KeyboardInterrupt
      interrupted inside ``Task.__init__``, before ``Future.__init__`` had set ``_exception``.
    """

    def hook(unraisable) -> None:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            return
        function = unraisable.object
        if (unraisable.exc_type is AttributeError
                and getattr(function, "__module__", None) == "rclpy.task"
                and getattr(function, "__name__", None) == "__del__"):
            return
        previous(unraisable)

    hook.drops_interrupted_destructor_reports = True
    return hook


@contextmanager
def recording_interrupts() -> Iterator[threading.Event]:
    """Within the block, note every SIGINT in the returned event, then handle it as before.

    Ctrl-C's KeyboardInterrupt can land inside the Python code rclpy runs while it converts a
    message it takes (the message class's ``__init__``); pybind11 then replaces it with a
    ``RuntimeError`` ("Unable to convert call argument ...") that says nothing of the
    interrupt, and rclpy's signal thread may not have shut the context down yet. The event
    tells such an error from a real one. Enter it before ``rclpy.init``: rclpy's handler
    chains to the Python one, and setting a Python handler after it would replace it.
    Outside the main thread (where no handler can be set) the event is never set.
    """
    received = threading.Event()
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield received  # SIGINT ignored or not ours to watch
        return

    def note_and_pass_on(signum, frame):
        received.set()
        previous(signum, frame)

    signal.signal(signal.SIGINT, note_and_pass_on)
    try:
        yield received
    finally:
        if signal.getsignal(signal.SIGINT) is note_and_pass_on:
            signal.signal(signal.SIGINT, previous)


def destroy_even_half_built(node: Node) -> None:
    """Destroy ``node``, also one whose constructor raised after ``Node.__init__``."""
    if "_type_description_service" not in vars(node):
        return  # Node.__init__ itself failed (it creates this last): nothing of it to destroy
    node.destroy_node()


def run_node(node_class: type[Node], executable: str,
             args: list[str] | None = None) -> None:
    """Create the node and spin it until Ctrl-C or an external shutdown.

    A bad parameter at start-up is one line ``EXECUTABLE: error: ...`` on stderr and exit
    status 2, as a command-line tool's usage error. An error once the context is shut down
    (Ctrl-C or SIGTERM racing a timer callback that publishes), or after a Ctrl-C (one that
    interrupted rclpy taking a message), is part of the shutdown; anything else propagates.
    A node that started and has counted publishers
    (:func:`ctr_ros_util.create_counted_publisher`) prints ``EXECUTABLE: published: TOPIC N,
    ...`` on stdout as it ends.

    :param node_class: the node's class (its constructor reads and checks its parameters)
    :param executable: the name the error line starts with
    :param args: ROS arguments (``None``: ``sys.argv``)
    """
    if not getattr(sys.unraisablehook, "drops_interrupted_destructor_reports", False):
        sys.unraisablehook = drop_interrupted_destructor_reports(sys.unraisablehook)
    with recording_interrupts() as interrupt:
        rclpy.init(args=args)
        # Bound before its __init__ runs, so that a node whose parameters fail is destroyed
        # too: left to the garbage collector after shutdown, its DDS entities can hang the
        # process's exit (rclpy destroys a node's entities eagerly for the same reason).
        node = node_class.__new__(node_class)
        started = False
        try:
            try:
                node.__init__()
                started = True
                rclpy.spin(node)
            except (ParameterError, ParameterException) as error:
                print(f"{executable}: error: {error}", file=sys.stderr)
                sys.exit(2)
            except (KeyboardInterrupt, ExternalShutdownException):
                pass  # Ctrl-C, also while starting up
            except Exception as error:
                # rclpy's signal handler shuts the context down first; a callback already
                # running then fails on its publisher ("publisher's context is invalid").
                # Ctrl-C inside a compiled (numba) call arrives as a SystemError caused by the
                # KeyboardInterrupt, and inside rclpy's take of a message as an error that
                # hides it.
                if rclpy.ok() and not interrupted(error) and not interrupt.is_set():
                    raise
        except KeyboardInterrupt:
            # The Python half of a SIGINT runs at the next bytecode, after rclpy's C handler
            # has shut the context down: it can land inside the handling of the error that
            # shutdown caused (a spin that could not build its executor), and is the Ctrl-C.
            pass
        finally:
            line = published_line(node) if started else None
            if line is not None:  # how many messages went out, to check a bag against
                print(f"{executable}: {line}", flush=True)
            destroy_even_half_built(node)
            rclpy.try_shutdown()
