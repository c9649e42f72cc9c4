"""Tests of the bag recorder ``ctr_record`` (ctr_bringup.record), nodes as separate processes.

The publisher is tests/recorder_publisher.py. Tests wait for the recorder's ``recording``
lines, the publisher waits for subscribers, and the end of recording is detected on disk
(the recorder flushes every ``--flush-interval`` s), never by sleeping alone.

What is exact and what is not: the bag must hold exactly what the recorder counted (its
printed counts), and the reliable topics (``/ctr/joint_delta``, the transient-local
``/ctr/desired_path``) exactly what was published. A best-effort topic (``/ctr/joint_states``)
may lose messages, e.g. those sent before the recorder's side of the match (the publisher
only sees its own side) or under load; of it the tests require at least one message, in
publishing order, each with the values published. The recorder records every ``/ctr/``
topic, so its processes run in a ROS domain that no other node on this machine uses.
"""

from __future__ import annotations

import functools
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from contextlib import closing
from pathlib import Path
from types import SimpleNamespace

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from recorder_publisher import PATH_POSES, STREAM_OFFSET, joint_delta_values, joint_positions
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ctr_ros_util.harness import NodeProcess, executable, ros_env, unused_domain_id

from ctr_bringup.bag_recovery import RecoveredTopic, scan_mcap
from ctr_bringup.record import (BagRecorder, TypeResolutionError, find_definition_file,
                                flush_to_os, import_message_class, main, register_type,
                                stop_requested_by_signals, subscription_qos)

PUBLISHER = str(Path(__file__).with_name("recorder_publisher.py"))
COUNT = 20
TYPES = {
    "/ctr/desired_path": "nav_msgs/msg/Path",
    "/ctr/joint_delta": "ctr_interfaces/msg/JointDelta",
    "/ctr/joint_states": "sensor_msgs/msg/JointState",
}
RELIABLE_COUNTS = {"/ctr/desired_path": 1, "/ctr/joint_delta": COUNT}
BEST_EFFORT_TOPIC = "/ctr/joint_states"
FLUSH_TIMEOUT_S = 30.0


@functools.cache
def domain() -> dict[str, str]:
    """``ROS_DOMAIN_ID`` of this module's ROS processes: one no node here uses (picked once)."""
    return {"ROS_DOMAIN_ID": unused_domain_id()}


def start_publisher(*options: str) -> NodeProcess:
    return NodeProcess([sys.executable, PUBLISHER, *options], name="publisher", **domain())


def start_recorder(bag: Path, *options: str) -> NodeProcess:
    recorder = NodeProcess([executable("ctr_record"), "-o", str(bag), *options],
                           name="ctr_record", **domain())
    recorder.wait_for(r"^writing ")
    return recorder


def wait_for_recording(recorder: NodeProcess, types: dict[str, str] = TYPES) -> None:
    for topic, msgtype in types.items():
        recorder.wait_for(rf"^recording {re.escape(topic)} \[{re.escape(msgtype)}\]$")


def flushed_counts(bag: Path) -> dict[str, int]:
    """Messages per topic on disk now, while the recorder may still be writing."""
    mcap = bag / f"{bag.name}.mcap"
    if mcap.exists():
        if mcap.stat().st_size == 0:
            return {}
        topics: dict[int, str] = {}
        counts: Counter[str] = Counter()
        for item in scan_mcap(mcap):
            if isinstance(item, RecoveredTopic):
                topics[item.key] = item.topic
            else:
                counts[topics[item.key]] += 1
        return dict(counts)
    database = bag / f"{bag.name}.db3"
    with closing(sqlite3.connect(f"file:{database}?mode=ro", uri=True)) as connection:
        return dict(connection.execute(
            "SELECT topics.name, count(*) FROM messages JOIN topics "
            "ON messages.topic_id = topics.id GROUP BY topics.name").fetchall())


def wait_for_flushed(bag: Path, condition: Callable[[dict[str, int]], bool], what: str,
                     timeout: float = FLUSH_TIMEOUT_S) -> dict[str, int]:
    """Poll :func:`flushed_counts` until ``condition`` holds for them; return them."""
    deadline = time.monotonic() + timeout
    while True:
        counts = flushed_counts(bag)
        if condition(counts):
            return counts
        if time.monotonic() > deadline:
            raise TimeoutError(f"not within {timeout} s: {what}; on disk now: {counts}")
        time.sleep(0.05)


