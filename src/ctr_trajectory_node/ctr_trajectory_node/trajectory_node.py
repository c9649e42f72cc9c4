"""Streams tip goals along a circle, a line or CSV waypoints (the generators of
``ctr_core.trajectories``, shared with ``training/follow_path.py``).

The current goal goes out on ``/ctr/goal`` and the whole path on ``/ctr/desired_path``, both
transient-local, so a controller or recorder that starts later still gets them. The goal
advances every ``period_s`` (default 0.2 s: 20 steps of a 100 Hz controller, as the paper's
20 steps per goal), with no feedback from the robot.
"""

from __future__ import annotations

from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ctr_core import trajectories
from ctr_core.parameters import ParameterError, boolean, choice, integer, real, vector
from ctr_ros_util import run_node

LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class TrajectoryNode(Node):
    """Publishes the goals of one path, one every ``period_s``."""

    def __init__(self) -> None:
        super().__init__("ctr_trajectory_node")
        declarations = (
            ("path", "circle", "circle | line | waypoints"),
            ("center", list(trajectories.DEFAULT_CIRCLE_CENTER), "circle centre [x, y, z] (m)"),
            ("radius", trajectories.DEFAULT_CIRCLE_RADIUS, "circle radius (m)"),
            ("normal", list(trajectories.DEFAULT_CIRCLE_NORMAL), "circle plane normal [x, y, z]"),
            ("start", list(trajectories.DEFAULT_LINE_START), "line start [x, y, z] (m)"),
            ("end", list(trajectories.DEFAULT_LINE_END), "line end [x, y, z] (m)"),
            ("n_points", trajectories.DEFAULT_POINTS, "goals on a circle or line"),
            ("waypoints_file", "", "CSV of x,y,z rows (m) for path waypoints"),
            ("period_s", 0.2, "time per goal (s); default 20 steps of a 100 Hz controller"),
            ("loop", True, "start over after the last goal; false: hold the last goal"),
            ("frame_id", "ctr_base", "frame of the goals (the robot base)"),
        )
        for name, default, description in declarations:
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, read_only=True, dynamic_typing=True))
        value = {name: parameter.value
                 for name, parameter in self.get_parameters_by_prefix("").items()}
        kind = choice("path", value["path"], [kind.value for kind in trajectories.PathKind])
        period = real("period_s", value["period_s"], 0.0, strict=True)
        self.loop = boolean("loop", value["loop"])
        self.frame_id = str(value["frame_id"]) or "ctr_base"
        try:
            self.points = trajectories.make_path(
                kind,
                center=vector("center", value["center"], 3),
                radius=real("radius", value["radius"], 0.0, strict=True),
                normal=vector("normal", value["normal"], 3),
                start=vector("start", value["start"], 3),
                end=vector("end", value["end"], 3),
                n_points=integer("n_points", value["n_points"], 2),
                waypoints_file=str(value["waypoints_file"]) or None,
            )
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self.index = 0
        self.goal_publisher = self.create_publisher(PointStamped, "/ctr/goal", LATCHED_QOS)
        self.path_publisher = self.create_publisher(Path, "/ctr/desired_path", LATCHED_QOS)
        self.timer = self.create_timer(period, self.timer_callback)
        self.publish_path()
        self.publish_goal()
        self.get_logger().info(
            f"{kind} path of {len(self.points)} goals, {period:g} s each"
            f"{', looping' if self.loop else ''}")

    def _stamped(self, point) -> PointStamped:
        message = PointStamped()
        message.header.stamp = self.get_clock().now().to_msg()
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

    def publish_goal(self) -> None:
        self.goal_publisher.publish(self._stamped(self.points[self.index]))

    def timer_callback(self) -> None:
        if self.index + 1 < len(self.points):
            self.index += 1
        elif self.loop:
            self.index = 0
        else:
            self.get_logger().info("path complete: holding the last goal", once=True)
            return
        self.publish_goal()


def main(args: list[str] | None = None) -> None:
    run_node(TrajectoryNode, "ctr_trajectory_node", args)


if __name__ == "__main__":
    main()
