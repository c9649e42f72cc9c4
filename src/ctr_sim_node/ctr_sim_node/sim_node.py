"""Simulated concentric tube robot: applies joint deltas, publishes joints, tip and shape.

Each ``/ctr/joint_delta`` command is applied when it arrives, through ``ctr_core``'s
:class:`~ctr_core.simulation.SimulatedRobot` (limited per step, split into substeps,
projected onto eqs. 3-4, solved by continuation). The state (measured joints and tip, true
tip, one stamp) is published at ``rate_hz``, as a robot's sensors would: a controller that
steps on each state it receives runs at that rate, and each state shows every command
received before it.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from ctr_core import InvalidJointsError, RobotDescriptionError, load_robot
from ctr_core.joints import JOINT_NAMES
from ctr_core.kernels import warm_up_announced
from ctr_core.parameters import ParameterError, integer, real, vector
from ctr_core.simulation import SensorNoise, SimulatedRobot, StepLimits
from ctr_interfaces.msg import JointDelta
from ctr_interfaces.srv import Reset
from ctr_ros_util import run_node

PAPER_NOISE = SensorNoise.paper()
COMMAND_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
TRUE_STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SHAPE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
TUBE_COLOURS = ((0.85, 0.33, 0.10), (0.00, 0.45, 0.74), (0.47, 0.67, 0.19))


def _descriptor(description: str) -> ParameterDescriptor:
    # Dynamic typing: `rate_hz:=100` (an integer) must work as well as `rate_hz:=100.0`; the
    # node converts and checks every value itself, naming the parameter in the error.
    return ParameterDescriptor(description=description, read_only=True, dynamic_typing=True)


class SimNode(Node):
    """ROS adapter of :class:`ctr_core.simulation.SimulatedRobot`."""

    def __init__(self) -> None:
        super().__init__("ctr_sim_node")
        self.declare_parameter("robot_file", "", _descriptor(
            "robot description YAML; empty: the paper's Table I robot"))
        self.declare_parameter("rate_hz", 100.0, _descriptor(
            "state publishing rate (Hz)"))
        self.declare_parameter("visualization_rate_hz", 10.0, _descriptor(
            "backbone and marker publishing rate (Hz); 0 disables"))
        self.declare_parameter("rotation_noise_std", PAPER_NOISE.rotation, _descriptor(
            "rotation encoder noise std (rad); 0 disables"))
        self.declare_parameter("extension_noise_std", PAPER_NOISE.extension, _descriptor(
            "extension encoder noise std (m); 0 disables"))
        self.declare_parameter("tracking_noise_std", PAPER_NOISE.tracking, _descriptor(
            "tip tracking noise std per axis (m); 0 disables"))
        self.declare_parameter("seed", 0, _descriptor("seed of the measurement noise"))
        self.declare_parameter("initial_joints", [0.0] * 6, _descriptor(
            "start joints beta_1..3 (m), alpha_1..3 (rad); default full extension"))
        self.declare_parameter("frame_id", "ctr_base", _descriptor("frame of the robot base"))
        self.declare_parameter("max_extension_step", 1e-3, _descriptor(
            "largest translation increment per substep (m)"))
        self.declare_parameter("max_rotation_step", math.radians(5.0), _descriptor(
            "largest rotation increment per substep (rad)"))
        self.declare_parameter("substeps", 10, _descriptor(
            "increments per joint_delta command (as the training env)"))

        value = self.parameter_values()
        rate = real("rate_hz", value["rate_hz"], 0.0, strict=True)
        visualization_rate = real("visualization_rate_hz", value["visualization_rate_hz"], 0.0)
        self.frame_id = str(value["frame_id"])
        if not self.frame_id:
            raise ParameterError("frame_id must not be empty")
        noise = SensorNoise(rotation=real("rotation_noise_std", value["rotation_noise_std"], 0.0),
                            extension=real("extension_noise_std", value["extension_noise_std"],
                                           0.0),
                            tracking=real("tracking_noise_std", value["tracking_noise_std"], 0.0))
        limits = StepLimits(
            real("max_extension_step", value["max_extension_step"], 0.0, strict=True),
            real("max_rotation_step", value["max_rotation_step"], 0.0, strict=True),
            integer("substeps", value["substeps"], 1))
        robot_file = str(value["robot_file"]) or None
        try:
            robot = load_robot(robot_file)
        except (RobotDescriptionError, OSError) as error:
            raise ParameterError(f"robot_file: {error}") from None
        self.initial_joints = vector("initial_joints", value["initial_joints"], 6)
        try:
            self.sim = SimulatedRobot(robot, limits, noise, self.initial_joints)
        except (InvalidJointsError, RuntimeError) as error:
            raise ParameterError(f"initial_joints: {error}") from None
        warm_up_announced(robot, self.get_logger().info)
        self.rng = np.random.default_rng(integer("seed", value["seed"], 0))
        self.commands = 0
        self.snaps = 0

        self.joint_state_publisher = self.create_publisher(
            JointState, "/ctr/joint_states", qos_profile_sensor_data)
        self.tip_publisher = self.create_publisher(
            PoseStamped, "/ctr/tip_pose", qos_profile_sensor_data)
        self.true_tip_publisher = self.create_publisher(
            PoseStamped, "/ctr/tip_pose_true", TRUE_STATE_QOS)
        self.backbone_publisher = self.create_publisher(Path, "/ctr/backbone", SHAPE_QOS)
        self.marker_publisher = self.create_publisher(MarkerArray, "/ctr/markers", SHAPE_QOS)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.delta_subscription = self.create_subscription(
            JointDelta, "/ctr/joint_delta", self.joint_delta_callback, COMMAND_QOS)
        self.reset_service = self.create_service(Reset, "/ctr/reset", self.reset_callback)
        self.state_timer = self.create_timer(1.0 / rate, self.state_timer_callback)
        self.shape_timer = (self.create_timer(1.0 / visualization_rate, self.publish_shape)
                            if visualization_rate > 0.0 else None)
        self.diagnostics_timer = self.create_timer(1.0, self.publish_diagnostics)
        self.publish_state()
        self.publish_shape()
        tip = self.sim.state.position
        self.get_logger().info(
            f"simulating '{robot.description.name}' at {rate:g} Hz, tip at "
            f"({tip[0]:.4f}, {tip[1]:.4f}, {tip[2]:.4f}) m, noise {noise}")

    def parameter_values(self) -> dict:
        """Every parameter's value by name."""
        return {name: parameter.value
                for name, parameter in self.get_parameters_by_prefix("").items()}

    # Commands --------------------------------------------------------------------------------

    def joint_delta_callback(self, message: JointDelta) -> None:
        delta = np.concatenate([message.delta_translation, message.delta_rotation])
        try:
            outcome = self.sim.apply_delta(delta)
        except InvalidJointsError as error:
            self.get_logger().warning(
                f"rejected joint_delta ({self.sim.rejected_commands} so far): {error}",
                throttle_duration_sec=1.0)
            return
        self.commands += 1
        if outcome.limited:
            self.get_logger().warning(
                f"joint_delta beyond the step bounds {self.sim.limits.delta_bound.tolist()}:"
                f" limited ({self.sim.limited_commands} so far)", throttle_duration_sec=1.0)
        if not outcome.converged:
            self.get_logger().warning(
                f"model did not converge: kept the last solved state "
                f"({self.sim.failed_solves} so far)", throttle_duration_sec=1.0)
        if outcome.snapped:
            self.snaps += 1

    def reset_callback(self, request: Reset.Request, response: Reset.Response) -> Reset.Response:
        joints = np.array(request.joints, dtype=float) if request.use_joints \
            else self.initial_joints
        try:
            state = self.sim.reset(joints)
        except (InvalidJointsError, RuntimeError) as error:
            response.success = False
            response.message = str(error)
            self.get_logger().warning(f"reset refused: {error}")
            return response
        response.success = True
        response.message = f"reset to joints {np.round(state.joints, 6).tolist()}"
        self.get_logger().info(response.message)
        self.publish_state()
        self.publish_shape()
        return response

    # Publishing ------------------------------------------------------------------------------

    def state_timer_callback(self) -> None:
        self.publish_state()

    def _pose(self, stamp, position: np.ndarray, rotation: np.ndarray) -> PoseStamped:
        message = PoseStamped()
        message.header.stamp = stamp
        message.header.frame_id = self.frame_id
        message.pose.position.x, message.pose.position.y, message.pose.position.z = (
            float(value) for value in position)
        x, y, z, w = Rotation.from_matrix(rotation).as_quat()
        orientation = message.pose.orientation
        orientation.x, orientation.y, orientation.z, orientation.w = (
            float(x), float(y), float(z), float(w))
        return message

    def publish_state(self) -> None:
        """Measured joints and tip (with noise) and the true tip, all with one stamp."""
        state = self.sim.state
        joints, tip = self.sim.measure(self.rng)
        stamp = self.get_clock().now().to_msg()
        joint_state = JointState()
        joint_state.header.stamp = stamp
        joint_state.header.frame_id = self.frame_id
        joint_state.name = list(JOINT_NAMES)
        joint_state.position = [float(value) for value in joints]
        self.joint_state_publisher.publish(joint_state)
        self.tip_publisher.publish(self._pose(stamp, tip, state.rotation))
        self.true_tip_publisher.publish(self._pose(stamp, state.position, state.rotation))

    def publish_shape(self) -> None:
        """Backbone as a Path and the three tubes as line-strip markers (true shape)."""
        state = self.sim.state
        stamp = self.get_clock().now().to_msg()
        path = Path()
        path.header.stamp = stamp
        path.header.frame_id = self.frame_id
        for point in state.backbone:
            pose = PoseStamped()
            pose.header = path.header
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (
                float(value) for value in point)
            pose.pose.orientation.w = 1.0
            path.poses.append(pose)
        self.backbone_publisher.publish(path)
        markers = MarkerArray()
        tubes = self.sim.robot.description.tubes
        for index, points in enumerate(state.tube_backbones()):
            marker = Marker()
            marker.header = path.header
            marker.ns = "ctr_tubes"
            marker.id = index
            marker.type = Marker.LINE_STRIP
            marker.action = Marker.ADD
            marker.pose.orientation.w = 1.0
            marker.scale.x = float(tubes[index].outer_diameter)
            marker.color.r, marker.color.g, marker.color.b = TUBE_COLOURS[index % 3]
            marker.color.a = 1.0
            marker.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in points]
            markers.markers.append(marker)
        self.marker_publisher.publish(markers)

    def publish_diagnostics(self) -> None:
        """Counters of the simulated robot on /diagnostics (1 Hz)."""
        status = DiagnosticStatus()
        status.name = "ctr_sim_node: simulated robot"
        status.hardware_id = self.sim.robot.description.name
        faults = self.sim.rejected_commands + self.sim.failed_solves
        status.level = DiagnosticStatus.WARN if faults else DiagnosticStatus.OK
        status.message = "commands rejected or unsolved" if faults else "ok"
        status.values = [KeyValue(key=key, value=str(value)) for key, value in (
            ("commands", self.commands),
            ("rejected_commands", self.sim.rejected_commands),
            ("limited_commands", self.sim.limited_commands),
            ("failed_solves", self.sim.failed_solves),
            ("snaps", self.snaps),
        )]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diagnostics_publisher.publish(array)


def main(args: list[str] | None = None) -> None:
    run_node(SimNode, "ctr_sim_node", args)


if __name__ == "__main__":
    main()
