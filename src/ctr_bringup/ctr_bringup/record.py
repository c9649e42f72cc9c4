"""Record ROS 2 topics into a rosbag2 bag, like ``ros2 bag record``: the ``ctr_record`` command.

Usage::

    ctr_record [-o OUTPUT] [-s mcap|sqlite3] [--flush-interval SECONDS] [TOPIC ...]
    ctr_record --reindex BAG

With no TOPIC, every topic whose name starts with ``/ctr/`` is recorded (but hidden ones, such
as the ``/ctr/reach`` action's ``/_action/`` topics, as ``ros2 bag record``), including topics
that appear later (the ROS graph is polled every 0.5 s). The bag is written with rosbags
(rosbag2 format version 9, MCAP by default) to OUTPUT, by default
``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the current directory; an existing OUTPUT is refused
(exit code 2). Messages are stored as received (serialized CDR) with their receive time on
the node clock. A topic is subscribed once it has a publisher, with a QoS compatible with
its publishers: best effort if any publisher is best effort, transient local if all are
(so a latched message such as the desired path, published before the recorder started, is
recorded too), otherwise reliable and volatile; depth 1000. The publishers' offered QoS is
stored in the bag. Each subscription prints a line ``recording TOPIC [TYPE]``. Types that
rosbags does not know are read from the ``.msg`` (or ``.idl``) files that their package
installs (``share/<package>/msg/``); a topic whose type cannot be resolved is skipped with
one warning.

Stopping, and what survives a kill
----------------------------------
SIGINT (Ctrl-C) and SIGTERM stop the recording cleanly: messages still arriving are taken
until none has come for 0.1 s (at most 2 s), the bag is closed (MCAP summary and
``metadata.yaml`` written), the message count of each topic and the total are printed and
the exit code is 0. Every message received is in the bag. Each topic's count line also says,
from the publication sequence numbers of its messages (the middleware's count of each
publisher's messages), how many were published before the recording and how many were lost
after it began (``TOPIC: N messages (B published before the recording, L lost)``); of a topic
that had several publishers it cannot say. Set beside the count a node prints when it stops
(``published: TOPIC N, ...``, the nodes of this repository), that checks a bag for
completeness.

After a hard kill (SIGKILL, the OOM killer, a crash of the interpreter) the bag has no
``metadata.yaml`` and an MCAP file has no summary and no footer, so rosbags cannot open it
as it is. ``ctr_record --reindex BAG`` (:mod:`ctr_bringup.bag_recovery`) rewrites such a
bag into a complete one (the same storage file name, plus ``metadata.yaml``) that holds
every message the recorder received before its last flush, with topic names, types, message
definitions, offered QoS and receive times. The recorder flushes every ``--flush-interval``
seconds (default 1.0): MCAP closes the pending chunk and flushes the file, sqlite3 commits.
So what a kill loses is the messages of at most the last flush interval (longer only if the
recorder was too busy to run its timer on time); a record cut in half by the kill is
dropped, and a topic with no flushed message may be missing. Without these flushes rosbags
0.11.9 loses much more: its MCAP writer keeps the current chunk (up to 1 MiB) and the start
of the file in memory, and its sqlite3 writer commits only when the bag is closed, so a
killed recording of less than 1 MiB left an empty MCAP file or a database without messages.

The guarantee is for a killed recorder, not for a power failure or an operating-system
crash (the MCAP file is not fsynced). The flushes use internals of rosbags' storage
writers, which is why rosbags is pinned (0.11.9). Reindex a bag only once its recorder has
stopped; reindexing a complete bag (one with ``metadata.yaml``) does nothing.
"""

