"""Simulated concentric tube robot: applies joint deltas, publishes joints, tip and shape.

Each ``/ctr/joint_delta`` command is applied through ``ctr_core``'s
:class:`~ctr_core.simulation.SimulatedRobot` (limited per step, split into substeps,
projected onto eqs. 3-4, solved by continuation). The state (measured joints and tip, true
tip, one stamp) goes out with the time on ``/clock`` (``rosgraph_msgs/Clock``), so that the
other nodes can run on sim time (``use_sim_time``).

In real time (the default) a command is applied when it arrives, and the state is published
at ``rate_hz``, as a robot's sensors would: a controller that steps on each state it receives
runs at that rate, and each state shows every command received before it.

In lockstep (``lockstep:=true``; :mod:`ctr_core.lockstep`) the sim is the clock: it publishes
the state of tick k (sim time (k + 1) / ``rate_hz``), applies the command stamped with that
time, then publishes tick k + 1. A tick with no command within ``lockstep_timeout_s`` of wall
time is missed (no motion); the clock holds at tick 0 until the first command, and for good at
``lockstep_stop_s`` of sim time past it (0: never), saying so in one line. The same seeds then
give the same messages, as fast as the CPUs allow.
"""

from __future__ import annotations

from functools import partial
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMessage
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from ctr_core import InvalidJointsError, RobotDescriptionError, load_robot
from ctr_core.joints import JOINT_NAMES
from ctr_core.kernels import warm_up_announced
from ctr_core.lockstep import Answer, LockstepClock
from ctr_core.parameters import ParameterError
from ctr_core.settings import SENSOR_NOISE, STEP_LIMITS, Schema, Setting
from ctr_core.simulation import SensorNoise, SimulatedRobot, StepLimits, random_streams
from ctr_interfaces.msg import JointDelta
from ctr_interfaces.srv import Reset
from ctr_ros_util import create_counted_publisher, declare_settings, run_node

