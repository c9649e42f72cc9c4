"""``ctr_ros_util.run_node``: the nodes' shared main() ends quietly when a callback fails
because the context was shut down under it (Ctrl-C racing a publish) or because Ctrl-C
interrupted it, and otherwise lets the error through; and the test harness's probe."""

from __future__ import annotations

import os
import signal
import time
from collections import Counter

import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import Empty

from ctr_core.parameters import ParameterError
from ctr_ros_util import create_counted_publisher, run_node
from ctr_ros_util import node_main
from ctr_ros_util.node_main import drop_interrupted_destructor_reports
from ctr_ros_util.publishing import CountedPublisher


class _PublishAfterShutdown(Node):
    """What SIGINT does to a node whose timer is publishing: the context is shut down, and
    the callback's publish then raises."""

    def __init__(self) -> None:
        super().__init__("publish_after_shutdown")
        self.publisher = self.create_publisher(Empty, "ros_util_test", 1)
        self.create_timer(0.01, self.callback)

    def callback(self) -> None:
        rclpy.shutdown()
        self.publisher.publish(Empty())


class _FailingCallback(Node):
    def __init__(self) -> None:
        super().__init__("failing_callback")
        self.create_timer(0.01, self.callback)

    def callback(self) -> None:
        raise RuntimeError("a real bug")


class _InterruptHiddenByAnError(Node):
    """What Ctrl-C does when it lands in rclpy's take of a message: the KeyboardInterrupt is
    raised inside the message's conversion, and pybind11 replaces it with a RuntimeError
    that does not chain it, while the context is still up. (rclpy's own handlers are
    uninstalled so that its signal thread cannot shut the context down first.)"""

    def __init__(self) -> None:
        super().__init__("interrupt_hidden_by_an_error")
        rclpy.signals.uninstall_signal_handlers()
        self.create_timer(0.01, self.callback)

    def callback(self) -> None:
        try:
            signal.raise_signal(signal.SIGINT)
            time.sleep(5.0)  # the Python handler runs before this returns
        except KeyboardInterrupt:
            pass
        assert rclpy.ok()
        raise RuntimeError("Unable to convert call argument '0' to Python object")


class _BadParameter(Node):
    """A node whose constructor fails on a parameter after it has created entities."""

    built: list[Node] = []

    def __init__(self) -> None:
        super().__init__("bad_parameter")
        _BadParameter.built.append(self)
        self.create_publisher(Empty, "ros_util_test", 1)
        raise ParameterError("substeps must be >= 1, got 0")


def test_a_bad_parameter_exits_with_status_2_and_destroys_the_half_built_node(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        run_node(_BadParameter, "test_node", args=[])
    assert exit_.value.code == 2
    assert capsys.readouterr().err == "test_node: error: substeps must be >= 1, got 0\n"
    # Destroyed before shutdown, not left to the collector (which could hang the exit).
    (node,) = _BadParameter.built
    assert list(node.publishers) == [] and not rclpy.ok()


class _PublishThreeThenStop(Node):
    def __init__(self) -> None:
        super().__init__("publish_three")
        self.publisher = create_counted_publisher(self, Empty, "ros_util_counted", 1)
        self.silent = create_counted_publisher(self, Empty, "ros_util_silent", 1)
        self.create_timer(0.01, self.callback)

    def callback(self) -> None:
        for _ in range(3):
            self.publisher.publish(Empty())
        rclpy.shutdown()


def test_a_node_says_how_many_messages_it_published_when_it_ends(capsys) -> None:
    run_node(_PublishThreeThenStop, "test_node", args=[])
    assert capsys.readouterr().out == \
        "test_node: published: /ros_util_counted 3, /ros_util_silent 0\n"


class _SendingPublisher:
    """A publisher whose publish sends (``sent``), then runs ``after_send``."""

    topic_name = "/ros_util_counted"

    def __init__(self, after_send=lambda: None) -> None:
        self.sent = 0
        self.after_send = after_send

    def publish(self, message) -> None:
        self.sent += 1
        self.after_send()


def test_a_message_sent_as_a_ctrl_c_lands_is_counted() -> None:
    # The signal arrives during the publish call; Python raises KeyboardInterrupt as that
    # call returns, after the message went out (as a node's timer publishing when Ctrl-C
    # comes, which a soak's bag check found one message short of the recorder's sequence).
    def ctrl_c() -> None:
        os.kill(os.getpid(), signal.SIGINT)

    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        counts = Counter()
        sending = _SendingPublisher(ctrl_c)
        with pytest.raises(KeyboardInterrupt):
            CountedPublisher(sending, counts).publish(Empty())
    finally:
        signal.signal(signal.SIGINT, signal.SIG_DFL if inherited is None else inherited)
    assert sending.sent == 1
    assert counts == {"/ros_util_counted": 1}


def test_a_publish_that_fails_is_not_counted() -> None:
    class Failing(_SendingPublisher):
        def publish(self, message) -> None:
            raise RuntimeError("publisher's context is invalid")

    counts = Counter()
    CountedPublisher(_SendingPublisher(), counts).publish(Empty())
    with pytest.raises(RuntimeError, match="context is invalid"):
        CountedPublisher(Failing(), counts).publish(Empty())
    assert counts == {"/ros_util_counted": 1}


def test_an_error_that_hides_a_ctrl_c_ends_the_node_quietly() -> None:
    # A node's process as a terminal starts it: Python's own SIGINT handler. One started in
    # the background by a non-interactive shell inherits SIGINT ignored, and no Ctrl-C
    # reaches it to be hidden.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        run_node(_InterruptHiddenByAnError, "test_node", args=[])
        assert not rclpy.ok()
        # run_node's recorder is gone
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, signal.SIG_DFL if inherited is None else inherited)


