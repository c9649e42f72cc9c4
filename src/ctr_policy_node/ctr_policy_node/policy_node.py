"""Tip-position controller: a trained DDPG actor (``controller:=policy``) or the damped
least-squares baseline (``controller:=jacobian``), on the same topics.

The node steps when new measurements arrive, at most ``rate_hz`` times a second. A step
takes the latest measured joints and tip, builds the observation through
``ctr_core.observation.make_observation`` (the code the training env uses), and publishes one
``/ctr/joint_delta`` and one ``/ctr/status``. It acts only on measurements stamped after its
last command, so each command sees the effect of the one before; with the simulated robot
publishing at 100 Hz the loop runs at 100 Hz on measurements about a millisecond old. Without
a goal it sends no motion (status still goes out at ``rate_hz``).

Goals come from three places, and the latest accepted one wins: ``/ctr/goal`` (a stream of
goals, e.g. from the trajectory node), ``/clicked_point`` (RViz's Publish Point tool; off with
``clicked_point_goals:=false``) and the ``/ctr/reach`` action (``ctr_interfaces/action/Reach``:
one reach with feedback and a result). A goal is rejected with a warning, and counted in
``/ctr/status``, when not finite, in a frame other than ``frame_id`` (an empty frame is taken
as ``frame_id``), or out of reach: farther from the base than the innermost tube is long, or
behind the base (z < 0); the controller then keeps the last accepted goal. A reach ends when
the measured tip is within its tolerance (success), at its timeout, when cancelled, or when
another goal preempts it (aborted, saying why); at the end of a reach that was not preempted
the robot stands still with no goal.

Until the first joint and tip measurements arrive, ``/ctr/status`` says ``has_measurement``
false and its tip and error are NaN. Its ``state`` and ``reason`` say what the controller
does and why it sends nothing when it does not. When no joint or tip measurement has come for
``measurement_timeout_s`` of wall time (the sim died, or the network), the measurements are
stale: no command goes out, the status says so (also in lockstep, where the ROS clock then
stands still), and control resumes with the next measurements. A measurement stamped before
the state already answered means a new timeline (a lockstep sim restarted from time zero):
the node forgets the old measurements and waiting goals and starts over from the new state,
keeping the goal in force.

A goal on a topic takes effect at its stamp: at once when it is zero or not later than the
latest measurement, else with the first measurement stamped at or after it (the trajectory
node sends each goal ahead, stamped with the time it is due). A goal received again, with the
same nonzero stamp and point, is taken once. Each command is
stamped with the stamp of the state it answers. With ``lockstep:=true`` (beside a lockstep
sim, on sim time) the node answers every state, with a zero delta while it has no goal once it
has answered a first time, and counts a goal that arrives after its time (late).

``policy`` names a shipped policy (``ego_decay_robust``, the default, or ``ego_decay``) or an
exported policy directory. With ``controller:=policy`` the policy must have been made for this
robot (its description digest) and, when the ``representation`` parameter is set
(``proprioceptive`` or ``egocentric``; empty accepts the policy's own), for that joint
representation; otherwise the node exits at startup with one error line.

A goal farther from the measured tip than the policy's goal distance limit (``policy.json``,
or the ``goal_distance_limit`` parameter) is shown to the actor at that distance, in its
direction, as in ``ctr-evaluate``.
"""

from __future__ import annotations

from functools import partial
import math
import time
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.task import Future
from rclpy.time import Time
from sensor_msgs.msg import JointState

from ctr_core import RobotDescriptionError, load_robot
from ctr_core.baseline import CONTROLLERS, JacobianController
from ctr_core.joints import Representation, joints_from_named
from ctr_core.kernels import warm_up_announced
from ctr_core.observation import make_observation
from ctr_core.parameters import ParameterError, choice
from ctr_core.settings import JACOBIAN, POLICY_RUNTIME, STEP_LIMITS, Schema, Setting
from ctr_core.runtime import DEFAULT_POLICY, PolicyLoadError, PolicyRuntime, shipped_policy_names
from ctr_core.simulation import StepLimits
from ctr_interfaces.action import Reach
from ctr_interfaces.msg import ControllerStatus, JointDelta
from ctr_ros_util import create_counted_publisher, declare_settings, run_node