from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from functools import partial
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_share_directory
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import (Connection, Nodetype, Qos, QosDurability, QosHistory,
                                QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg
from rosbags.typesys import get_typestore
from rosbags.typesys.store import Typestore

from ctr_bringup.bag_recovery import BagRecoveryError, reindex

PROGRAM = "ctr_record"
DEFAULT_PREFIX = "/ctr/"
STORAGE_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
SEEN_KEYS = 10_000  # publication keys kept to drop the copies of a topic subscribed twice
QUEUE_DEPTH = 1000  # 10 s of a 100 Hz topic: a busy recorder falls behind by bursts
DISCOVERY_PERIOD_S = 0.5
DEFAULT_FLUSH_INTERVAL_S = 1.0
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STOP_CHECK_PERIOD_S = 0.1
# After a stop: take what is still arriving, until nothing has for DRAIN_IDLE_S (at most DRAIN_S).
DRAIN_S = 2.0
DRAIN_IDLE_S = 0.1


class RecorderError(Exception):
    """A problem the user can fix (bad output path, unknown type); printed as one line."""


class TypeResolutionError(RecorderError):
    """A message type that cannot be imported or whose definition cannot be found."""


# --- message types ----------------------------------------------------------------------

def import_message_class(msgtype: str) -> type:
    """Import the rclpy message class of a type name.

    :param msgtype: type name such as ``sensor_msgs/msg/JointState``
    :return: the class, e.g. ``sensor_msgs.msg.JointState``
    :raises TypeResolutionError: the name is malformed or the class cannot be imported
    """
    package, kind, name = _split_type(msgtype)
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError) as error:
        raise TypeResolutionError(f"cannot import {msgtype}: {error}") from None


def _split_type(msgtype: str) -> tuple[str, str, str]:
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise TypeResolutionError(f"malformed type name {msgtype!r}")
    return parts[0], parts[1], parts[2]


def _share_directories(package: str) -> list[Path]:
    directories = []
    try:
        directories.append(Path(get_package_share_directory(package)))
    except (LookupError, OSError, ValueError):
        pass  # not in the ament index (or no AMENT_PREFIX_PATH): try the venv prefix below
    directories.append(Path(sys.prefix) / "share" / package)
    return directories


def find_definition_file(msgtype: str) -> Path:
    """Find the ``.msg`` (or ``.idl``) file of a type in its package's share directory.

    :param msgtype: type name such as ``ctr_interfaces/msg/JointDelta``
    :return: path of the definition file
    :raises TypeResolutionError: no such file in the ament index nor in ``sys.prefix/share``
    """
    package, kind, name = _split_type(msgtype)
    for share in _share_directories(package):
        for suffix in (".msg", ".idl"):
            candidate = share / kind / f"{name}{suffix}"
            if candidate.is_file():
                return candidate
    raise TypeResolutionError(f"no definition file for {msgtype} (looked in the share "
                              f"directories of package {package!r})")


def _field_type_names(desc: tuple) -> Iterator[str]:
    kind, rest = desc
    if kind == Nodetype.NAME:
        yield rest
    elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        yield from _field_type_names(rest[0])


def _referenced_types(types: dict) -> Iterator[str]:
    for _, fields in types.values():
        for _, desc in fields:
            yield from _field_type_names(desc)


def _types_from_file(msgtype: str, path: Path) -> dict:
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix == ".idl":
            return get_types_from_idl(text)
        return get_types_from_msg(text, msgtype)
    except TypesysError as error:
        raise TypeResolutionError(f"cannot parse {path}: {error}") from None


def register_type(typestore: Typestore, msgtype: str) -> None:
    """Make ``msgtype`` and every type it uses known to ``typestore``, from definition files.

    :param typestore: rosbags typestore to extend
    :param msgtype: type name such as ``ctr_interfaces/msg/JointDelta``
    :raises TypeResolutionError: a definition is missing or does not parse
    """
    collected: dict = {}
    missing = [msgtype]
    while missing:
        name = missing.pop()
        if name in typestore.fielddefs or name in collected:
            continue
        types = _types_from_file(name, find_definition_file(name))
        collected.update(types)
        missing.extend(_referenced_types(types))
    if collected:
        try:
            typestore.register(collected)
        except TypesysError as error:
            raise TypeResolutionError(f"cannot register {msgtype}: {error}") from None


# --- QoS ----------------------------------------------------------------------------------