def test_a_ctrl_c_that_lands_while_an_error_is_handled_ends_the_node_quietly(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The Python half of a SIGINT runs at the next bytecode: here, inside run_node's handling
    # of the error (the check whether it hides an interrupt).
    def interrupt_now(error: BaseException) -> bool:
        raise KeyboardInterrupt

    monkeypatch.setattr(node_main, "interrupted", interrupt_now)
    try:
        run_node(_FailingCallback, "test_node", args=[])
    except KeyboardInterrupt:
        pytest.fail("the Ctrl-C escaped run_node")
    assert not rclpy.ok()


def test_an_error_after_shutdown_ends_the_node_quietly() -> None:
    run_node(_PublishAfterShutdown, "test_node", args=[])
    assert not rclpy.ok()


def test_an_error_while_running_propagates() -> None:
    with pytest.raises(RuntimeError, match="a real bug"):
        run_node(_FailingCallback, "test_node", args=[])
    assert not rclpy.ok()  # shut down on the way out all the same


def test_interrupted_destructors_are_not_reported_and_other_reports_are() -> None:
    import gc
    import sys

    from rclpy.task import Task

    reports = []
    previous = sys.unraisablehook
    sys.unraisablehook = drop_interrupted_destructor_reports(reports.append)
    try:
        # What a KeyboardInterrupt inside Task.__init__ leaves: no attributes at all.
        half_built = Task.__new__(Task)
        with pytest.raises(AttributeError):
            half_built.__del__()  # the failure that Python would print at collection
        del half_built
        gc.collect()
        assert reports == []

        class Interrupted:
            def __del__(self) -> None:
                raise KeyboardInterrupt  # Ctrl-C's Python half landing in a destructor

        interrupted_object = Interrupted()
        del interrupted_object
        gc.collect()
        assert reports == []

        class Broken:
            def __del__(self) -> None:
                raise AttributeError("a real bug in a destructor")

        class BrokenOtherwise:
            def __del__(self) -> None:
                raise RuntimeError("another real bug")

        broken, broken_otherwise = Broken(), BrokenOtherwise()
        del broken, broken_otherwise
        gc.collect()
        assert sorted(str(report.exc_value) for report in reports) == [
            "a real bug in a destructor", "another real bug"]
    finally:
        sys.unraisablehook = previous


def test_a_probe_runs_a_function_in_its_spin_thread_and_passes_its_error_on() -> None:
    """What keeps an action client's requests from losing their answers (rclpy#1123)."""
    import threading

    from ctr_ros_util.harness import TopicProbe

    with TopicProbe("spin_thread_probe") as probe:
        assert probe.in_spin_thread(threading.get_ident) == probe._thread.ident
        assert probe.in_spin_thread(sum, [1, 2, 3]) == 6
        with pytest.raises(ValueError, match="invalid literal"):
            probe.in_spin_thread(int, "not a number")