# Ten seconds of messages at 100 Hz: a reliable writer drops, for a reader that lags, what
# falls out of its history, and a recorder on a busy machine lags by bursts of a second or
# more (a lockstep run goes faster than real time).
RELIABLE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
NAN_POINT = (math.nan, math.nan, math.nan)
# Goals received ahead of their time that are kept (a trajectory sends some tens ahead).
MAX_PENDING_GOALS = 1000


@dataclass
class ActiveReach:
    """A ``/ctr/reach`` goal being executed: its handle, target, tolerance (m), deadline on
    the node clock (None: no limit), and the future its execute callback waits on."""

    handle: ServerGoalHandle
    target: np.ndarray
    tolerance: float
    deadline: Time | None
    done: Future


# The node's parameters: its own, the policy runtime's, the jacobian controller's and its step
# limits (ctr_core.settings).
PARAMETERS = Schema(
    "ctr_policy_node",
    Setting("controller", "policy", "policy: a trained actor; jacobian: the model-based DLS "
            "baseline", kind="choice", choices=CONTROLLERS),
    Setting("policy", DEFAULT_POLICY, "a shipped policy's name "
            f"({', '.join(shipped_policy_names())}) or an exported policy directory",
            kind="text"),
    Setting("representation", "", "policy: joint representation the policy must use "
            "(proprioceptive | egocentric); empty: accept the policy's", kind="text"),
    POLICY_RUNTIME,
    Setting("rate_hz", 100.0, "control rate", "Hz", 0.0, strict=True),
    Setting("robot_file", "", "robot description YAML; empty: the paper's Table I robot",
            kind="text"),
    Setting("frame_id", "ctr_base", "frame goals must be given in", kind="text"),
    # The policy's own step limits come with it (policy.json).
    *(replace(setting, doc=f"jacobian: {setting.doc}") for setting in (*JACOBIAN, *STEP_LIMITS)),
    Setting("clicked_point_goals", True, "also take goals from /clicked_point (RViz's Publish "
            "Point tool)", kind="boolean"),
    Setting("lockstep", False, "answer every state (a lockstep sim waits for each answer); "
            "false: at most rate_hz steps a second", kind="boolean"),
    Setting("measurement_timeout_s", 0.5, "wall time without a joint or tip measurement after "
            "which the measurements are stale and no command goes out", "s", 0.0, strict=True),
)


