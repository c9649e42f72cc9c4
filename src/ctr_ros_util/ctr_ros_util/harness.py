"""A harness for tests and benchmarks that start ROS nodes as separate processes and probe
their topics.

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the test run's
``ROS_DOMAIN_ID``: the one the environment names (the Makefile picks a random one) if no
participant on this machine uses it, else a free one, held by this process until it exits
(:func:`session_domain_id`), so parallel runs never see each other. Tests wait for log lines or
for matching, never on sleeps alone.
"""

from __future__ import annotations

import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

VENV_BIN = Path(sys.executable).parent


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
    env["ROS_DOMAIN_ID"] = session_domain_id()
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
# The domain's last port, which a participant would take only as the 120th on the machine:
# a run holds it bound to mark the domain as its own. Binding is atomic, so two runs that
# start together cannot take one domain, and every run's domain_in_use sees it.
RESERVATION_PORT_OFFSET = RTPS_DOMAIN_GAIN - 1
DOMAIN_IDS = range(1, 101)  # above 101, a domain's ports reach Linux's ephemeral range

_reservations: dict[int, socket.socket] = {}
# Set by joining_env to the domain a child process is to join, held by its parent run.
JOINED_DOMAIN_VARIABLE = "CTR_HARNESS_JOINED_ROS_DOMAIN"
_session_domain: str | None = None


def _domain_ports(domain_id: int) -> range:
    low = RTPS_PORT_BASE + RTPS_DOMAIN_GAIN * domain_id
    return range(low, low + RTPS_DOMAIN_GAIN)


def domain_in_use(domain_id: int) -> bool:
    """Whether a DDS participant, or another run's reservation, on this machine has bound a UDP
    port of ``domain_id`` (this process's own reservation does not count).

    Fast DDS binds its unicast ports in the domain's range also with
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so this sees the nodes of other test runs and
    nodes left running by an interrupted one (any user, this network namespace).
    """
    ports = _domain_ports(domain_id)
    own = ports[RESERVATION_PORT_OFFSET] if domain_id in _reservations else None
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue  # no IPv6, or not Linux: nothing known to be in use there
        for row in rows:
            port = int(row.split()[1].rsplit(":", 1)[1], 16)
            if port in ports and port != own:
                return True
    return False


def _reserve(domain_id: int) -> bool:
    """Bind ``domain_id``'s reservation port for this process; False if it is taken."""
    if domain_id in _reservations:
        return True
    if domain_in_use(domain_id):
        return False
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        holder.bind(("127.0.0.1", _domain_ports(domain_id)[RESERVATION_PORT_OFFSET]))
    except OSError:  # another run reserved it since domain_in_use looked
        holder.close()
        return False
    _reservations[domain_id] = holder
    return True


def _reserve_free_domain(preferred: str | None = None) -> str:
    """``preferred`` if it is a domain id that no other participant uses, else a random free
    one; reserved for this process until it exits."""
    if preferred and preferred.isdigit() and int(preferred) in DOMAIN_IDS \
            and _reserve(int(preferred)):
        return preferred
    for domain in random.sample(DOMAIN_IDS, len(DOMAIN_IDS)):
        if _reserve(domain):
            return str(domain)
    raise RuntimeError(f"every ROS_DOMAIN_ID from {DOMAIN_IDS.start} to {DOMAIN_IDS.stop - 1} "
                       f"is in use on this machine")


def session_domain_id() -> str:
    """This run's ``ROS_DOMAIN_ID``, reserved on first use: the environment's if no other
    participant uses it, else a free one. It is written to ``os.environ`` too, so that every
    process the run starts inherits it. A process started with :func:`joining_env` takes its
    parent run's domain as it is: the parent holds it, and its nodes are what it is to meet."""
    global _session_domain
    if _session_domain is None:
        requested = os.environ.get("ROS_DOMAIN_ID")
        if requested is not None and os.environ.get(JOINED_DOMAIN_VARIABLE) == requested:
            _session_domain = requested
        else:
            _session_domain = _reserve_free_domain(requested)
        os.environ["ROS_DOMAIN_ID"] = _session_domain
    return _session_domain


def joining_env() -> dict[str, str]:
    """Environment entries for a child process of this run that uses this harness (a probe of
    its own, such as the soak's goal flood) and must join this run's domain: without them it
    is another run, and reserves a domain of its own."""
    return {JOINED_DOMAIN_VARIABLE: session_domain_id()}


def unused_domain_id() -> str:
    """A domain in which no participant runs now: this run's domain if none does, else a free
    one (reserved too). For tests that must see no node at all but their own (a recorder of
    every ``/ctr/`` topic). Pass it as ``ROS_DOMAIN_ID`` to :func:`ros_env` and
    :class:`NodeProcess`."""
    session = session_domain_id()
    if not domain_in_use(int(session)):
        return session
    return _reserve_free_domain()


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
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok() and not self._stopping.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutdown while spinning
                if self.context.ok():
                    raise
                return

    def in_spin_thread(self, function: Callable, *args, timeout: float = 60.0):
        """Call ``function(*args)`` in the probe's spin thread; return what it returns.

        For the requests of an ``ActionClient`` of the probe's node (``send_goal_async``,
        ``cancel_goal_async``, ``get_result_async``): rclpy 7.1 records a request's sequence
        number only after sending it, and without a lock (ros2/rclpy#1123). An answer that the
        spin thread takes in between is dropped ("Ignoring unexpected goal response") and the
        request's future never completes. Made in the spin thread, the request is recorded
        before that thread can take its answer.
        """
        return wait_future(self.executor.create_task(function, *args), timeout)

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
        # The node is destroyed before the context: a context shut down alone leaves the DDS
        # participant up, and every later probe of this process would still see its
        # publishers and subscriptions in the graph.
        self._stopping.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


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
