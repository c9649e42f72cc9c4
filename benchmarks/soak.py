"""Soak test of the whole stack: rates, memory and latest-goal semantics over minutes.

    .venv/bin/python benchmarks/soak.py [--minutes 10] [--controller jacobian|policy]
                                        [--policy DIR] [--sample-s 30] [--flood-s 30]
                                        [--bag DIR]

``ctr_launch`` starts the stack (sim, trajectory on the default circle, policy node; the sim
with the paper's noise), on this run's ``ROS_DOMAIN_ID`` with DDS on localhost. A probe node
in this process counts ``/ctr/joint_states`` and ``/ctr/status``, and the commands the sim
applied (the ``commands`` counter on ``/diagnostics``, for the ``/ctr/joint_delta`` rate); every
``--sample-s`` seconds it records each topic's rate over the window and each node's
resident memory (VmRSS of ``/proc/<pid>/status``). For ``--flood-s`` seconds from the middle
of the run a child process (this script with ``--flood-child``) also publishes goals at 1 kHz
(a 5 mm circle around a reachable point), beside the trajectory node's goal every 0.2 s.

Latest-goal check: each ``/ctr/status`` stamped 0.1 s or more after the latest goal the probe
saw (the trajectory node's or the flood's) is checked to carry that goal (statuses closer to a goal
change are not judged). A status with another goal is *late*; one 1 s or more after the change
is *stale* (the controller stuck on an old goal). Any stale status, or late ones above 1 % of
those checked (scheduling lag on a loaded machine), fail the check.

The stack records a bag (``ctr_launch record:=true``, to ``--bag`` or a temporary folder):
every node prints, when it stops, how many messages it published per topic, and the recorder
what it received per topic with the publication sequence numbers it saw. For each topic with
one publisher, the bag must hold every message published from the recorder's first one on:
none lost, and (published before the recording) + (in the bag) = published.

At the end it prints a table: per topic the target and the min / mean window rate, per node
the RSS growth from the first sample after the warm-up (60 s, or half the run if shorter) to
the last, the latest-goal counts, and per recorded topic published vs bag counts. Exit status
1 if a window rate fell below half its target, a node's memory grew by 10 % or more, a
latest-goal check failed, a message is missing from the bag, or a node died.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ctr_ros_util.harness import (NodeProcess, TopicProbe, child_pids, executable,
                                  joining_env, ros_env, rss_kib)

ROOT = Path(__file__).resolve().parents[1]

# joint_delta: the commands the sim applied (its /diagnostics counter), so that a probe that
# falls behind cannot undercount them; joint_states and status: what the probe received.
TARGETS_HZ = {"/ctr/joint_delta": 100.0, "/ctr/joint_states": 100.0, "/ctr/status": 100.0}
NODES = ("ctr_sim_node", "ctr_trajectory_node", "ctr_policy_node")
FLOOD_RATE_HZ = 1000.0
FLOOD_ACK_TIMEOUT_S = 60.0  # for the recorder to take the flood's last goals
GOAL_GRACE_S = 0.1
STALE_S = 1.0
GOAL_QUEUE = 10_000  # the probe's goal subscription: 10 s of the 1 kHz flood
MAX_LATE_FRACTION = 0.01
MIN_RATE_FRACTION = 0.5
MAX_RSS_GROWTH = 0.10


@dataclass
class Counters:
    """What the probe's callbacks count, shared with the main thread under ``lock``."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(TARGETS_HZ, 0))
    commands: tuple[int, int] | None = None  # (stamp ns, count) of the sim's last diagnostics
    goal: tuple[float, float, float] | None = None
    goal_time_ns: int = 0
    goals_seen: int = 0
    checked: int = 0
    late: int = 0
    stale: int = 0
    max_late_s: float = 0.0
    first_stale: str = ""
    pending: list = field(default_factory=list)  # (due ns, goal) received, not yet due

    def set_goal(self, goal: tuple[float, float, float], due_ns: int) -> None:
        """A goal received, in force from ``due_ns`` on (as the policy node takes it)."""
        with self.lock:
            self.pending.append((due_ns, goal))

    def goal_at(self, stamp_ns: int) -> None:
        """Bring the goals due by ``stamp_ns`` into force, in the order they came (call under
        ``lock``): the last of them is the goal a status of that stamp must show."""
        due = [entry for entry in self.pending if entry[0] <= stamp_ns]
        if not due:
            return
        self.pending = [entry for entry in self.pending if entry[0] > stamp_ns]
        due_ns, goal = due[-1]
        if goal != self.goal:
            self.goal = goal
            self.goal_time_ns = due_ns
            self.goals_seen += 1


