"""Streams tip goals along a circle, a line or CSV waypoints (the generators of
``ctr_core.trajectories``, shared with ``ctr-follow-path``).

The goals go out on ``/ctr/goal`` and the whole path on ``/ctr/desired_path``, both
transient-local, so a controller or recorder that starts later still gets them. The goal
advances every ``period_s`` (default 0.2 s: 20 steps of a 100 Hz controller, as the paper's
20 steps per goal) on the ROS clock (sim time with ``use_sim_time``), with no feedback from
the robot. Goal i is stamped with the time it is due, T0 + i ``period_s`` (T0: the first
valid clock time), and sent ``lead_s`` ahead (at least one period), so that the controller,
which takes a goal at its stamp, has it in time even on a sim clock that runs faster than real
time on a loaded machine. A node held up for longer than a period (a clock that jumped, a
loaded machine) sends every goal whose time to be sent has come, so the lead holds.
"""

from __future__ import annotations

from functools import partial
import math

from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time

from ctr_core import trajectories
from ctr_core.parameters import ParameterError
from ctr_core.settings import Schema, Setting
from ctr_ros_util import create_counted_publisher, declare_settings, run_node

LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_POLL_S = 0.01  # how often to look for a valid clock at start (wall s)
GOAL_HISTORY = 1000  # goals kept for late transient-local subscribers: 200 s at 0.2 s a goal
RESEND_S = 0.1  # how often the first goals go again while the clock stands (wall s)


PARAMETERS = Schema(
    "ctr_trajectory_node",
    Setting("path", trajectories.PathKind.CIRCLE.value, "the path", kind="choice",
            choices=tuple(kind.value for kind in trajectories.PathKind)),
    Setting("center", trajectories.DEFAULT_CIRCLE_CENTER, "circle centre [x, y, z] (m)",
            kind="vector", size=3),
    Setting("radius", trajectories.DEFAULT_CIRCLE_RADIUS, "circle radius", "m", 0.0,
            strict=True),
    Setting("normal", trajectories.DEFAULT_CIRCLE_NORMAL, "circle plane normal [x, y, z]",
            kind="vector", size=3),
    Setting("start", trajectories.DEFAULT_LINE_START, "line start [x, y, z] (m)",
            kind="vector", size=3),
    Setting("end", trajectories.DEFAULT_LINE_END, "line end [x, y, z] (m)", kind="vector",
            size=3),
    Setting("n_points", trajectories.DEFAULT_POINTS, "goals on a circle or line",
            kind="integer", minimum=2),
    Setting("waypoints_file", "", "CSV of x,y,z rows (m) for path waypoints", kind="text"),
    Setting("period_s", 0.2, "time per goal; 20 steps of a 100 Hz controller, as the paper's "
            "20 steps per goal", "s", 0.0, strict=True),
    Setting("loop", True, "start over after the last goal; false: hold the last goal",
            kind="boolean"),
    Setting("lead_s", 1.0, "how long before it is due each goal is sent (at least one "
            "period)", "s", 0.0),
    Setting("frame_id", "ctr_base", "frame of the goals (the robot base)", kind="text"),
)


