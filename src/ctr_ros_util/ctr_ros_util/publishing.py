"""Publishers that count what they send, so that a run can be checked against its bag."""

from __future__ import annotations

from collections import Counter

from rclpy.node import Node


class CountedPublisher:
    """An rclpy publisher whose every :meth:`publish` is counted in ``counts[topic]``; any
    other attribute is the publisher's. :func:`ctr_ros_util.run_node` prints the counts of a
    node's counted publishers when it ends (``published: TOPIC N, ...``), which a recorder's
    per-topic publication sequence numbers can be checked against."""

    def __init__(self, publisher, counts: Counter) -> None:
        self._publisher = publisher
        self._counts = counts
        self._topic = publisher.topic_name
        counts.setdefault(self._topic, 0)

    def publish(self, message) -> None:
        # Counted first: a Ctrl-C that lands during the publish call raises KeyboardInterrupt
        # as the call returns, after the message went out, and counting after the call would
        # then miss it. An error of the publish itself (nothing sent) is taken back.
        self._counts[self._topic] += 1
        try:
            self._publisher.publish(message)
        except Exception:
            self._counts[self._topic] -= 1
            raise

    def __getattr__(self, name: str):
        return getattr(self._publisher, name)


def create_counted_publisher(node: Node, message_type, topic: str, qos) -> CountedPublisher:
    """``node.create_publisher(message_type, topic, qos)``, counted in
    ``node.published_counts`` (created on first use)."""
    counts = vars(node).setdefault("published_counts", Counter())
    return CountedPublisher(node.create_publisher(message_type, topic, qos), counts)


def published_line(node: Node) -> str | None:
    """``published: TOPIC N, ...`` of the node's counted publishers, or None if it has none."""
    counts = vars(node).get("published_counts")
    if not counts:
        return None
    return "published: " + ", ".join(f"{topic} {count}" for topic, count in sorted(
        counts.items()))
