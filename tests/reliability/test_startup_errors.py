"""Startup errors (issue item 3): every node exits with status 2 within seconds and prints one
line ``<exe>: error: ...`` that names the problem, and no traceback. Bad parameters, a bad
robot YAML, and missing, corrupt or mismatched policies (random-weight policies written by the
exporter's own writer, so only the fault under test differs from a good one)."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from reliability_util import write_random_policy
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable

import ctr_core
from ctr_core.description import description_from_mapping
from ctr_interfaces.msg import ControllerStatus

TABLE1 = Path(ctr_core.__file__).parent / "robots" / "table1.yaml"
EXIT_WITHIN_S = 30.0


def _other_robot() -> ctr_core.Robot:
    """Table I with tube 1 one centimetre shorter: another robot, another digest."""
    data = yaml.safe_load(TABLE1.read_text())
    data["name"] = "table1_short"
    data["tubes"][0]["straight_length"] -= 0.01
    return ctr_core.Robot(description_from_mapping(data, "table1_short"))


def _files(tmp_path: Path) -> dict[str, Path]:
    """The files the cases refer to, made in ``tmp_path``."""
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text(TABLE1.read_text().replace("outer_diameter: ", "outer_diameter: -", 1))
    unknown_field = tmp_path / "unknown_field.yaml"
    unknown_field.write_text(TABLE1.read_text().replace(
        "    precurvature: 13.1", "    precurvature: 13.1\n    stiffnes: 3.0", 1))
    good = write_random_policy(tmp_path / "good")
    corrupt = write_random_policy(tmp_path / "corrupt")
    (corrupt / "actor.safetensors").write_bytes(bytes(range(256)) * 8)
    not_json = write_random_policy(tmp_path / "not_json")
    (not_json / "policy.json").write_text("{'format': 'ctr-ddpg-actor',")
    binary_json = write_random_policy(tmp_path / "binary_json")  # e.g. a pickle
    (binary_json / "policy.json").write_bytes(b"\x80\x04\x95" + bytes(range(256)))
    no_weights = write_random_policy(tmp_path / "no_weights")
    (no_weights / "actor.safetensors").unlink()
    other_robot = write_random_policy(tmp_path / "other_robot", robot=_other_robot())
    proprioceptive = write_random_policy(tmp_path / "proprioceptive",
                                         representation="proprioceptive")
    wrong_format = write_random_policy(tmp_path / "wrong_format")
    metadata = json.loads((wrong_format / "policy.json").read_text())
    metadata["format"] = "something-else"
    (wrong_format / "policy.json").write_text(json.dumps(metadata))
    return {"bad_yaml": bad_yaml, "unknown_field": unknown_field, "good": good,
            "corrupt": corrupt, "not_json": not_json, "binary_json": binary_json,
            "no_weights": no_weights, "other_robot": other_robot,
            "proprioceptive": proprioceptive, "wrong_format": wrong_format,
            "missing": tmp_path / "no_such_policy"}


BAD_STARTS = [
    # Parameters.
    ("ctr_sim_node", ["-p", "rate_hz:=-5.0"], "rate_hz must be > 0"),
    ("ctr_sim_node", ["-p", "substeps:=0"], "substeps must be >= 1"),
    ("ctr_sim_node", ["-p", "initial_joints:=[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]"],
     "initial_joints"),
    ("ctr_sim_node", ["-p", "robot_file:={bad_yaml}"], "outer_diameter"),
    ("ctr_sim_node", ["-p", "robot_file:={unknown_field}"], "unknown field(s) ['stiffnes']"),
    ("ctr_sim_node", ["-p", "robot_file:=/nonexistent/robot.yaml"], "cannot read robot file"),
    ("ctr_trajectory_node", ["-p", "path:=spiral"], "path must be one of"),
    ("ctr_trajectory_node", ["-p", "period_s:=-0.2"], "period_s must be > 0"),
    ("ctr_trajectory_node", ["-p", "path:=waypoints", "-p", "waypoints_file:=/nonexistent.csv"],
     "cannot read waypoints"),
    ("ctr_policy_node", ["-p", "controller:=mpc"], "controller must be one of"),
    ("ctr_policy_node", ["-p", "controller:=jacobian", "-p", "rate_hz:=-100"],
     "rate_hz must be > 0"),
    ("ctr_policy_node", ["-p", "robot_file:={unknown_field}"], "unknown field(s) ['stiffnes']"),
    ("ctr_policy_node", ["-p", "policy:={good}", "-p", "representation:=joint_angles"],
     "representation must be one of"),
    ("ctr_policy_node", ["-p", "policy:={good}", "-p", "goal_distance_limit:=-0.05"],
     "goal_distance_limit must be >= 0"),
    ("ctr_policy_node", ["-p", "clicked_point_goals:=maybe"],
     "clicked_point_goals must be true or false"),
    ("ctr_trajectory_node", ["-p", "loop:=1"], "loop must be true or false"),
    # Policies.
    ("ctr_policy_node", ["-p", "policy:={missing}"], "no such directory"),
    ("ctr_policy_node", ["-p", "policy:=ego_decay_gone"],
     "not a shipped policy (one of ego_decay, ego_decay_robust) and no such directory"),
    ("ctr_policy_node", ["-p", "policy:=''"], "policy: empty"),
    ("ctr_policy_node", ["-p", "policy:={corrupt}"], "actor.safetensors is corrupt"),
    ("ctr_policy_node", ["-p", "policy:={no_weights}"], "actor.safetensors is missing"),
    ("ctr_policy_node", ["-p", "policy:={not_json}"], "policy.json is not JSON"),
    ("ctr_policy_node", ["-p", "policy:={binary_json}"], "policy.json is not JSON"),
    ("ctr_policy_node", ["-p", "policy:={wrong_format}"], "is not a ctr-ddpg-actor file"),
    ("ctr_policy_node", ["-p", "policy:={other_robot}"],
     "was exported for robot 'table1_short'"),
    ("ctr_policy_node", ["-p", "policy:={proprioceptive}", "-p", "representation:=egocentric"],
     "uses the proprioceptive joint representation, not egocentric"),
]


CONCURRENT_STARTS = 3  # the cases run a few at a time: each start is mostly imports


@dataclass
class Outcome:
    """How one bad start ended: exit code, seconds to exit, output lines."""

    code: int | None
    elapsed: float
    lines: list[str]

    @property
    def output(self) -> str:
        return "\n".join(self.lines)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> list[Outcome]:
    """Every case of :data:`BAD_STARTS`, started a few at a time, waited for (60 s each)."""
    files = _files(tmp_path_factory.mktemp("bad_starts"))
    pending = list(enumerate(BAD_STARTS))
    running: dict[int, tuple[NodeProcess, float]] = {}
    results: dict[int, Outcome] = {}
    try:
        while pending or running:
            while pending and len(running) < CONCURRENT_STARTS:
                index, (name, arguments, _) = pending.pop(0)
                arguments = [argument.format(**files) for argument in arguments]
                # faulthandler: a start that hangs prints every thread's stack on SIGABRT
                running[index] = (NodeProcess([executable(name), "--ros-args", *arguments],
                                              PYTHONFAULTHANDLER="1"), time.monotonic())
            for index, (node, started) in list(running.items()):
                code = node.process.poll()
                overdue = time.monotonic() - started > 60.0
                if code is None and not overdue:
                    continue
                if code is None:  # still running after 60 s: where it hangs, then kill it
                    node.process.send_signal(signal.SIGABRT)
                    try:
                        node.process.wait(5.0)
                    except subprocess.TimeoutExpired:
                        pass
                node.stop(signal.SIGKILL)
                results[index] = Outcome(code, time.monotonic() - started, list(node.lines))
                del running[index]
            time.sleep(0.05)  # polling the exit codes of child processes
    finally:
        for node, _ in running.values():
            node.stop(signal.SIGKILL)
    return [results[index] for index in range(len(BAD_STARTS))]


@pytest.mark.parametrize("index", range(len(BAD_STARTS)),
                         ids=[f"{name}-{message}" for name, _, message in BAD_STARTS])
def test_bad_startup_exits_with_one_clear_line(index: int, outcomes: list[Outcome]) -> None:
    name, _, message = BAD_STARTS[index]
    outcome = outcomes[index]
    assert outcome.code == 2, outcome.output
    assert outcome.elapsed < EXIT_WITHIN_S, f"exited after {outcome.elapsed:.1f} s"
    lines = [line for line in outcome.lines if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"{name}: error:"), outcome.output
    assert message in lines[0], outcome.output
    assert "Traceback" not in outcome.output


@pytest.mark.parametrize("representation, limit, logged", [
    ("''", "''", r"mm; waiting"), ("egocentric", "0.05", r", goal distance limit 50 mm; waiting")])
def test_good_random_policy_starts(representation: str, limit: str, logged: str,
                                   tmp_path: Path) -> None:
    """The control case: the same writer's unaltered policy starts (so each failure above is
    the fault it names, not the writer), with the representation unset or matching, and with
    the policy's goal distance limit (none) or a set one."""
    policy = write_random_policy(tmp_path / "good")
    with NodeProcess([executable("ctr_policy_node"), "--ros-args", "-p", f"policy:={policy}",
                      "-p", f"representation:={representation}",
                      "-p", f"goal_distance_limit:={limit}"]) as node, \
            TopicProbe() as probe:
        node.wait_for(r"controller policy:.*" + logged + " for a goal", timeout=60)
        probe.subscribe("/ctr/status", ControllerStatus, 10)
        # Spinning (its timer publishes the idle status): Ctrl-C from here on is clean. (Between
        # the constructor and rclpy.spin it may not be: the context is shut down before the
        # executor exists.)
        status = probe.wait_for_messages("/ctr/status", timeout=30)[0]
        assert status.controller.startswith("policy:") and not status.has_goal
        assert node.stop() == 0, node.output
    assert "error" not in node.output.lower() and "Traceback" not in node.output
