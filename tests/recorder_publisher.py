"""Publisher for tests/test_recorder.py (run with the venv's python, as its own process).

Publishes, on the topics chosen with ``--topics``:

- ``/ctr/desired_path`` (nav_msgs/Path, reliable, transient local depth 1): once, at start,
  then prints ``path published``;
- ``/ctr/joint_states`` (sensor_msgs/JointState, best effort) and ``/ctr/joint_delta``
  (ctr_interfaces/JointDelta, reliable): ``--count`` messages each, once every one of their
  publishers has a subscriber, then prints ``published N``. Message ``i`` has the values of
  :func:`joint_delta_values` and :func:`joint_positions`.

With ``--volatile-path``, once the path has a subscriber, it also publishes
``/ctr/desired_path`` from a second, volatile publisher, once that has a subscriber (a
transient-local subscription does not match it), then once more from the transient-local
one, and prints ``paths published``.

With ``--stream-rate`` it then keeps publishing JointState at that rate, message ``i`` of
the stream with the values of ``joint_positions(STREAM_OFFSET + i)``, i = 1, 2, ... (so that
a best-effort subscriber that matched late still gets some). It stays alive until SIGINT,
SIGTERM or SIGKILL.

The publisher waits for a matched subscription on its side only; a best-effort message sent
before the subscriber's side has matched too is lost, so only the reliable topics arrive
complete for sure.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from ctr_interfaces.msg import JointDelta
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import JointState

TOPICS = ("desired_path", "joint_states", "joint_delta")
PATH_POSES = 3
MATCH_TIMEOUT_S = 20.0
STREAM_OFFSET = 10_000


def joint_delta_values(index: int) -> tuple[list[float], list[float]]:
    """Translation and rotation deltas of the JointDelta message number ``index``."""
    return ([index * 1e-4, -index * 1e-4, 0.5], [index * 1e-3, 0.25, -index * 1e-3])


def joint_positions(index: int) -> list[float]:
    """Positions of the JointState message number ``index``."""
    return [float(index), 0.1, 0.2, 0.3, 0.4, 0.5]


class SamplePublisher(Node):
    """Publishers of the chosen topics."""

    def __init__(self, topics: list[str]) -> None:
        super().__init__("publish_for_test")
        self.publishers_by_topic = {}
        if "desired_path" in topics:
            self.publishers_by_topic["desired_path"] = self.create_publisher(
                Path, "/ctr/desired_path", QoSProfile(
                    depth=1, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
        if "joint_states" in topics:
            self.publishers_by_topic["joint_states"] = self.create_publisher(
                JointState, "/ctr/joint_states", qos_profile_sensor_data)
        if "joint_delta" in topics:
            self.publishers_by_topic["joint_delta"] = self.create_publisher(
                JointDelta, "/ctr/joint_delta", QoSProfile(
                    depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.stream_index = 0

    def publish_path(self) -> None:
        path = Path()
        path.header.frame_id = "base"
        for index in range(PATH_POSES):
            pose = PoseStamped()
            pose.pose.position.z = 0.01 * index
            path.poses.append(pose)
        self.publishers_by_topic["desired_path"].publish(path)

    def wait_for_subscriber(self, publisher) -> None:
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no subscriber within {MATCH_TIMEOUT_S} s")
            rclpy.spin_once(self, timeout_sec=0.05)

    def wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        streams = [self.publishers_by_topic[name] for name in ("joint_states", "joint_delta")
                   if name in self.publishers_by_topic]
        while not all(publisher.get_subscription_count() > 0 for publisher in streams):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no subscriber within {MATCH_TIMEOUT_S} s")
            rclpy.spin_once(self, timeout_sec=0.05)

    def publish_joint_state(self, index: int) -> None:
        if "joint_states" in self.publishers_by_topic:
            message = JointState()
            message.header.stamp = self.get_clock().now().to_msg()
            message.name = [f"joint_{k}" for k in range(6)]
            message.position = joint_positions(index)
            self.publishers_by_topic["joint_states"].publish(message)

    def publish_joint_delta(self, index: int) -> None:
        if "joint_delta" in self.publishers_by_topic:
            message = JointDelta()
            message.header.stamp = self.get_clock().now().to_msg()
            message.delta_translation, message.delta_rotation = joint_delta_values(index)
            self.publishers_by_topic["joint_delta"].publish(message)

    def stream_callback(self) -> None:
        self.stream_index += 1
        self.publish_joint_state(STREAM_OFFSET + self.stream_index)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--topics", nargs="+", choices=TOPICS, default=list(TOPICS))
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--rate", type=float, default=200.0, help="Hz of the counted messages")
    parser.add_argument("--stream-rate", type=float, default=0.0, help="Hz; 0: no stream")
    parser.add_argument("--volatile-path", action="store_true")
    options = parser.parse_args()
    rclpy.init()
    node = SamplePublisher(options.topics)
    try:
        if "desired_path" in options.topics:
            node.publish_path()
            print("path published", flush=True)
        if options.volatile_path:
            latched = node.publishers_by_topic["desired_path"]
            node.wait_for_subscriber(latched)
            volatile = node.create_publisher(Path, "/ctr/desired_path", QoSProfile(
                depth=10, reliability=ReliabilityPolicy.RELIABLE))
            node.wait_for_subscriber(volatile)
            node.publishers_by_topic["desired_path"] = volatile
            node.publish_path()
            node.publishers_by_topic["desired_path"] = latched
            node.publish_path()
            print("paths published", flush=True)
        if {"joint_states", "joint_delta"} & set(options.topics):
            node.wait_for_subscribers()
            for index in range(options.count):
                node.publish_joint_state(index)
                node.publish_joint_delta(index)
                time.sleep(1.0 / options.rate)
            print(f"published {options.count}", flush=True)
        if options.stream_rate > 0:
            node.create_timer(1.0 / options.stream_rate, node.stream_callback)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