def subscription_qos(publishers: Iterable[TopicEndpointInfo]) -> QoSProfile:
    """QoS that matches all the given publishers.

    :param publishers: the topic's publishers, from ``get_publishers_info_by_topic``
    :return: best effort if any publisher is best effort, otherwise reliable; transient local
        if every publisher is transient local, otherwise volatile; keep last 1000
    """
    offered = [info.qos_profile for info in publishers]
    best_effort = any(qos.reliability == ReliabilityPolicy.BEST_EFFORT for qos in offered)
    latched = bool(offered) and all(
        qos.durability == DurabilityPolicy.TRANSIENT_LOCAL for qos in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def covers(subscription: QoSProfile, needed: QoSProfile) -> bool:
    """Whether a subscription of QoS ``subscription`` matches every publisher that one of QoS
    ``needed`` (:func:`subscription_qos` of them) matches."""
    return ((subscription.reliability == ReliabilityPolicy.BEST_EFFORT
             or needed.reliability == ReliabilityPolicy.RELIABLE)
            and (subscription.durability == DurabilityPolicy.VOLATILE
                 or needed.durability == DurabilityPolicy.TRANSIENT_LOCAL))


def _qos_time(duration: Duration) -> QosTime:
    sec, nsec = divmod(duration.nanoseconds, 10**9)
    return QosTime(sec, nsec)


def rosbags_qos(profile: QoSProfile) -> Qos:
    """Convert an rclpy QoS profile to the rosbags form stored in bag metadata.

    :param profile: a publisher's offered QoS
    :return: the same profile as :class:`rosbags.interfaces.Qos`
    """
    return Qos(
        history=QosHistory[profile.history.name],
        depth=profile.depth,
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


# --- writing --------------------------------------------------------------------------------

def flush_to_os(writer: Writer) -> None:
    """Hand everything written so far to the operating system (survives a killed process).

    Uses rosbags 0.11.9 internals: MCAP closes the pending chunk (only one holding messages)
    and flushes the file buffer; sqlite3 commits the open transaction.

    :param writer: an open writer
    """
    storage = writer.storage
    if isinstance(storage, McapWriter):
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()
    elif isinstance(storage, Sqlite3Writer):
        storage.conn.commit()


class BagRecorder(Node):
    """Subscribes to topics as they appear and writes their serialized messages to a bag.

    :param writer: an opened rosbags writer; the caller closes it after the node is destroyed
    :param topics: names of the topics to record; empty: every topic under ``/ctr/``
    :param flush_interval: seconds between flushes of the bag to the operating system
    :param context: rclpy context (default: the global one)
    """

    def __init__(self, writer: Writer, topics: Iterable[str] = (),
                 flush_interval: float = DEFAULT_FLUSH_INTERVAL_S,
                 context: Context | None = None) -> None:
        super().__init__(PROGRAM, context=context)
        self.writer = writer
        self.requested = {name if name.startswith("/") else f"/{name}" for name in topics}
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.counts: dict[str, int] = {}
        self.sequences: dict[str, PublicationSequence] = {}
        self.recorded: dict[str, Subscription] = {}
        # More subscriptions of a topic, for a publisher its first one cannot match (a
        # volatile one beside transient-local ones), and the messages seen by several.
        self.widened: dict[str, list[Subscription]] = {}
        self.seen: dict[str, tuple[deque, set]] = {}
        self.message_classes: dict[str, tuple[type, Connection]] = {}
        self.skipped: set[str] = set()
        self.discovery_timer = self.create_timer(DISCOVERY_PERIOD_S, self.discovery_callback)
        self.flush_timer = self.create_timer(flush_interval, self.flush_callback)
        self.discovery_callback()

    def wanted(self, topic: str) -> bool:
        """Whether ``topic`` is to be recorded.

        :param topic: absolute topic name
        :return: True for a requested topic, or, when none was requested, any ``/ctr/`` topic
            that is not hidden
        """
        if self.requested:
            return topic in self.requested
        # Hidden topics (a name part starting with "_", e.g. an action's /_action/ topics)
        # are left out, as ros2 bag record does by default.
        return topic.startswith(DEFAULT_PREFIX) and not any(
            part.startswith("_") for part in topic.split("/"))

    def discovery_callback(self) -> None:
        """Subscribe to every wanted topic of the ROS graph not recorded yet; for a recorded
        topic with a new publisher, note that the numbers mix, and subscribe again if its
        subscriptions cannot match that publisher."""
        for topic, sequence in list(self.sequences.items()):
            publishers = self.get_publishers_info_by_topic(topic)
            if len(publishers) > 1:
                sequence.mixed = True
            if publishers:
                self.widen(topic, subscription_qos(publishers))
        for topic, types in self.get_topic_names_and_types():
            if topic not in self.recorded and topic not in self.skipped and self.wanted(topic):
                self.try_record(topic, types)

    def try_record(self, topic: str, types: list[str]) -> None:
        """Subscribe to ``topic`` if it has publishers and a resolvable type; else warn once.

        :param topic: absolute topic name
        :param types: the type names the graph reports for it
        """
        if len(types) != 1:
            self.skip(topic, f"it has {len(types)} types: {', '.join(types)}")
            return
        try:
            msg_class = self.resolve(types[0])
        except TypeResolutionError as error:
            self.skip(topic, str(error))
            return
        publishers = self.get_publishers_info_by_topic(topic)
        if publishers:  # else only subscribers so far: wait for a publisher and its QoS
            self.record(topic, types[0], msg_class, publishers)

    def resolve(self, msgtype: str) -> type:
        """Import the message class and make sure the typestore knows the definition.

        :param msgtype: type name
        :return: the rclpy message class
        :raises TypeResolutionError: the type cannot be resolved
        """
        msg_class = import_message_class(msgtype)
        if msgtype not in self.typestore.fielddefs:
            register_type(self.typestore, msgtype)
        return msg_class

    def skip(self, topic: str, reason: str) -> None:
        """Warn once that ``topic`` is not recorded.

        :param topic: topic name
        :param reason: why
        """
        self.skipped.add(topic)
        self.get_logger().warning(f"not recording {topic}: {reason}")

    def record(self, topic: str, msgtype: str, msg_class: type,
               publishers: list[TopicEndpointInfo]) -> None:
        """Add the topic to the bag and subscribe to it.

        :param topic: absolute topic name
        :param msgtype: type name
        :param msg_class: rclpy message class of ``msgtype``
        :param publishers: the topic's publishers, for the QoS
        """
        connection = self.writer.add_connection(
            topic, msgtype, typestore=self.typestore,
            offered_qos_profiles=[rosbags_qos(info.qos_profile) for info in publishers])
        self.counts[topic] = 0
        qos = subscription_qos(publishers)
        self.sequences[topic] = PublicationSequence(
            mixed=len(publishers) > 1,
            best_effort=qos.reliability == ReliabilityPolicy.BEST_EFFORT)
        self.message_classes[topic] = (msg_class, connection)
        self.recorded[topic] = self.create_subscription(
            msg_class, topic, partial(self.message_callback, connection),
            qos, raw=True)
        print(f"recording {topic} [{msgtype}]", flush=True)

    def widen(self, topic: str, needed: QoSProfile) -> None:
        """Add a subscription with QoS ``needed`` if none of the topic's subscriptions is as
        permissive (a reliable one does not match a best-effort publisher, a transient-local
        one a volatile publisher). Messages from then on may come twice, once per
        subscription: :meth:`message_callback` writes each once."""
        current = [self.recorded[topic], *self.widened.get(topic, [])]
        if any(covers(subscription.qos_profile, needed) for subscription in current):
            return
        msg_class, connection = self.message_classes[topic]
        self.widened.setdefault(topic, []).append(self.create_subscription(
            msg_class, topic, partial(self.message_callback, connection), needed, raw=True))
        self.seen.setdefault(topic, (deque(), set()))
        self.get_logger().info(
            f"{topic}: a publisher the subscription cannot match; subscribed again "
            f"({needed.reliability.name.lower()}, {needed.durability.name.lower()})")

    def message_callback(self, connection: Connection, data: bytes, info: dict) -> None:
        """Write one serialized message with its receive time; note its publication number.

        :param connection: the bag connection of the topic
        :param data: the message, serialized CDR
        :param info: rclpy's message info (``publication_sequence_number``: None where the
            middleware gives none)
        """
        topic = connection.topic
        if topic in self.seen:  # several subscriptions: each message once
            order, keys = self.seen[topic]
            key = (info.get("publication_sequence_number"), info.get("source_timestamp"))
            if key in keys:
                return
            keys.add(key)
            order.append(key)
            if len(order) > SEEN_KEYS:
                keys.discard(order.popleft())
        self.writer.write(connection, self.get_clock().now().nanoseconds, data)
        self.counts[topic] += 1
        self.sequences[topic].note(info.get("publication_sequence_number"))

    def flush_callback(self) -> None:
        """Flush the bag so that a killed recorder leaves the data on disk."""
        flush_to_os(self.writer)

    def missing_topics(self) -> list[str]:
        """Requested topics that never had a publisher (skipped ones were warned about).

        :return: their names, sorted
        """
        return sorted(self.requested - self.recorded.keys() - self.skipped)


@dataclass
class PublicationSequence:
    """What the recorder saw of one topic's publication sequence numbers (the middleware's
    count of a publisher's messages, from 1), so that the bag can be checked against what
    was published: with one publisher, ``before`` messages went out before the first one the
    recorder received (before its subscription matched), ``lost`` were skipped after it, and
    ``last`` is the number of the last received. A number not above the last starts over (a
    restarted publisher: ``restarts``). A topic that has had more than one publisher is
    ``mixed``: the numbers of several publishers cannot be told apart."""

    received: int = 0
    before: int = 0
    lost: int = 0
    last: int | None = None
    restarts: int = 0
    mixed: bool = False
    numbered: bool = True  # False once a message came without a number
    best_effort: bool = False  # subscribed best effort: losses are the QoS's, not a fault

    def note(self, number: int | None) -> None:
        self.received += 1
        if number is None:
            self.numbered = False
        elif self.last is None or number <= self.last:
            self.restarts += self.last is not None
            self.before += number - 1
        else:
            self.lost += number - self.last - 1
        if number is not None:
            self.last = number

    def describe(self) -> str:
        """``" (N published before the recording, M lost)"``, or why it cannot say."""
        if self.received == 0:
            return ""
        if self.mixed:
            return " (several publishers: publications not checked)"
        if not self.numbered:
            return " (no publication numbers: not checked)"
        return (f" ({self.before} published before the recording, {self.lost} lost"
                + (f", {self.restarts} publisher restarts" if self.restarts else "")
                + (", best effort" if self.best_effort else "") + ")")


def print_summary(counts: dict[str, int], bag: Path,
                  sequences: dict[str, PublicationSequence] | None = None) -> None:
    """Print ``TOPIC: N messages`` per topic (with what :class:`PublicationSequence` says of
    it, when given) and the total.

    :param counts: messages per topic
    :param bag: the bag's path
    :param sequences: the recorder's publication numbers per topic
    """
    for topic, count in sorted(counts.items()):
        sequence = (sequences or {}).get(topic)
        print(f"{topic}: {count} messages" + (sequence.describe() if sequence else ""))
    print(f"total: {sum(counts.values())} messages in {bag}", flush=True)


# --- checking a bag against its publishers ---------------------------------------------------

def published_counts(output: str) -> dict[str, int]:
    """Messages per topic that nodes said they published as they stopped (``EXECUTABLE:
    published: TOPIC N, ...`` lines, also behind ``ctr_launch``'s ``[label]``), summed."""
    counts: dict[str, int] = {}
    for line in re.findall(r"^(?:\[\w+\] )?\w+: published: (.*)$", output, re.M):
        for topic, count in re.findall(r"(/\S+) (\d+)", line):
            counts[topic] = counts.get(topic, 0) + int(count)
    return counts


def recorded_counts(output: str) -> dict[str, tuple[int, int | None, int | None, bool]]:
    """Per topic, what the recorder printed as it stopped: (messages, published before the
    recording, lost, best effort); the middle two None where it could not tell (several
    publishers)."""
    counts = {}
    for topic, count, rest in re.findall(
            r"^(?:\[record\] )?(/\S+): (\d+) messages(.*)$", output, re.M):
        numbers = re.search(r"\((\d+) published before the recording, (\d+) lost", rest)
        counts[topic] = (int(count), *(map(int, numbers.groups()) if numbers else (None, None)),
                         "best effort" in rest)
    return counts


def bag_problems(output: str, best_effort: bool = True) -> list[str]:
    """What the output of a recorded run (its nodes' and recorder's lines) says was missed:
    per topic with one publisher, messages lost after the recording began, or a published
    count other than (before the recording) + (recorded). Empty: every message published
    from the recorder's first one on is in the bag.

    :param best_effort: also judge the topics recorded best effort (sensor data), which may
        lose messages by their QoS
    """
    published = published_counts(output)
    problems = []
    for topic, (count, before, lost, lossy) in sorted(recorded_counts(output).items()):
        if before is None or (lossy and not best_effort):
            continue  # several publishers (numbers mixed), or best effort and not judged
        if lost:
            problems.append(f"{topic}: {lost} messages lost after the recording began")
        sent = published.get(topic)
        if sent is not None and before + count + lost != sent:
            problems.append(f"{topic}: {sent} published, but {before} before the recording "
                            f"+ {count} recorded + {lost} lost = {before + count + lost}")
    return problems


# --- command line ---------------------------------------------------------------------------

def _positive_seconds(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 s, got {text}")
    return value


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """Parse the command line (without ROS arguments).

    :param argv: arguments after the program name
    :return: the options
    """
    parser = argparse.ArgumentParser(
        prog=PROGRAM, description="Record ROS 2 topics into a rosbag2 bag (MCAP or sqlite3).")
    parser.add_argument("topics", nargs="*", metavar="TOPIC",
                        help=f"topics to record (default: all under {DEFAULT_PREFIX}, "
                             "also those that appear later)")
    parser.add_argument("-o", "--output", type=Path,
                        help="bag directory to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS)")
    parser.add_argument("-s", "--storage", choices=sorted(STORAGE_PLUGINS), default="mcap",
                        help="storage format (default: mcap)")
    parser.add_argument("--flush-interval", type=_positive_seconds,
                        default=DEFAULT_FLUSH_INTERVAL_S, metavar="SECONDS",
                        help="hand the bag to the OS this often, so that a killed recorder "
                             f"loses at most this much (default: {DEFAULT_FLUSH_INTERVAL_S})")
    parser.add_argument("--reindex", type=Path, metavar="BAG",
                        help="repair the bag of a killed recording and exit")
    options = parser.parse_args(argv)
    if options.reindex is not None and (options.topics or options.output is not None):
        parser.error("--reindex takes no TOPIC and no --output")
    return options


def default_output() -> Path:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the current directory, as ``ros2 bag record``."""
    return Path(datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))


def open_writer(output: Path, storage: str) -> Writer:
    """Create the bag.

    :param output: bag directory, must not exist
    :param storage: ``mcap`` or ``sqlite3``
    :return: the opened writer
    :raises RecorderError: the output exists or cannot be created
    """
    if output.exists():
        raise RecorderError(f"output {output} exists already; choose another with -o")
    writer = Writer(output, version=9, storage_plugin=STORAGE_PLUGINS[storage])
    try:
        writer.open()
    except (WriterError, OSError) as error:
        raise RecorderError(f"cannot create {output}: {error}") from None
    return writer


def run_reindex(bag: Path) -> int:
    """``ctr_record --reindex BAG``.

    :param bag: bag directory
    :return: exit code
    """
    if (bag / "metadata.yaml").is_file():
        print(f"{bag} has metadata.yaml: complete, nothing to do", flush=True)
        return 0
    try:
        counts = reindex(bag)
    except BagRecoveryError as error:
        print(f"{PROGRAM}: error: {error}", file=sys.stderr)
        return 2
    print(f"reindexed {bag}", flush=True)
    print_summary(counts, bag)
    return 0


@contextmanager
def stop_requested_by_signals(
        signals: Iterable[signal.Signals] = STOP_SIGNALS) -> Iterator[threading.Event]:
    """Within the block, each of ``signals`` only sets the event that the block gets.

    The recorder uses this instead of rclpy's signal handlers. Those shut the context down
    from another thread at any moment, so that now and then ``rclpy.spin`` fails with
    ``RCLError: failed to initialize wait set`` (the context went invalid between its
    ``ok()`` check and the wait set, see ros2/ros2cli#854) or a graph query in a callback
    fails, instead of spin ending; and SIGINT raised KeyboardInterrupt wherever the main
    thread was, e.g. between writing a message and counting it. A flag is checked only
    between callbacks, and a second signal cannot interrupt the closing of the bag.

    :param signals: the signals to catch; the previous handlers are restored afterwards
    :return: a context manager that yields the event, set once one of the signals arrived
    """
    stop = threading.Event()
    previous = {number: signal.signal(number, lambda _number, _frame: stop.set())
                for number in signals}
    try:
        yield stop
    finally:
        for number, handler in previous.items():
            # None: the handler was not installed from Python; the default is what is left
            signal.signal(number, signal.SIG_DFL if handler is None else handler)


def spin_until(node: Node, stop: threading.Event,
               progress: Callable[[], int] | None = None) -> None:
    """Execute the node's callbacks until ``stop`` is set (checked every 0.1 s at least);
    then, given ``progress``, go on while it grows: what was already sent when the stop came
    (a recorder stopped after the nodes it records) is taken too, for at most
    :data:`DRAIN_S`.

    :param node: the node to spin
    :param stop: the event that ends spinning
    :param progress: a count of the work done (the messages recorded)
    """
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while not stop.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=STOP_CHECK_PERIOD_S)
        deadline = time.monotonic() + DRAIN_S
        while progress is not None and node.context.ok() and time.monotonic() < deadline:
            before = progress()
            executor.spin_once(timeout_sec=DRAIN_IDLE_S)
            if progress() == before:
                break  # nothing arrived for DRAIN_IDLE_S
    finally:
        executor.shutdown()


def run_recording(options: argparse.Namespace, args: list[str] | None) -> int:
    """Record until SIGINT or SIGTERM, then close the bag and print the counts.

    :param options: parsed command line
    :param args: command line for ``rclpy.init`` (ROS arguments)
    :return: exit code
    """
    output = options.output or default_output()
    with stop_requested_by_signals() as stop:
        try:
            writer = open_writer(output, options.storage)
        except RecorderError as error:
            print(f"{PROGRAM}: error: {error}", file=sys.stderr)
            return 2
        print(f"writing {output} ({options.storage})", flush=True)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        recorder = None
        try:
            recorder = BagRecorder(writer, options.topics, options.flush_interval)
            spin_until(recorder, stop, lambda: sum(recorder.counts.values()))
        finally:
            counts = dict(recorder.counts) if recorder is not None else {}
            sequences = dict(recorder.sequences) if recorder is not None else {}
            missing = recorder.missing_topics() if recorder is not None else []
            if recorder is not None:
                recorder.destroy_node()
            writer.close()
            rclpy.try_shutdown()
    for topic in missing:
        print(f"{topic}: not recorded (no publisher seen)")
    print_summary(counts, output, sequences)
    return 0


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ctr_record``.

    :param args: full command line including the program name (default ``sys.argv``)
    :return: exit code: 0, or 2 for bad usage (argparse, existing output, unreadable bag)
    """
    argv = remove_ros_args(args if args is not None else sys.argv)
    options = parse_arguments(argv[1:])
    if options.reindex is not None:
        return run_reindex(options.reindex)
    return run_recording(options, args)


if __name__ == "__main__":
    sys.exit(main())