COMMAND_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Ten seconds at 100 Hz, so that a recorder lagging by a burst loses none (as the policy
# node's topics).
TRUE_STATE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
# Latched for RViz and late recorders; ten seconds of shapes (10 Hz), since a writer that
# keeps only the last drops one that a lagging reader has not yet taken.
SHAPE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Lockstep: how often the waiting state is sent again for nodes that start late (wall s).
REPUBLISH_S = 0.1
TUBE_COLOURS = ((0.85, 0.33, 0.10), (0.00, 0.45, 0.74), (0.47, 0.67, 0.19))


# The node's parameters: its own, the step limits and the sensor noise (ctr_core.settings).
PARAMETERS = Schema(
    "ctr_sim_node",
    Setting("robot_file", "", "robot description YAML; empty: the paper's Table I robot",
            kind="text"),
    Setting("rate_hz", 100.0, "state publishing rate; in lockstep, ticks per sim second", "Hz",
            0.0, strict=True),
    Setting("visualization_rate_hz", 10.0, "backbone and marker publishing rate; 0 disables",
            "Hz", 0.0),
    SENSOR_NOISE,
    Setting("seed", 0, "seed of the measurement noise", kind="integer", minimum=0),
    Setting("initial_joints", (0.0,) * 6, "start joints beta_1..3 (m), alpha_1..3 (rad); "
            "default full extension", kind="vector", size=6),
    Setting("frame_id", "ctr_base", "frame of the robot base", kind="text"),
    STEP_LIMITS,
    Setting("lockstep", False, "advance one tick only once the command for the current tick "
            "has arrived; false: real time", kind="boolean"),
    Setting("lockstep_timeout_s", 1.0, "lockstep: wall time a tick waits for its command "
            "before it is missed", "s", 0.0, strict=True),
    Setting("lockstep_stop_s", 0.0, "lockstep: sim time after the first command at which the "
            "sim holds; 0: never", "s", 0.0),
)


class SimNode(Node):
    """ROS adapter of :class:`ctr_core.simulation.SimulatedRobot`."""

    def __init__(self) -> None:
        super().__init__("ctr_sim_node")
        value = declare_settings(self, PARAMETERS)
        rate = value["rate_hz"]
        self.frame_id = value["frame_id"]
        if not self.frame_id:
            raise ParameterError("frame_id must not be empty")
        self.sim = self.simulated_robot(value)
        self.initial_joints = value["initial_joints"]
        warm_up_announced(self.sim.robot, self.get_logger().info)
        # The noise stream of the seed, as the env draws it (the ROS loop is the offline one).
        self.rng = random_streams(value["seed"])[1]
        self.lockstep: LockstepClock | None = None
        if value["lockstep"]:
            self.lockstep = LockstepClock(1.0 / rate, value["lockstep_timeout_s"],
                                          value["lockstep_stop_s"] or None)
        self.wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.state_messages: tuple | None = None  # the last state sent, to send again
        self.next_republish = 0.0
        self.held_said = False
        self.commands = 0
        self.snaps = 0

        publisher = partial(create_counted_publisher, self)  # counted: see run_node
        self.joint_state_publisher = publisher(JointState, "/ctr/joint_states",
                                               qos_profile_sensor_data)
        self.tip_publisher = publisher(PoseStamped, "/ctr/tip_pose", qos_profile_sensor_data)
        self.true_tip_publisher = publisher(PoseStamped, "/ctr/tip_pose_true", TRUE_STATE_QOS)
        self.backbone_publisher = publisher(Path, "/ctr/backbone", SHAPE_QOS)
        self.marker_publisher = publisher(MarkerArray, "/ctr/markers", SHAPE_QOS)
        self.diagnostics_publisher = publisher(DiagnosticArray, "/diagnostics", 10)
        self.clock_publisher = publisher(ClockMessage, "/clock", CLOCK_QOS)
        self.delta_subscription = self.create_subscription(
            JointDelta, "/ctr/joint_delta", self.joint_delta_callback, COMMAND_QOS)
        self.reset_service = self.create_service(Reset, "/ctr/reset", self.reset_callback)
        if self.lockstep is None:
            self.state_timer = self.create_timer(1.0 / rate, self.state_timer_callback)
        else:  # on wall time: a tick waits for its command however the sim clock stands
            self.state_timer = self.create_timer(min(0.01, self.lockstep.timeout_s / 10.0),
                                                 self.lockstep_timer_callback,
                                                 clock=self.wall_clock)
        visualization_rate = value["visualization_rate_hz"]
        self.shape_timer = (self.create_timer(1.0 / visualization_rate, self.publish_shape)
                            if visualization_rate > 0.0 else None)
        self.diagnostics_timer = self.create_timer(1.0, self.publish_diagnostics)
        self.publish_state()
        self.publish_shape()
        tip = self.sim.state.position
        self.get_logger().info(
            f"simulating '{self.sim.robot.description.name}' at {rate:g} Hz, tip at "
            f"({tip[0]:.4f}, {tip[1]:.4f}, {tip[2]:.4f}) m, noise {self.sim.noise}"
            + ("" if self.lockstep is None else ", lockstep"))

    @staticmethod
    def simulated_robot(value: dict) -> SimulatedRobot:
        """The robot, its step limits and its sensor noise, from the checked parameters."""
        noise = SensorNoise(rotation=value["rotation_noise_std"],
                            extension=value["extension_noise_std"],
                            tracking=value["tracking_noise_std"])
        limits = StepLimits(**{setting.name: value[setting.name] for setting in STEP_LIMITS})
        try:
            robot = load_robot(value["robot_file"] or None)
        except (RobotDescriptionError, OSError) as error:
            raise ParameterError(f"robot_file: {error}") from None
        try:
            return SimulatedRobot(robot, limits, noise, value["initial_joints"])
        except (InvalidJointsError, RuntimeError) as error:
            raise ParameterError(f"initial_joints: {error}") from None

    # Commands --------------------------------------------------------------------------------

    def joint_delta_callback(self, message: JointDelta) -> None:
        delta = np.concatenate([message.delta_translation, message.delta_rotation])
        if self.lockstep is None:
            self.apply_command(delta)
            return
        answer = self.lockstep.answer(Time.from_msg(message.header.stamp).nanoseconds,
                                      time.monotonic())
        if answer is Answer.APPLY:
            self.apply_command(delta)
            self.publish_state()
            self.say_if_held()
        elif answer is not Answer.HELD:
            which = "already over" if answer is Answer.LATE else "not yet published"
            self.get_logger().warning(
                f"lockstep: dropped a command for a tick {which} ({self.lockstep.late} late, "
                f"{self.lockstep.early} early so far)", throttle_duration_sec=1.0)

    def lockstep_timer_callback(self) -> None:
        """Lockstep: miss a tick that waited out its timeout; before the first command, send
        the waiting state again for nodes that start late."""
        wall = time.monotonic()
        if self.lockstep.expired(wall):
            self.publish_state()
            self.say_if_held()
        elif self.lockstep.joined_wall is None and wall >= self.next_republish:
            self.next_republish = wall + REPUBLISH_S
            self.send_state(*self.state_messages)

    def say_if_held(self) -> None:
        if self.lockstep.holding and not self.held_said:
            self.held_said = True
            clock = self.lockstep
            self.get_logger().info(
                f"lockstep: holding at t = {clock.now_ns * 1e-9:.3f} s after {clock.tick} "
                f"ticks ({clock.missed} missed, {clock.late} late), real-time factor "
                f"{clock.real_time_factor(time.monotonic()):.2f}")

    def apply_command(self, delta: np.ndarray) -> None:
        """Apply one joint delta to the simulated robot, logging what it did with it."""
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
        if self.lockstep is not None:
            self.lockstep.skip(time.monotonic())  # the reset state is a tick of its own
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

    def stamp(self):
        """The time of what is published now: the current tick's in lockstep, else the node
        clock's."""
        if self.lockstep is not None:
            return Time(nanoseconds=self.lockstep.now_ns).to_msg()
        return self.get_clock().now().to_msg()

    def publish_state(self) -> None:
        """The time on /clock, then the measured joints and tip (with noise) and the true tip,
        all with one stamp."""
        state = self.sim.state
        joints, tip = self.sim.measure(self.rng)
        stamp = self.stamp()
        clock = ClockMessage()
        clock.clock = stamp
        joint_state = JointState()
        joint_state.header.stamp = stamp
        joint_state.header.frame_id = self.frame_id
        joint_state.name = list(JOINT_NAMES)
        joint_state.position = [float(value) for value in joints]
        self.state_messages = (clock, joint_state, self._pose(stamp, tip, state.rotation),
                               self._pose(stamp, state.position, state.rotation))
        self.send_state(*self.state_messages)

    def send_state(self, clock: ClockMessage, joint_state: JointState, tip: PoseStamped,
                   true_tip: PoseStamped) -> None:
        self.clock_publisher.publish(clock)
        self.joint_state_publisher.publish(joint_state)
        self.tip_publisher.publish(tip)
        self.true_tip_publisher.publish(true_tip)

    def publish_shape(self) -> None:
        """Backbone as a Path and the three tubes as line-strip markers (true shape)."""
        state = self.sim.state
        stamp = self.stamp()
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
        if self.lockstep is not None:
            clock = self.lockstep
            status.values += [KeyValue(key=key, value=str(value)) for key, value in (
                ("lockstep_ticks", clock.tick), ("lockstep_missed_ticks", clock.missed),
                ("lockstep_late_commands", clock.late), ("lockstep_early_commands", clock.early),
                ("real_time_factor", f"{clock.real_time_factor(time.monotonic()):.3f}"),
            )]
        array = DiagnosticArray()
        array.header.stamp = self.stamp()
        array.status = [status]
        self.diagnostics_publisher.publish(array)


def main(args: list[str] | None = None) -> None:
    run_node(SimNode, "ctr_sim_node", args)


if __name__ == "__main__":
    main()