def every_topic_flushed(counts: dict[str, int]) -> bool:
    """The reliable topics complete, and at least one best-effort message."""
    return (all(counts.get(topic) == count for topic, count in RELIABLE_COUNTS.items())
            and counts.get(BEST_EFFORT_TOPIC, 0) >= 1)


def check_counts(counts: dict[str, int]) -> None:
    """Every topic; the reliable ones exactly as published, the best-effort one not empty."""
    assert counts.keys() == TYPES.keys(), counts
    assert {topic: counts[topic] for topic in RELIABLE_COUNTS} == RELIABLE_COUNTS, counts
    assert counts[BEST_EFFORT_TOPIC] >= 1, counts


def printed_counts(output: str) -> tuple[dict[str, int], int]:
    counts = {topic: int(count)
              for topic, count in re.findall(r"^(/\S+): (\d+) messages(?: \(.*\))?$", output,
                                             re.M)}
    total = re.search(r"^total: (\d+) messages in ", output, re.M)
    assert total, output
    return counts, int(total.group(1))


def read_bag(bag: Path) -> tuple[dict[str, str], dict[str, list], dict[str, list]]:
    """Types, deserialized messages and offered QoS per topic, read back with rosbags."""
    messages: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {connection.topic: connection.msgtype for connection in reader.connections}
        qos = {connection.topic: connection.ext.offered_qos_profiles
               for connection in reader.connections}
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    return types, messages, qos


def check_published_data(messages: dict[str, list]) -> None:
    """Reliable topics: all messages, in order. Best effort: a subsequence of what was sent."""
    deltas = messages["/ctr/joint_delta"]
    assert [(list(m.delta_translation), list(m.delta_rotation)) for m in deltas] == [
        joint_delta_values(index) for index in range(COUNT)]
    (path,) = messages["/ctr/desired_path"]
    assert len(path.poses) == PATH_POSES
    states = messages[BEST_EFFORT_TOPIC]
    indices = [int(m.position[0]) for m in states]
    assert indices == sorted(set(indices)), indices  # in publishing order, none twice
    assert all(index < COUNT or index > STREAM_OFFSET for index in indices), indices
    assert [list(m.position) for m in states] == [joint_positions(i) for i in indices]


def check_offered_qos(qos: dict[str, list]) -> None:
    assert qos["/ctr/joint_states"][0].reliability == QosReliability.BEST_EFFORT
    assert qos["/ctr/desired_path"][0].durability == QosDurability.TRANSIENT_LOCAL
    assert qos["/ctr/joint_delta"][0].reliability == QosReliability.RELIABLE


@pytest.mark.parametrize(("storage", "stop_signal"), [("mcap", signal.SIGINT),
                                                      ("sqlite3", signal.SIGTERM)])
def test_signal_closes_a_complete_bag(tmp_path: Path, storage: str, stop_signal: int) -> None:
    bag = tmp_path / "bag"
    # The JointState stream goes on while the recorder stops: the bag must still hold
    # exactly the messages the recorder counted.
    with start_publisher("--count", str(COUNT), "--stream-rate", "20") as publisher:
        publisher.wait_for("^path published$")
        with start_recorder(bag, "-s", storage, "--flush-interval", "0.2") as recorder:
            wait_for_recording(recorder)
            publisher.wait_for(f"^published {COUNT}$")
            wait_for_flushed(bag, every_topic_flushed, "every topic on disk")
            assert recorder.stop(stop_signal) == 0, recorder.output
    assert "Traceback" not in recorder.output
    counts, total = printed_counts(recorder.output)
    check_counts(counts)
    assert total == sum(counts.values())
    # The reliable topics by their publication numbers: none published before the
    # recording (the publisher waited for it), none lost.
    for topic in RELIABLE_COUNTS:
        assert re.search(rf"^{re.escape(topic)}: \d+ messages \(0 published before the "
                         r"recording, 0 lost\)$", recorder.output, re.M), recorder.output
    assert (bag / "metadata.yaml").is_file()
    with Reader(bag) as reader:
        assert reader.message_count == total
        assert {c.topic: c.msgcount for c in reader.connections} == counts
    types, messages, qos = read_bag(bag)
    assert types == TYPES
    assert {topic: len(items) for topic, items in messages.items()} == counts
    check_published_data(messages)
    check_offered_qos(qos)