class PolicyNode(Node):
    """ROS adapter of :class:`ctr_core.runtime.PolicyRuntime` and
    :class:`ctr_core.baseline.JacobianController`."""

    def __init__(self) -> None:
        super().__init__("ctr_policy_node")
        value = declare_settings(self, PARAMETERS)
        self.controller = value["controller"]
        self.goal_tolerance = value["goal_tolerance"]
        rate = value["rate_hz"]
        self.frame_id = value["frame_id"] or "ctr_base"
        clicked_point_goals = value["clicked_point_goals"]
        self.lockstep = value["lockstep"]
        self.measurement_timeout = value["measurement_timeout_s"]
        try:
            robot = load_robot(value["robot_file"] or None)
        except (RobotDescriptionError, OSError) as error:
            raise ParameterError(f"robot_file: {error}") from None
        self.reach_radius = float(robot.lengths[0])
        self.runtime: PolicyRuntime | None = None
        self.baseline: JacobianController | None = None
        if self.controller == "policy":
            self.runtime = self.load_policy(value, robot)
            self.name = f"policy:{self.runtime.name}"
        else:
            limits = StepLimits(**{setting.name: value[setting.name] for setting in STEP_LIMITS})
            self.baseline = JacobianController(
                robot, limits, **{setting.name: value[setting.name] for setting in JACOBIAN})
            self.name = "jacobian"
            warm_up_announced(robot, self.get_logger().info)

        self.joints: np.ndarray | None = None
        self.joints_stamp: Time | None = None
        self.tip: np.ndarray | None = None
        self.tip_stamp: Time | None = None
        # Wall (monotonic) times the latest joints and tip arrived: in lockstep the ROS clock
        # stands still when the sim is gone, so staleness is judged on wall time.
        self.received = {"joints": math.nan, "tip": math.nan}
        self.silent_since: float | None = None  # while stale: when the last one came
        self.goal: np.ndarray | None = None
        self.last_command: Time | None = None  # when it was sent (node clock)
        self.answered: Time | None = None  # the stamp of the state it answered
        self.pending_goals: list[tuple[int, np.ndarray, str]] = []  # (stamp ns, goal, topic)
        # The latest stamped goals received, to take a goal sent again only once.
        self.received_goals: deque[tuple[int, bytes]] = deque(maxlen=MAX_PENDING_GOALS)
        self.late_goals = 0
        self.next_step: float | None = None  # time (s) the next step is due, for the rate
        self.steps = 0
        self.rejected = 0
        self.step_time = 0.0
        self.measurement_age = 0.0
        self.period = 1.0 / rate
        self.reach: ActiveReach | None = None
        self.create_endpoints(rate, clicked_point_goals)
        limit = None if self.runtime is None else self.runtime.goal_distance_limit
        self.get_logger().info(
            f"controller {self.name} at {rate:g} Hz, tolerance {self.goal_tolerance * 1e3:g} mm"
            + ("" if limit is None else f", goal distance limit {limit * 1e3:g} mm")
            + "; waiting for a goal")

    def create_endpoints(self, rate: float, clicked_point_goals: bool) -> None:
        """Publishers, subscriptions, the reach action server and the timers."""
        publisher = partial(create_counted_publisher, self)  # counted: see run_node
        self.delta_publisher = publisher(JointDelta, "/ctr/joint_delta", RELIABLE_QOS)
        self.status_publisher = publisher(ControllerStatus, "/ctr/status", RELIABLE_QOS)
        self.joint_subscription = self.create_subscription(
            JointState, "/ctr/joint_states", self.joint_state_callback, qos_profile_sensor_data)
        self.tip_subscription = self.create_subscription(
            PoseStamped, "/ctr/tip_pose", self.tip_callback, qos_profile_sensor_data)
        self.goal_subscription = self.create_subscription(
            PointStamped, "/ctr/goal", self.goal_callback, RELIABLE_QOS)
        self.clicked_point_subscription = self.create_subscription(
            PointStamped, "/clicked_point", self.clicked_point_callback, RELIABLE_QOS) \
            if clicked_point_goals else None
        self.reach_server = ActionServer(
            self, Reach, "/ctr/reach", execute_callback=self.execute_reach_callback,
            goal_callback=self.reach_goal_callback, cancel_callback=self.reach_cancel_callback)
        self.timer = self.create_timer(1.0 / rate, self.control_callback)
        self.watchdog_timer = self.create_timer(
            min(0.1, self.measurement_timeout / 2.0), self.watch_measurements,
            clock=Clock(clock_type=ClockType.STEADY_TIME))

    @staticmethod
    def load_policy(value: dict, robot) -> PolicyRuntime:
        """The policy named by the parameters, checked against the robot and representation."""
        representation = value["representation"] or None
        if representation is not None:
            choice("representation", representation, [kind.value for kind in Representation])
        try:
            return PolicyRuntime.load(value["policy"], robot_digest=robot.description.digest(),
                                      representation=representation,
                                      goal_distance_limit=value["goal_distance_limit"])
        except PolicyLoadError as error:
            raise ParameterError(str(error)) from None

    # Inputs ----------------------------------------------------------------------------------

    def _reject(self, reason: str, throttle: bool = True) -> None:
        """Count a rejected input and warn; ``throttle``: at most one line a second (for
        streams, which can flood), else every time (a reach goal's client waits for it)."""
        self.rejected += 1
        line = f"{reason} ({self.rejected} rejected so far)"
        if throttle:
            self.get_logger().warning(line, throttle_duration_sec=1.0)
        else:
            self.get_logger().warning(line)

    def joint_state_callback(self, message: JointState) -> None:
        try:
            joints = joints_from_named(list(message.name), list(message.position))
        except ValueError as error:
            self._reject(f"joint_states ignored: {error}")
            return
        if not np.all(np.isfinite(joints)):
            self._reject("joint_states ignored: not finite")
            return
        stamp = Time.from_msg(message.header.stamp)
        self.restart_if_time_went_back(stamp)
        self.joints, self.joints_stamp = joints, stamp
        self.note_measurement("joints")
        self.step_if_due()

    def tip_callback(self, message: PoseStamped) -> None:
        position = message.pose.position
        tip = np.array([position.x, position.y, position.z])
        if not np.all(np.isfinite(tip)):
            self._reject("tip_pose ignored: not finite")
            return
        stamp = Time.from_msg(message.header.stamp)
        self.restart_if_time_went_back(stamp)
        self.tip, self.tip_stamp = tip, stamp
        self.note_measurement("tip")
        self.step_if_due()

    def restart_if_time_went_back(self, stamp: Time) -> None:
        """A measurement stamped before the state last answered comes from a new timeline (a
        lockstep sim restarted, its clock from zero): forget the old one's measurements,
        answers and waiting goals, and start over from the new sim's state. The goal in force
        stays."""
        if self.answered is None or stamp >= self.answered:
            return
        self.get_logger().warning(
            f"measurement stamped {stamp.nanoseconds * 1e-9:.3f} s, before the state of "
            f"{self.answered.nanoseconds * 1e-9:.3f} s already answered: the sim restarted; "
            f"starting over from its state ({len(self.pending_goals)} waiting goals dropped)")
        self.joints = self.joints_stamp = self.tip = self.tip_stamp = None
        self.answered = self.last_command = self.next_step = None
        self.pending_goals = []
        self.received_goals.clear()  # the new timeline's goals may have the same stamps

    def note_measurement(self, which: str) -> None:
        """Record when a measurement arrived; say so when it ends a stale spell."""
        self.received[which] = time.monotonic()
        if self.silent_since is not None and not self.measurement_stale():
            self.get_logger().info(
                f"measurements back after {self.received[which] - self.silent_since:.2f} s "
                "without: controlling again")
            self.silent_since = None

    def measurement_silence(self) -> float:
        """Wall time since the older of the latest joints and tip arrived (s); NaN before
        both have."""
        return time.monotonic() - min(self.received.values())

    def measurement_stale(self) -> bool:
        return self.measurement_silence() > self.measurement_timeout  # False while NaN

    def watch_measurements(self) -> None:
        """On wall time: notice measurements going stale, say so once, and publish the status
        (the ROS clock, and so the control timer, stands still in lockstep without a sim)."""
        if not self.measurement_stale():
            return
        if self.silent_since is None:
            self.silent_since = min(self.received.values())
            self.get_logger().warning(
                f"no measurement for {self.measurement_timeout:g} s: sending no commands "
                "until they are back")
        self.publish_status()

    def goal_problem(self, goal: np.ndarray, frame: str) -> str | None:
        """Why a goal (m, in ``frame``) cannot be taken, or None if it can."""
        if not np.all(np.isfinite(goal)):
            return f"not finite {goal.tolist()}"
        if frame not in ("", self.frame_id):
            return f"frame '{frame}' is not '{self.frame_id}'"
        if np.linalg.norm(goal) > self.reach_radius or goal[2] < 0.0:
            return (f"{goal.tolist()} m is out of reach (farther than {self.reach_radius:g} m "
                    "from the base, or z < 0)")
        return None

    def goal_callback(self, message: PointStamped) -> None:
        self.take_point_goal(message, "/ctr/goal")

    def clicked_point_callback(self, message: PointStamped) -> None:
        self.take_point_goal(message, "/clicked_point")

    def take_point_goal(self, message: PointStamped, topic: str) -> None:
        goal = point_array(message.point)
        problem = self.goal_problem(goal, message.header.frame_id)
        if problem is not None:
            self._reject(f"goal rejected: {problem}")
            return
        stamp = Time.from_msg(message.header.stamp).nanoseconds
        if stamp != 0:
            # A stream may send its goals again (the trajectory node does while a lockstep
            # clock stands at its start), and that copy can come after the goal's time.
            key = (stamp, goal.tobytes())
            if key in self.received_goals:
                return
            self.received_goals.append(key)
        if self.lockstep and self.answered is not None and 0 < stamp < \
                self.answered.nanoseconds:
            self.late_goals += 1
            self.get_logger().warning(
                f"goal stamped {stamp * 1e-9:.3f} s came after the state of "
                f"{self.answered.nanoseconds * 1e-9:.3f} s was answered: taken late "
                f"({self.late_goals} so far)", throttle_duration_sec=1.0)
        self.pending_goals.append((stamp, goal, topic))
        if len(self.pending_goals) > MAX_PENDING_GOALS:  # e.g. goals stamped far ahead
            del self.pending_goals[0]
            self._reject(f"goal dropped: more than {MAX_PENDING_GOALS} goals wait for their "
                         "time")
        self.activate_due_goals()

    def activate_due_goals(self) -> None:
        """Take every received goal whose time has come (its stamp zero, or not later than the
        latest measurement), in the order they arrived: the last of them wins."""
        measured = None if self.joints_stamp is None or self.tip_stamp is None else \
            min(self.joints_stamp.nanoseconds, self.tip_stamp.nanoseconds)
        is_due = [stamp == 0 or (measured is not None and stamp <= measured)
                  for stamp, _, _ in self.pending_goals]
        if not any(is_due):
            return
        _, goal, topic = [entry for entry, due in zip(self.pending_goals, is_due) if due][-1]
        self.pending_goals = [entry for entry, due in zip(self.pending_goals, is_due)
                              if not due]
        self.end_reach(Reach.Result.PREEMPTED, f"preempted by a goal on {topic}")
        if self.goal is None or not np.array_equal(goal, self.goal):
            self.steps = 0
        self.goal = goal

    # The reach action ------------------------------------------------------------------------

    def reach_goal_callback(self, request: Reach.Goal) -> GoalResponse:
        target = point_array(request.target.point)
        tolerance = request.tolerance
        timeout = Duration.from_msg(request.timeout).nanoseconds
        problem = self.goal_problem(target, request.target.header.frame_id)
        if problem is None and not (math.isfinite(tolerance) and tolerance >= 0.0):
            problem = f"tolerance {tolerance} m is not finite and >= 0"
        if problem is None and timeout < 0:
            problem = f"timeout {timeout * 1e-9:g} s is negative"
        if problem is not None:
            self._reject(f"reach goal rejected: {problem}", throttle=False)
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def reach_cancel_callback(self, handle: ServerGoalHandle) -> CancelResponse:
        return CancelResponse.ACCEPT  # carried out on the next control tick

    async def execute_reach_callback(self, handle: ServerGoalHandle) -> Reach.Result:
        """Run one reach: take its target as the goal, then wait until the control loop ends
        it (:meth:`end_reach`), and put the goal in the terminal state it was ended with."""
        request = handle.request
        self.end_reach(Reach.Result.PREEMPTED, "preempted by a new reach goal")
        timeout = Duration.from_msg(request.timeout)
        reach = ActiveReach(
            handle=handle, target=point_array(request.target.point),
            tolerance=request.tolerance or self.goal_tolerance,
            deadline=self.get_clock().now() + timeout if timeout.nanoseconds else None,
            done=Future())
        self.reach = reach
        self.goal = reach.target
        self.steps = 0
        result = await reach.done
        if result.error_code == Reach.Result.NONE:
            handle.succeed()
        elif result.error_code == Reach.Result.CANCELED:
            handle.canceled()
        else:
            handle.abort()
        return result

    def end_reach(self, error_code: int, message: str) -> None:
        """End the running reach, if any, with ``error_code`` (``Reach.Result.NONE``: success).
        Unless another goal preempts it, the robot then stands still with no goal."""
        reach = self.reach
        if reach is None:
            return
        self.reach = None
        result = Reach.Result(success=error_code == Reach.Result.NONE, error=self.tip_error(
            reach.target), steps=self.steps, error_code=error_code, error_msg=message)
        if error_code != Reach.Result.PREEMPTED:
            self.goal = None
        if error_code != Reach.Result.NONE:
            self.get_logger().info(f"reach ended: {message}")
        reach.done.set_result(result)

    def supervise_reach(self) -> None:
        """End the running reach on a cancel request or at its deadline."""
        reach = self.reach
        if reach is None:
            return
        if reach.handle.is_cancel_requested:
            self.end_reach(Reach.Result.CANCELED, "cancelled: motion stopped")
        elif reach.deadline is not None and self.get_clock().now() >= reach.deadline:
            seen = "" if self.tip is not None else "; no tip measurement arrived"
            self.end_reach(Reach.Result.TIMEOUT, "timed out "
                           f"{self.tip_error(reach.target) * 1e3:.3g} mm from the target{seen}")

    def reach_progress(self) -> bool:
        """On fresh measurements: end the running reach if the tip is within its tolerance,
        else publish its feedback. Returns whether the reach (and so this step) is over."""
        reach = self.reach
        if reach is None:
            return False
        error = self.tip_error(reach.target)
        if error <= reach.tolerance:
            self.end_reach(Reach.Result.NONE,
                           f"reached: {error * 1e3:.3g} mm from the target in {self.steps} steps")
            return True
        reach.handle.publish_feedback(Reach.Feedback(error=error, steps=self.steps))
        return False

    def tip_error(self, target: np.ndarray) -> float:
        """Distance of the measured tip from ``target`` (m); NaN before any measurement."""
        return math.nan if self.tip is None else float(np.linalg.norm(self.tip - target))

    @property
    def tolerance(self) -> float:
        """The tolerance in force (m): the running reach's, else ``goal_tolerance``."""
        return self.goal_tolerance if self.reach is None else self.reach.tolerance

    # Control ---------------------------------------------------------------------------------

    def _fresh(self) -> bool:
        """Joints and tip measured after the state the last command answered and, in real
        time, after that command was sent (so that they show its effect)."""
        if self.joints_stamp is None or self.tip_stamp is None:
            return False
        newer_than = [self.answered] + ([] if self.lockstep else [self.last_command])
        return all(self.joints_stamp > time_ and self.tip_stamp > time_
                   for time_ in newer_than if time_ is not None)

    def step_if_due(self) -> bool:
        """Step now if there is a goal, fresh measurements, and the period is over (in
        lockstep: on every fresh state, once a first goal has come)."""
        if not self._fresh() or self.measurement_stale():
            return False
        self.activate_due_goals()
        if self.goal is None and not (self.lockstep and self.answered is not None):
            return False
        if not self.lockstep:
            now = self.get_clock().now().nanoseconds * 1e-9
            # Steps on a grid of the period, with slack for the jitter of the measurements.
            if self.next_step is not None and now < self.next_step - 0.25 * self.period:
                return False
            base = now if self.next_step is None else self.next_step
            self.next_step = max(base + self.period, now + 0.5 * self.period)
        if self.reach_progress() or self.goal is None:
            if self.lockstep:  # the tick still needs its answer: no motion
                self.publish_command(np.zeros(6))
            self.publish_status()
            return True
        self.step()
        return True

    def control_callback(self) -> None:
        self.supervise_reach()
        if not self.step_if_due():
            self.publish_status()

    def step(self) -> None:
        """One control step on the latest measurements."""
        started = time.perf_counter()
        try:
            delta = self.compute_delta(self.joints, self.tip, self.goal)
        except RuntimeError as error:
            self._reject(f"no command this step: {error}")
            self.publish_status()
            return
        if not np.all(np.isfinite(delta)):
            self._reject("no command this step: the controller returned non-finite values")
            self.publish_status()
            return
        self.publish_command(delta)
        self.steps += 1
        self.step_time = time.perf_counter() - started
        self.publish_status()

    def publish_command(self, delta: np.ndarray) -> None:
        """Send one joint delta, stamped with the state it answers (the older of the joint
        and tip stamps)."""
        now = self.get_clock().now()
        answered = min(self.joints_stamp, self.tip_stamp)
        self.measurement_age = (now.nanoseconds - answered.nanoseconds) * 1e-9
        command = JointDelta()
        command.header.stamp = answered.to_msg()
        command.header.frame_id = self.frame_id
        command.delta_translation = [float(v) for v in delta[:3]]
        command.delta_rotation = [float(v) for v in delta[3:]]
        self.delta_publisher.publish(command)
        self.last_command = now
        self.answered = answered

    def compute_delta(self, joints: np.ndarray, tip: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """One control step's joint delta from measurements (m, rad)."""
        if self.runtime is not None:
            observation = make_observation(joints, tip, goal, self.tolerance,
                                           self.runtime.representation)
            return self.runtime.joint_delta(observation)
        return self.baseline.joint_delta(joints, tip, goal)

    def publish_status(self) -> None:
        status = ControllerStatus()
        status.header.stamp = self.get_clock().now().to_msg()
        status.header.frame_id = self.frame_id
        status.has_goal = self.goal is not None
        status.has_measurement = self.tip is not None and self.joints is not None
        goal = self.goal if status.has_goal else NAN_POINT
        tip = self.tip if self.tip is not None else NAN_POINT
        status.goal.x, status.goal.y, status.goal.z = (float(v) for v in goal)
        status.tip.x, status.tip.y, status.tip.z = (float(v) for v in tip)
        status.error = math.nan if self.goal is None else self.tip_error(self.goal)
        status.goal_tolerance = self.tolerance
        status.success = bool(status.error <= self.tolerance)  # False while NaN
        status.state, status.reason = self.state()
        status.controller = self.name
        status.steps = self.steps
        status.rejected_commands = self.rejected
        status.step_time = self.step_time
        status.measurement_age = self.measurement_age
        self.status_publisher.publish(status)

    def state(self) -> tuple[int, str]:
        """The status's state constant and its reason in words."""
        if self.joints is None or self.tip is None:
            return (ControllerStatus.STATE_NO_MEASUREMENT,
                    "waiting for the first joint and tip measurements")
        if self.measurement_stale():
            return (ControllerStatus.STATE_MEASUREMENT_STALE,
                    f"no measurement for {self.measurement_silence():.2f} s (more than "
                    f"measurement_timeout_s {self.measurement_timeout:g}): sending no commands")
        if self.goal is None:
            return ControllerStatus.STATE_NO_GOAL, "waiting for a goal"
        return ControllerStatus.STATE_CONTROLLING, ""


def point_array(point) -> np.ndarray:
    """A ``geometry_msgs/Point`` as an array (m)."""
    return np.array([point.x, point.y, point.z])


def main(args: list[str] | None = None) -> None:
    run_node(PolicyNode, "ctr_policy_node", args)


if __name__ == "__main__":
    main()
