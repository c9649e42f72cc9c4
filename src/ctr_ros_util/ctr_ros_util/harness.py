"""A harness for tests and benchmarks that start ROS nodes as separate processes and probe
their topics.

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the test run's
``ROS_DOMAIN_ID`` (the Makefile picks a random one; a random one is picked here otherwise), so
parallel runs never see each other. Tests wait for log lines or for matching, never on sleeps
alone.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

VENV_BIN = Path(sys.executable).parent
_DOMAIN_ID = os.environ.get("ROS_DOMAIN_ID") or str(random.randint(1, 100))


def rss_kib(pid: int) -> int:
    """Resident set size of a process (VmRSS of /proc/<pid>/status, KiB)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS in /proc/{pid}/status")


def child_pids(parent_pid: int, names: tuple[str, ...]) -> dict[str, int]:
    """The child processes of ``parent_pid`` (a ``ctr_launch``) whose command line runs one
    of the executables ``names``, by name."""
    pids = {}
    for task in Path(f"/proc/{parent_pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            command = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            for name in names:
                if any(part.endswith(name.encode()) for part in command):
                    pids[name] = int(child)
    return pids


def ros_env(**extra: str) -> dict[str, str]:
    """Environment for a ROS process of this test run."""
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = _DOMAIN_ID
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


def executable(name: str) -> str:
    """Path of a console script installed into the venv by ``make setup``."""
    path = VENV_BIN / name
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `make setup`")
    return str(path)


# RTPS default port mapping (PB 7400, DG 250): domain d owns the 250 ports from 7400 + 250 d.
RTPS_PORT_BASE = 7400
RTPS_DOMAIN_GAIN = 250


def domain_in_use(domain_id: int) -> bool:
    """Whether a DDS participant on this machine has bound a UDP port of ``domain_id``.

    Fast DDS binds its unicast ports in the domain's range also with
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so this sees the nodes of other test runs and
    nodes left running by an interrupted one (any user, this network namespace).
    """
    low = RTPS_PORT_BASE + RTPS_DOMAIN_GAIN * domain_id
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue  # no IPv6, or not Linux: nothing known to be in use there
        for row in rows:
            port = int(row.split()[1].rsplit(":", 1)[1], 16)
            if low <= port < low + RTPS_DOMAIN_GAIN:
                return True
    return False


def unused_domain_id(preferred: str = _DOMAIN_ID) -> str:
    """``preferred`` (this run's domain) if no participant uses it, else a free one in 1-100.

    For tests that must see no foreign node at all (a recorder of every ``/ctr/`` topic).
    Pass the result as ``ROS_DOMAIN_ID`` to :func:`ros_env` and :class:`NodeProcess`.
    """
    if not domain_in_use(int(preferred)):
        return preferred
    free = [domain for domain in range(1, 101) if not domain_in_use(domain)]
    if not free:
        raise RuntimeError("every ROS_DOMAIN_ID from 1 to 100 is in use on this machine")
    return str(random.choice(free))


class NodeProcess:
    """A child process whose merged stdout/stderr is collected by a thread.

    :param args: command line
    :param name: label for error messages
    """

    def __init__(self, args: list[str], name: str | None = None, **env: str) -> None:
        self.name = name or Path(args[0]).name
        self.lines: list[str] = []
        self._changed = threading.Condition()
        self.process = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=ros_env(**env), start_new_session=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    @property
    def output(self) -> str:
        with self._changed:
            return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float = 30.0, start: int = 0) -> re.Match:
        """Wait until a line matches ``pattern`` (a regex); fail with the output so far."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        index = start
        with self._changed:
            while True:
                while index < len(self.lines):
                    match = regex.search(self.lines[index])
                    index += 1
                    if match:
                        return match
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self.process.poll() is not None
                                      and not self._reader.is_alive()
                                      and index >= len(self.lines)):
                    raise TimeoutError(f"{self.name}: no line matching {pattern!r} within "
                                       f"{timeout} s (exit code {self.process.poll()}); "
                                       f"output:\n{self.output}")
                self._changed.wait(min(remaining, 0.1))

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait for the exit code (SIGKILL after ``timeout``)."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
                raise TimeoutError(f"{self.name} ignored signal {sig}; output:\n{self.output}")
        self._reader.join(5.0)
        return self.process.returncode

    def __enter__(self) -> "NodeProcess":
        return self

    def __exit__(self, *exc_info) -> None:
        # SIGINT first, so that a launcher can stop its children; SIGKILL if it hangs.
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._reader.join(5.0)


class TopicProbe:
    """An rclpy node in the test process that records messages and publishes, spun by a
    background thread, in a context of its own (use as a context manager).

    ``subscribe(topic, type, qos)`` keeps every message with its receive time;
    ``wait_for_messages(topic, count, timeout)`` waits for them; ``publisher(...)`` returns
    a publisher after waiting until it has ``subscribers`` matched subscriptions.
    """

    def __init__(self, name: str = "test_probe") -> None:
        os.environ.update({key: value for key, value in ros_env().items()
                           if key.startswith("ROS_")})
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list] = {}
        self.times: dict[str, list[float]] = {}
        self._lock = threading.Condition()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutdown while spinning
                if self.context.ok():
                    raise
                return

    def subscribe(self, topic: str, message_type, qos=10) -> None:
        with self._lock:
            self.messages.setdefault(topic, [])
            self.times.setdefault(topic, [])

        def callback(message, topic=topic) -> None:
            with self._lock:
                self.messages[topic].append(message)
                self.times[topic].append(time.monotonic())
                self._lock.notify_all()

        self.node.create_subscription(message_type, topic, callback, qos)

    def wait_for_messages(self, topic: str, count: int = 1, timeout: float = 30.0,
                          condition=None) -> list:
        """Wait until ``count`` messages (that satisfy ``condition``, if given) arrived."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                messages = [m for m in self.messages[topic] if condition is None or condition(m)]
                if len(messages) >= count:
                    return messages
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f"{len(messages)} of {count} messages on {topic} "
                                       f"within {timeout} s")
                self._lock.wait(min(remaining, 0.1))

    def snapshot(self) -> tuple[dict[str, list], dict]:
        """Copies of the messages and receive times (monotonic s) so far, by topic."""
        import numpy as np

        with self._lock:
            return ({topic: list(values) for topic, values in self.messages.items()},
                    {topic: np.array(values) for topic, values in self.times.items()})

    def clear(self, topic: str) -> None:
        with self._lock:
            self.messages[topic].clear()
            self.times[topic].clear()

    def publisher(self, topic: str, message_type, qos=10, subscribers: int = 1,
                  timeout: float = 30.0):
        publisher = self.node.create_publisher(message_type, topic, qos)
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() < subscribers:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no subscriber matched {topic} within {timeout} s")
            time.sleep(0.02)
        return publisher

    def give_goal(self, publisher, goal, timeout: float = 30.0):
        """Publish ``goal`` (stamp zero) on ``publisher`` until a ``/ctr/status`` received
        after the call shows it in force, and return that status (the probe must subscribe
        to ``/ctr/status``). One publish can be lost: the publisher's match may have been a
        subscriber of a node already gone (DDS forgets one only when its lease runs out), or
        a node that subscribes volatile may not have matched it yet."""
        wanted = [float(v) for v in goal]
        since = len(self.messages["/ctr/status"])

        def in_force(status) -> bool:
            return status.has_goal and [status.goal.x, status.goal.y, status.goal.z] == wanted

        def shown() -> object:
            return next((status for status in self.messages["/ctr/status"][since:]
                         if in_force(status)), None)

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            publisher.publish(goal_message(goal))
            with self._lock:  # a Condition, notified on every message
                status = self._lock.wait_for(shown, timeout=1.0)
            if status is not None:
                return status
        raise TimeoutError(f"goal {wanted} not in force within {timeout} s; last status: "
                           f"{self.messages['/ctr/status'][-1:]}")

    def __enter__(self) -> "TopicProbe":
        return self

    def __exit__(self, *exc_info) -> None:
        self.context.try_shutdown()
        self._thread.join(5.0)


def goal_message(point, frame_id: str = "ctr_base"):
    """A ``geometry_msgs/PointStamped`` goal at ``point`` (m), stamp zero (in force at once)."""
    from geometry_msgs.msg import PointStamped

    message = PointStamped()
    message.header.frame_id = frame_id
    message.point.x, message.point.y, message.point.z = (float(v) for v in point)
    return message


def wait_future(future, timeout: float = 60.0):
    """The result of an rclpy future that a :class:`TopicProbe` thread spins; fail after
    ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no answer within {timeout} s")
        time.sleep(0.01)
    return future.result()