def reachable_goal(seed: int = 10) -> np.ndarray:
    """The tip of random valid joints with z > 0.1 m (``Robot.sample_tip``)."""
    import ctr_core

    return ctr_core.load_robot().sample_tip(np.random.default_rng(seed), min_z=0.1).position


def flood(seconds: float) -> int:
    """``--flood-child``: goals at 1 kHz for ``seconds`` on a 5 mm circle around a reachable
    point, from a process of its own (so that the soak's probe does not compete with it for
    the GIL and undercount), once the policy node, the soak's probe and the recorder all
    subscribe. Latched, with the whole flood as history (as the trajectory node's goals): a
    reader that lags loses none, and the recorder gets every goal even if its subscription
    matched after the first (a match count can include a subscriber of a node already gone)."""
    from geometry_msgs.msg import PointStamped
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    reliable = QoSProfile(depth=int(FLOOD_RATE_HZ * seconds) + 1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with TopicProbe("soak_flood") as probe:
        publisher = probe.publisher("/ctr/goal", PointStamped, reliable, subscribers=3,
                                    timeout=60)
        centre = reachable_goal()
        print("flood: start", flush=True)
        sent = 0
        started = time.monotonic()
        while time.monotonic() - started < seconds:
            angle = 2.0 * math.pi * sent / 997.0
            goal = centre + 5e-3 * np.array([math.cos(angle), math.sin(angle), 0.0])
            message = PointStamped()
            message.header.stamp = probe.node.get_clock().now().to_msg()
            message.header.frame_id = "ctr_base"
            message.point.x, message.point.y, message.point.z = (float(v) for v in goal)
            publisher.publish(message)
            sent += 1
            delay = started + sent / FLOOD_RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        print(f"flood: sent {sent} goals in {time.monotonic() - started:.2f} s", flush=True)
        # A reliable writer's unacknowledged goals go with its process: a recorder that lags
        # the flood would lose its last seconds if this process ended now.
        if not publisher.wait_for_all_acked(Duration(seconds=FLOOD_ACK_TIMEOUT_S)):
            print(f"flood: goals still unacknowledged after {FLOOD_ACK_TIMEOUT_S} s", flush=True)
            return 1
        print("flood: every goal acknowledged", flush=True)
    return 0


def check_bag(bag: Path, output: str, failures: list[str],
              also_published: dict[str, int]) -> None:
    """The bag against the publishers' and the recorder's counts; print the table.
    ``also_published``: messages per topic from publishers that print no count (the flood);
    a topic with several publishers must then hold all of them (the trajectory node keeps
    its whole goal stream for a late recorder)."""
    from rosbags.rosbag2 import Reader

    from ctr_bringup.record import bag_problems, published_counts, recorded_counts

    published = published_counts(output)
    for topic, count in also_published.items():
        published[topic] = published.get(topic, 0) + count
    recorded = recorded_counts(output)
    if not recorded:
        failures.append("bag: the recorder printed no counts (did it stop cleanly?)")
        return
    with Reader(bag) as reader:
        in_bag: dict[str, int] = {}
        for connection in reader.connections:
            in_bag[connection.topic] = in_bag.get(connection.topic, 0) + connection.msgcount
    print()
    print(f"{'topic':<20} {'published':>10} {'before rec':>10} {'in bag':>10} {'lost':>6}")
    for topic, (count, before, lost, _) in sorted(recorded.items()):
        print(f"{topic:<20} {published.get(topic, '-'):>10} "
              f"{'-' if before is None else before:>10} {in_bag.get(topic, 0):>10} "
              f"{'-' if lost is None else lost:>6}")
        if in_bag.get(topic, 0) != count:
            failures.append(f"bag: {topic} holds {in_bag.get(topic, 0)} messages, the "
                            f"recorder counted {count}")
        if before is None and topic in also_published and count != published.get(topic):
            failures.append(f"bag: {topic}: {published.get(topic)} published by its "
                            f"publishers together, {count} recorded")
    failures += [f"bag: {problem}" for problem in bag_problems(output)]


def subscribe_probe(node, counters: Counters) -> None:
    """The probe's subscriptions: topic counts, the sim's command counter, the goals (due at
    their stamps) and the statuses, each checked against the goal in force."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.time import Time
    from sensor_msgs.msg import JointState

    from ctr_interfaces.msg import ControllerStatus

    def counter(topic: str):
        def callback(message) -> None:
            with counters.lock:
                counters.counts[topic] += 1
        return callback

    def diagnostics_callback(message: DiagnosticArray) -> None:
        values = {item.key: item.value for item in message.status[0].values}
        if "commands" in values:
            with counters.lock:
                counters.commands = (Time.from_msg(message.header.stamp).nanoseconds,
                                     int(values["commands"]))

    def goal_callback(message: PointStamped) -> None:
        # A goal takes effect at its stamp (the trajectory node sends each a period ahead),
        # or when it arrives if that is later (a zero stamp: at once).
        due = max(node.get_clock().now().nanoseconds,
                  Time.from_msg(message.header.stamp).nanoseconds)
        counters.set_goal((message.point.x, message.point.y, message.point.z), due)

    def status_callback(message: ControllerStatus) -> None:
        stamp = Time.from_msg(message.header.stamp).nanoseconds
        with counters.lock:
            counters.counts["/ctr/status"] += 1
            counters.goal_at(stamp)
            if counters.goal is None or not message.has_goal or \
                    stamp < counters.goal_time_ns + GOAL_GRACE_S * 1e9:
                return
            counters.checked += 1
            got = (message.goal.x, message.goal.y, message.goal.z)
            if got != counters.goal:
                lateness = (stamp - counters.goal_time_ns) * 1e-9
                counters.late += 1
                counters.max_late_s = max(counters.max_late_s, lateness)
                if lateness >= STALE_S:
                    counters.stale += 1
                    counters.first_stale = counters.first_stale or (
                        f"status goal {got} != latest goal {counters.goal}, "
                        f"{lateness:.2f} s after it")

    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics_callback, 10)
    node.create_subscription(JointState, "/ctr/joint_states",
                             counter("/ctr/joint_states"), qos_profile_sensor_data)
    node.create_subscription(ControllerStatus, "/ctr/status", status_callback, reliable)
    # Every goal: the trajectory node sends each one lead_s before it is due, so one the
    # probe dropped during the flood could come into force after it (a deep queue: the
    # callback only appends).
    node.create_subscription(
        PointStamped, "/ctr/goal", goal_callback,
        QoSProfile(depth=GOAL_QUEUE, reliability=ReliabilityPolicy.RELIABLE))


def wait_until_running(stack: NodeProcess, counters: Counters) -> dict[str, int]:
    """Wait for every node and the sim's first applied command; the nodes' PIDs."""
    stack.wait_for(r"\[sim\].*simulating", timeout=120)
    stack.wait_for(r"\[trajectory\].*goals", timeout=120)
    stack.wait_for(r"\[policy\].*waiting for a goal", timeout=120)
    pids = child_pids(stack.process.pid, NODES)
    missing = sorted(set(NODES) - set(pids))
    if missing:
        raise RuntimeError(f"ctr_launch has no process for {missing}")
    deadline = time.monotonic() + 120
    while True:
        with counters.lock:
            if counters.commands is not None and counters.commands[1] > 0:
                return pids
        if time.monotonic() > deadline:
            raise RuntimeError("the sim applied no command within 120 s of the start")
        time.sleep(0.05)


@dataclass
class Run:
    """What the sampling loop gathered: rate windows, memory samples, flood goals sent."""

    windows: list[dict] = field(default_factory=list)
    memory: list[tuple[float, dict[str, int]]] = field(default_factory=list)
    flood_sent: int = 0


def sample_for(duration: float, stack: NodeProcess, counters: Counters, pids: dict[str, int],
               sample_s: float, flood_s: float, flood_start: float,
               failures: list[str]) -> Run:
    """Sample the rates and memory every ``sample_s`` for ``duration`` seconds, with the goal
    flood from ``flood_start``; then stop the flood and the stack (also on Ctrl-C)."""
    run = Run()
    started = time.monotonic()
    flood_on = flood_off = None

    def take_sample(since: float, since_counts: dict):
        """One window: rates since ``since``, every node's RSS now; printed."""
        now = time.monotonic()
        with counters.lock:
            counts = dict(counters.counts, commands=counters.commands)
        window = {topic: (counts[topic] - since_counts[topic]) / (now - since)
                  for topic in TARGETS_HZ if topic != "/ctr/joint_delta"}
        (stamp, applied), (since_stamp, since_applied) = counts["commands"], \
            since_counts["commands"]
        window["/ctr/joint_delta"] = (applied - since_applied) / max(
            (stamp - since_stamp) * 1e-9, 1e-9)
        window["t"] = now - started
        window["flood"] = flood_on is not None and since < (flood_off or now) and now > flood_on
        run.windows.append(window)
        sample = {name: rss_kib(pid) for name, pid in pids.items()}
        run.memory.append((now - started, sample))
        print(f"  t={window['t']:6.1f} s  " + "  ".join(
            f"{topic.rsplit('/', 1)[1]} {window[topic]:6.1f} Hz" for topic in TARGETS_HZ)
            + "  RSS " + " ".join(f"{name.split('_')[1]} {kib / 1024:.1f}"
                                  for name, kib in sample.items())
            + " MiB" + ("  (flood)" if window["flood"] else ""), flush=True)
        return now, counts

    last_sample = started
    with counters.lock:
        last_counts = dict(counters.counts, commands=counters.commands)
    flooder: NodeProcess | None = None
    try:
        while time.monotonic() - started < duration:
            if stack.process.poll() is not None:
                failures.append(f"ctr_launch exited with {stack.process.returncode}")
                break
            if flood_s > 0 and flooder is None and time.monotonic() - started >= flood_start:
                flooder = NodeProcess([sys.executable, __file__, "--flood-child",
                                       "--flood-s", str(flood_s)], name="flood",
                                      **joining_env())
            if flooder is not None and flood_on is None and "flood: start" in flooder.output:
                flood_on = time.monotonic()
            if flooder is not None and flood_off is None and (
                    "flood: sent" in flooder.output or flooder.process.poll() is not None):
                flood_off = time.monotonic()
            if flooder is not None and flooder.process.poll() not in (None, 0):
                failures.append(f"the goal flood failed:\n{flooder.output}")
                break
            if time.monotonic() - last_sample >= sample_s:
                last_sample, last_counts = take_sample(last_sample, last_counts)
            time.sleep(0.05)
        if time.monotonic() - last_sample > 1.0 and not failures:
            take_sample(last_sample, last_counts)  # the end of the run
    finally:  # also on Ctrl-C: stop the flood, then the stack in order (SIGINT)
        if flooder is not None:
            flooder.stop()
            flooder.__exit__(None, None, None)
        stack.stop()
    if flooder is not None:
        sent = re.search(r"flood: sent (\d+) goals in ([\d.]+) s", flooder.output)
        if sent:
            run.flood_sent = int(sent.group(1))
            print(f"flood: {run.flood_sent} goals at "
                  f"{run.flood_sent / float(sent.group(2)):.0f} Hz")
    if stack.process.returncode not in (0, None):
        failures.append(f"ctr_launch exited with status {stack.process.returncode}")
    return run


def report(run: Run, counters: Counters, warm_up: float, failures: list[str]) -> None:
    """Print the rate, memory and latest-goal tables; add what failed to ``failures``."""
    print()
    print(f"{'topic':<20} {'target Hz':>9} {'min Hz':>8} {'mean Hz':>8}")
    for topic, target in TARGETS_HZ.items():
        rates = [window[topic] for window in run.windows]
        low, mean = (min(rates), float(np.mean(rates))) if rates else (math.nan, math.nan)
        print(f"{topic:<20} {target:>9.0f} {low:>8.1f} {mean:>8.1f}")
        if not rates or low < MIN_RATE_FRACTION * target:
            failures.append(f"{topic}: window rate {low:.1f} Hz < {MIN_RATE_FRACTION:g} x "
                            f"{target:g} Hz")
    after = [(t, sample) for t, sample in run.memory if t >= warm_up]
    print()
    print(f"{'node':<20} {'RSS first MiB':>13} {'RSS last MiB':>12} {'growth %':>9}"
          f"   (first sample at or after {warm_up:g} s)")
    for name in NODES:
        if len(after) < 2:
            print(f"{name:<20} {'-':>13} {'-':>12} {'-':>9}")
            failures.append(f"{name}: fewer than 2 memory samples after {warm_up:g} s")
            continue
        first, last = after[0][1][name], after[-1][1][name]
        growth = (last - first) / first
        print(f"{name:<20} {first / 1024:>13.1f} {last / 1024:>12.1f} {100 * growth:>9.1f}")
        if growth >= MAX_RSS_GROWTH:
            failures.append(f"{name}: RSS grew {100 * growth:.1f} % (>= {100 * MAX_RSS_GROWTH:g})")
    print()
    print(f"latest goal: {counters.checked} statuses checked, {counters.late} late (another "
          f"goal >= {GOAL_GRACE_S:g} s after a change, at most {counters.max_late_s:.2f} s), "
          f"{counters.stale} stale (>= {STALE_S:g} s); {counters.goals_seen} goal changes "
          f"seen ({run.flood_sent} flood goals sent)")
    if counters.checked == 0:
        failures.append("latest goal: no status was checked")
    if counters.stale:
        failures.append(f"latest goal: {counters.stale} stale statuses, first: "
                        f"{counters.first_stale}")
    if counters.late > MAX_LATE_FRACTION * counters.checked:
        failures.append(f"latest goal: {counters.late} late statuses of {counters.checked} "
                        f"(> {100 * MAX_LATE_FRACTION:g} %)")


def soak(minutes: float, controller: str, policy: str | None, sample_s: float,
         flood_s: float, bag: Path) -> int:
    duration = 60.0 * minutes
    warm_up = min(60.0, duration / 2)
    flood_s = min(flood_s, 0.2 * duration)
    flood_start = duration / 2
    domain = ros_env()["ROS_DOMAIN_ID"]
    overrides = [f"policy.controller:={controller}"] + (
        [f"policy.policy:={policy}"] if policy else [])
    counters = Counters()
    failures: list[str] = []
    print(f"soak: {minutes:g} min, controller {controller}, domain {domain}, samples every "
          f"{sample_s:g} s, 1 kHz goal flood {flood_s:g} s from {flood_start:g} s", flush=True)
    with NodeProcess([executable("ctr_launch"), "--domain-id", domain, "record:=true",
                      "--bag", str(bag), *overrides],
                     name="ctr_launch") as stack, TopicProbe("soak_probe") as probe:
        subscribe_probe(probe.node, counters)
        pids = wait_until_running(stack, counters)
        run = sample_for(duration, stack, counters, pids, sample_s, flood_s, flood_start,
                         failures)
    report(run, counters, warm_up, failures)
    check_bag(bag, stack.output, failures, {"/ctr/goal": run.flood_sent})
    print()
    if failures:
        print("soak FAILED:\n  " + "\n  ".join(failures))
        return 1
    print("soak passed")
    return 0


def main(argv: list[str] | None = None) -> int:
    from ctr_core.runtime import DEFAULT_POLICY, PolicyLoadError, resolve_policy

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0, help="soak duration (min)")
    parser.add_argument("--controller", choices=("jacobian", "policy"), default="jacobian")
    parser.add_argument("--policy", default=DEFAULT_POLICY,
                        help="--controller policy: a shipped policy's name or an exported "
                             f"policy directory (default: {DEFAULT_POLICY})")
    parser.add_argument("--sample-s", type=float, default=30.0,
                        help="seconds between rate and memory samples")
    parser.add_argument("--flood-s", type=float, default=30.0,
                        help="seconds of 1 kHz goals from the middle of the run (at most a "
                             "fifth of it); 0 disables")
    parser.add_argument("--bag", type=Path, default=None,
                        help="bag folder to record to, kept (default: a temporary one, "
                             "removed at the end)")
    parser.add_argument("--flood-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.flood_child:
        return flood(args.flood_s)
    if not args.minutes > 0 or not args.sample_s > 0 or args.flood_s < 0:
        parser.error("--minutes and --sample-s must be > 0, --flood-s >= 0")
    policy = None
    if args.controller == "policy":
        try:
            policy = str(resolve_policy(args.policy))
        except PolicyLoadError as error:
            parser.error(f"--controller policy: {error}")
    if args.bag is not None:
        if args.bag.exists():
            parser.error(f"--bag {args.bag} exists")
        return soak(args.minutes, args.controller, policy, args.sample_s, args.flood_s,
                    args.bag)
    with tempfile.TemporaryDirectory(prefix="soak_") as folder:
        return soak(args.minutes, args.controller, policy, args.sample_s, args.flood_s,
                    Path(folder) / "bag")


if __name__ == "__main__":
    sys.exit(main())