class TrajectoryNode(Node):
    """Publishes the goals of one path, one every ``period_s``."""

    def __init__(self) -> None:
        super().__init__("ctr_trajectory_node")
        value = declare_settings(self, PARAMETERS)
        period = value["period_s"]
        self.loop = value["loop"]
        self.frame_id = value["frame_id"] or "ctr_base"
        try:
            self.points = trajectories.make_path(
                value["path"], center=value["center"], radius=value["radius"],
                normal=value["normal"], start=value["start"], end=value["end"],
                n_points=value["n_points"], waypoints_file=value["waypoints_file"] or None)
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self.period_ns = int(round(period * 1e9))
        # Goals sent ahead: those due within lead_s, and at least the next one.
        self.ahead = max(1, math.ceil(value["lead_s"] / period - 1e-9))
        self.sent = 0  # goals sent so far; goal i is due at start + i period
        self.start_ns: int | None = None
        # Latched, the stream so far: a transient-local subscriber that starts late (a
        # recorder that discovers the topic a second after the first goals) gets every goal,
        # the one in force and those sent ahead last; volatile ones (the policy node) only new.
        goal_qos = QoSProfile(depth=max(GOAL_HISTORY, self.ahead + 1),
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        publisher = partial(create_counted_publisher, self)  # counted: see run_node
        self.goal_publisher = publisher(PointStamped, "/ctr/goal", goal_qos)
        self.path_publisher = publisher(Path, "/ctr/desired_path", LATCHED_QOS)
        self.timer = None
        self.resend_timer = None
        self.first_goals: list[PointStamped | None] = []
        # On sim time the clock reads zero until /clock has come: wait for it on wall time.
        self.start_timer = self.create_timer(CLOCK_POLL_S, self.start_callback,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.description = (f"{value['path']} path of {len(self.points)} goals, {period:g} s each"
                            f"{', looping' if self.loop else ''}")
        self.start_callback()

    def start_callback(self) -> None:
        """Start the path at the first valid clock time: the path, the goals due within the
        lead, then one goal a period."""
        now = self.get_clock().now().nanoseconds
        if self.start_ns is not None or now <= 0:
            return
        self.start_timer.cancel()
        self.start_ns = now
        self.publish_path()
        self.first_goals = self.publish_due_goals(now)
        self.timer = self.create_timer(self.period_ns * 1e-9, self.timer_callback)
        self.resend_timer = self.create_timer(RESEND_S, self.resend_callback,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(self.description)

    def resend_callback(self) -> None:
        """Send the first goals again while the clock stands at the start. A lockstep sim
        clock does not move before the controller has a goal, and a controller that matched
        after they were sent would otherwise never get one."""
        if self.get_clock().now().nanoseconds != self.start_ns:
            self.resend_timer.cancel()
            return
        for message in self.first_goals:
            if message is not None:
                self.goal_publisher.publish(message)

    def _stamped(self, point, stamp_ns: int | None = None) -> PointStamped:
        message = PointStamped()
        message.header.stamp = (self.get_clock().now() if stamp_ns is None
                                else Time(nanoseconds=stamp_ns)).to_msg()
        message.header.frame_id = self.frame_id
        message.point.x, message.point.y, message.point.z = (float(v) for v in point)
        return message

    def publish_path(self) -> None:
        path = Path()
        path.header.stamp = self.get_clock().now().to_msg()
        path.header.frame_id = self.frame_id
        for point in self.points:
            pose = PoseStamped()
            pose.header = path.header
            pose.pose.position = self._stamped(point).point
            pose.pose.orientation.w = 1.0
            path.poses.append(pose)
        self.path_publisher.publish(path)

    def publish_goal(self) -> PointStamped | None:
        """Send the next goal, stamped with the time it is due; past the last goal, start over
        (``loop``) or hold it (None: nothing sent)."""
        index = self.sent
        if index >= len(self.points):
            if not self.loop:
                self.get_logger().info("path complete: the last goal is sent, and held",
                                       once=True)
                return None
            index %= len(self.points)
        message = self._stamped(self.points[index], self.start_ns + self.sent * self.period_ns)
        self.goal_publisher.publish(message)
        self.sent += 1
        return message

    def publish_due_goals(self, now_ns: int) -> list[PointStamped | None]:
        """Send every goal due within the lead of ``now_ns`` that is not sent yet. A ROS timer
        that fell more than a period behind calls back once and skips the periods it missed:
        counting by the clock instead keeps each goal ``lead_s`` ahead."""
        sent = []
        while self.start_ns + (self.sent - self.ahead) * self.period_ns <= now_ns:
            message = self.publish_goal()
            sent.append(message)
            if message is None:
                break  # the path is complete and held
        return sent

    def timer_callback(self) -> None:
        self.publish_due_goals(self.get_clock().now().nanoseconds)


def main(args: list[str] | None = None) -> None:
    run_node(TrajectoryNode, "ctr_trajectory_node", args)


if __name__ == "__main__":
    main()