def test_a_publisher_the_first_subscription_cannot_match_is_recorded_too(
        tmp_path: Path) -> None:
    """A volatile publisher joins a transient-local topic: the recorder subscribes again (a
    transient-local subscription does not match it) and writes each message once, also those
    both subscriptions receive."""
    bag = tmp_path / "bag"
    with start_publisher("--topics", "desired_path", "--volatile-path") as publisher:
        publisher.wait_for("^path published$")
        with start_recorder(bag, "--flush-interval", "0.2") as recorder:
            wait_for_recording(recorder, {"/ctr/desired_path": TYPES["/ctr/desired_path"]})
            publisher.wait_for("^paths published$")
            wait_for_flushed(bag, lambda counts: counts.get("/ctr/desired_path") == 3,
                             "the three paths on disk")
            assert recorder.stop(signal.SIGINT) == 0, recorder.output
    assert "subscribed again (reliable, volatile)" in recorder.output
    assert printed_counts(recorder.output) == ({"/ctr/desired_path": 3}, 3)
    assert "(several publishers: publications not checked)" in recorder.output
    _, messages, _ = read_bag(bag)
    assert len(messages["/ctr/desired_path"]) == 3


def test_topic_appearing_later_is_recorded(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with start_recorder(bag, "--flush-interval", "0.2") as recorder:
        with start_publisher("--topics", "joint_delta", "--count", "5") as publisher:
            wait_for_recording(recorder, {"/ctr/joint_delta": TYPES["/ctr/joint_delta"]})
            publisher.wait_for("^published 5$")
            wait_for_flushed(bag, lambda counts: counts == {"/ctr/joint_delta": 5},
                             "late topic on disk")
            assert recorder.stop(signal.SIGINT) == 0, recorder.output
    assert printed_counts(recorder.output) == ({"/ctr/joint_delta": 5}, 5)
    types, messages, _ = read_bag(bag)
    assert types == {"/ctr/joint_delta": "ctr_interfaces/msg/JointDelta"}
    assert [list(m.delta_translation) for m in messages["/ctr/joint_delta"]] == [
        joint_delta_values(index)[0] for index in range(5)]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_then_reindex_keeps_what_was_flushed(tmp_path: Path, storage: str,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """What a killed recorder leaves: every message on disk before the kill, once reindexed."""
    bag = tmp_path / "bag"
    # Both start at once (the signal test covers a path latched before the recorder starts).
    with (start_publisher("--count", str(COUNT), "--stream-rate", "100") as publisher,
          start_recorder(bag, "-s", storage) as recorder):  # default flush interval, 1 s
        wait_for_recording(recorder)
        publisher.wait_for(f"^published {COUNT}$")
        on_disk = wait_for_flushed(bag, every_topic_flushed, "every topic flushed")
        assert recorder.stop(signal.SIGKILL) == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(FileNotFoundError):
        Reader(bag)
    if storage == "mcap":
        with pytest.raises(ReaderError, match="magic"):
            Reader(bag / "bag.mcap").open()

    result = subprocess.run([executable("ctr_record"), "--reindex", str(bag)], env=ros_env(),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    types, messages, qos = read_bag(bag)
    counts = {topic: len(items) for topic, items in messages.items()}
    assert types == TYPES
    check_counts(counts)
    assert all(counts[topic] >= on_disk[topic] for topic in TYPES), (counts, on_disk)
    assert printed_counts(result.stdout) == (counts, sum(counts.values()))
    check_published_data(messages)
    check_offered_qos(qos)
    storage_file = {"mcap": "bag.mcap", "sqlite3": "bag.db3"}[storage]
    assert sorted(path.name for path in bag.iterdir()) == [storage_file, "metadata.yaml"]
    capsys.readouterr()
    assert main(["ctr_record", "--reindex", str(bag)]) == 0
    assert "nothing to do" in capsys.readouterr().out


KILLED_WRITER = """
import sys, time
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
store = get_typestore(Stores.ROS2_JAZZY)
for name in ("MCAP", "SQLITE3"):
    writer = Writer(f"{sys.argv[1]}/{name}", version=9, storage_plugin=StoragePlugin[name])
    writer.open()
    connection = writer.add_connection("/ctr/x", "std_msgs/msg/Int32", typestore=store)
    for value in range(100):
        data = store.serialize_cdr(store.types["std_msgs/msg/Int32"](value),
                                   "std_msgs/msg/Int32")
        writer.write(connection, 1000 + value, data)
print("written", flush=True)
time.sleep(60)
"""


def test_plain_rosbags_writer_loses_everything_when_killed(tmp_path: Path) -> None:
    """Why the recorder flushes: the docstring's claim about rosbags 0.11.9 itself."""
    with NodeProcess([sys.executable, "-c", KILLED_WRITER, str(tmp_path)]) as writer:
        writer.wait_for("^written$")
        writer.stop(signal.SIGKILL)
    assert (tmp_path / "MCAP" / "MCAP.mcap").stat().st_size == 0
    database = tmp_path / "SQLITE3" / "SQLITE3.db3"
    with closing(sqlite3.connect(database)) as connection:  # rolls back a hot journal
        assert connection.execute("SELECT count(*) FROM messages").fetchone() == (0,)


SPILLING_WRITER = """
import sys, time
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from ctr_bringup.record import flush_to_os
store = get_typestore(Stores.ROS2_JAZZY)
writer = Writer(sys.argv[1], version=9, storage_plugin=StoragePlugin.SQLITE3)
writer.open()
connection = writer.add_connection("/ctr/text", "std_msgs/msg/String", typestore=store)
for value in range(5050):  # 50 committed, then 5 MB uncommitted: more than sqlite's cache
    data = store.serialize_cdr(store.types["std_msgs/msg/String"](str(value) * 500),
                               "std_msgs/msg/String")
    writer.write(connection, 1000 + value, data)
    if value == 49:
        flush_to_os(writer)
print("written", flush=True)
time.sleep(60)
"""


def test_reindex_rolls_back_the_open_sqlite_transaction(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with NodeProcess([sys.executable, "-c", SPILLING_WRITER, str(bag)]) as writer:
        writer.wait_for("^written$", timeout=60)
        writer.stop(signal.SIGKILL)
    assert (bag / "bag.db3-journal").exists()
    assert main(["ctr_record", "--reindex", str(bag)]) == 0
    assert sorted(path.name for path in bag.iterdir()) == ["bag.db3", "metadata.yaml"]
    with Reader(bag) as reader:
        values = [get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(raw, "std_msgs/msg/String")
                  .data for _, _, raw in reader.messages()]
    assert values == [str(value) * 500 for value in range(50)]


def test_reindex_drops_only_what_follows_the_last_flush(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(tmp_path / "source", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection("/ctr/x", "std_msgs/msg/Int32", typestore=store)
    flushed_ends = []
    for value in range(30):
        writer.write(connection, 1000 + value, store.serialize_cdr(
            store.types["std_msgs/msg/Int32"](value), "std_msgs/msg/Int32"))
        if value % 10 == 9:
            flush_to_os(writer)
            flushed_ends.append(writer.storage.bio.tell())
    killed = (tmp_path / "source" / "source.mcap").read_bytes()  # as a kill would leave it
    writer.close()
    first, second, third = flushed_ends
    for cut, expected in [(first, 10), (first + 5, 10), (first + 100, 10), (second, 20),
                          (third, 30)]:
        bag = tmp_path / f"cut_{cut}"
        bag.mkdir()
        (bag / f"{bag.name}.mcap").write_bytes(killed[:cut])
        assert main(["ctr_record", "--reindex", str(bag)]) == 0
        with Reader(bag) as reader:
            assert [(timestamp, store.deserialize_cdr(raw, "std_msgs/msg/Int32").data)
                    for _, timestamp, raw in reader.messages()] == [
                        (1000 + value, value) for value in range(expected)]


def test_existing_output_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    result = subprocess.run([executable("ctr_record"), "-o", str(bag)], env=ros_env(),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.splitlines() == [
        f"ctr_record: error: output {bag} exists already; choose another with -o"]
    assert list(bag.iterdir()) == []


@pytest.mark.parametrize(("arguments", "message"), [
    (["-s", "rosbag"], "invalid choice: 'rosbag'"),
    (["--flush-interval", "0"], "must be > 0 s"),
    (["--reindex", "bag", "/ctr/x"], "--reindex takes no TOPIC"),
])
def test_bad_arguments_are_argparse_errors(capsys: pytest.CaptureFixture[str],
                                           arguments: list[str], message: str) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["ctr_record", *arguments])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_stop_signals_only_set_a_flag() -> None:
    """SIGINT and SIGTERM neither raise nor kill while recording; the handlers come back."""
    before = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    for number in before:
        with stop_requested_by_signals() as stop:
            os.kill(os.getpid(), number)  # the handler runs before kill returns to Python
            assert stop.is_set()
    assert {number: signal.getsignal(number) for number in before} == before


def test_reindex_of_a_missing_bag_is_one_line(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ctr_record", "--reindex", str(tmp_path / "nothing")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"ctr_record: error: {tmp_path / 'nothing'} is not a bag directory"]


def test_custom_type_definition_matches_rosidl() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    register_type(store, "ctr_interfaces/msg/JointDelta")
    description = find_definition_file("ctr_interfaces/msg/JointDelta").with_suffix(".json")
    hashes = json.loads(description.read_text())["type_hashes"]
    assert store.hash_rihs01("ctr_interfaces/msg/JointDelta") == hashes[0]["hash_string"]
    with pytest.raises(TypeResolutionError, match="cannot import"):
        import_message_class("no_such_package/msg/Nothing")
    with pytest.raises(TypeResolutionError, match="no definition file"):
        register_type(store, "no_such_package/msg/Nothing")


def test_subscription_qos_matches_publishers() -> None:
    def endpoints(*profiles: QoSProfile) -> list[SimpleNamespace]:
        return [SimpleNamespace(qos_profile=profile) for profile in profiles]

    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    cases = [((qos_profile_sensor_data,), ReliabilityPolicy.BEST_EFFORT,
              DurabilityPolicy.VOLATILE),
             ((latched,), ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL),
             ((latched, reliable), ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE),
             ((reliable, qos_profile_sensor_data), ReliabilityPolicy.BEST_EFFORT,
              DurabilityPolicy.VOLATILE)]
    for profiles, reliability, durability in cases:
        qos = subscription_qos(endpoints(*profiles))
        assert (qos.reliability, qos.durability, qos.depth) == (reliability, durability, 1000)


def test_unresolvable_type_is_skipped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name, value in ros_env(**domain()).items():
        if name.startswith("ROS_"):
            monkeypatch.setenv(name, value)
    context = rclpy.Context()
    rclpy.init(context=context)
    writer = Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        recorder = BagRecorder(writer, context=context)
        recorder.try_record("/ctr/odd", ["no_such_package/msg/Nothing"])
        recorder.try_record("/ctr/two_types", ["std_msgs/msg/Int32", "std_msgs/msg/Int64"])
        assert recorder.skipped == {"/ctr/odd", "/ctr/two_types"}
        assert not recorder.recorded and not writer.connections
        recorder.destroy_node()
    finally:
        writer.close()
        rclpy.try_shutdown(context=context)


def test_publication_numbers_tell_what_came_before_the_recording_and_what_was_lost() -> None:
    from ctr_bringup.record import PublicationSequence

    sequence = PublicationSequence()
    for number in (4, 5, 7, 8, 1, 2):  # 3 before the recording, 6 lost, then a restart
        sequence.note(number)
    assert (sequence.received, sequence.before, sequence.lost, sequence.restarts,
            sequence.last) == (6, 3, 1, 1, 2)
    assert sequence.describe() == " (3 published before the recording, 1 lost, 1 publisher " \
        "restarts)"
    sequence.mixed = True
    assert sequence.describe() == " (several publishers: publications not checked)"
    unnumbered = PublicationSequence()
    unnumbered.note(None)
    assert unnumbered.describe() == " (no publication numbers: not checked)"


def test_bag_problems_set_published_counts_against_the_recorders() -> None:
    from ctr_bringup.record import bag_problems

    output = "\n".join([
        "[sim] ctr_sim_node: published: /ctr/joint_states 100, /ctr/tip_pose_true 100",
        "[policy] ctr_policy_node: published: /ctr/status 50",
        "[record] /ctr/joint_states: 90 messages (5 published before the recording, 5 lost, "
        "best effort)",
        "[record] /ctr/tip_pose_true: 95 messages (5 published before the recording, 0 lost)",
        "[record] /ctr/status: 48 messages (0 published before the recording, 0 lost)",
        "[record] /ctr/goal: 7 messages (several publishers: publications not checked)",
    ])
    assert bag_problems(output) == [
        "/ctr/joint_states: 5 messages lost after the recording began",
        "/ctr/status: 50 published, but 0 before the recording + 48 recorded + 0 lost = 48"]
    assert bag_problems(output, best_effort=False) == bag_problems(output)[1:]
