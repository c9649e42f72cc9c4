"""The shipped RViz config (src/ctr_bringup/rviz/ctr.rviz) shows what the stack publishes.

RViz cannot run here, so this checks the file against what rviz2 reads and against the real
sim and trajectory nodes, started as processes with the stack's parameter file: the config
has rviz2's layout; its fixed frame is the frame the nodes publish in; every display is an
rviz_default_plugins class shown with its message type; every display's topic is published
with that type and a QoS the display matches (transient-local where the publisher latches, so
RViz started late still shows the shape, the path and the goal), and messages arrive through
the display's QoS; the Publish Point tool sends to /clicked_point; setup.py installs the file.
"""

from __future__ import annotations

import ast
import contextlib
import fnmatch
import importlib
import time
from pathlib import Path

import pytest
import yaml
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSCompatibility,
                       QoSProfile, ReliabilityPolicy, qos_check_compatible)
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable

ROOT = Path(__file__).resolve().parents[1]
BRINGUP = ROOT / "src" / "ctr_bringup"
RVIZ_FILE = BRINGUP / "rviz" / "ctr.rviz"
PARAMS_FILE = BRINGUP / "config" / "ctr_stack.yaml"

# The rviz_default_plugins displays this config may use and the message type each subscribes
# to (rviz_default_plugins/plugins_description.xml); None: the display has no topic.
DISPLAY_MESSAGE_TYPES = {
    "rviz_default_plugins/Grid": None,
    "rviz_default_plugins/Path": "nav_msgs/msg/Path",
    "rviz_default_plugins/MarkerArray": "visualization_msgs/msg/MarkerArray",
    "rviz_default_plugins/PointStamped": "geometry_msgs/msg/PointStamped",
    "rviz_default_plugins/Pose": "geometry_msgs/msg/PoseStamped",
}
# The stack's outputs someone watching the robot needs on screen.
REQUIRED_TOPICS = {"/ctr/backbone", "/ctr/markers", "/ctr/desired_path", "/ctr/goal",
                   "/ctr/tip_pose"}
# QoS property values as rviz2 writes them (rviz_common's QosProfileProperty).
DURABILITY = {"Transient Local": DurabilityPolicy.TRANSIENT_LOCAL,
              "Volatile": DurabilityPolicy.VOLATILE}
RELIABILITY = {"Reliable": ReliabilityPolicy.RELIABLE,
               "Best Effort": ReliabilityPolicy.BEST_EFFORT}
HISTORY = {"Keep Last": HistoryPolicy.KEEP_LAST, "Keep All": HistoryPolicy.KEEP_ALL}

# Start-up only: the sim node's first start may compile its numba kernels.
STARTUP_TIMEOUT_S = 90.0
MESSAGE_TIMEOUT_S = 30.0


def _message_class(type_name: str):
    """``nav_msgs/msg/Path`` -> the Python class ``nav_msgs.msg.Path``."""
    package, interface, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{interface}"), name)


def _display_qos(topic: dict) -> QoSProfile:
    """The subscription QoS a display's Topic property gives rviz2."""
    # rviz2 leaves liveliness at the system default, which the DDS layer makes automatic;
    # said explicitly, so that the compatibility check has no "system default" to warn about.
    return QoSProfile(depth=int(topic["Depth"]), history=HISTORY[topic["History Policy"]],
                      reliability=RELIABILITY[topic["Reliability Policy"]],
                      durability=DURABILITY[topic["Durability Policy"]],
                      liveliness=LivelinessPolicy.AUTOMATIC)


def _flatten(displays: list[dict]) -> list[dict]:
    """Displays, those inside rviz_common/Group displays included."""
    flat = []
    for display in displays:
        if display["Class"] == "rviz_common/Group":
            flat.extend(_flatten(display.get("Displays") or []))
        else:
            flat.append(display)
    return flat


def _frame_ids(message) -> set[str]:
    """The frames a message is stamped in (each marker of a MarkerArray has its own)."""
    if hasattr(message, "markers"):
        return {marker.header.frame_id for marker in message.markers}
    return {message.header.frame_id}


@pytest.fixture(scope="module")
def config() -> dict:
    return yaml.safe_load(RVIZ_FILE.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def topic_displays(config) -> list[dict]:
    return [display for display in _flatten(config["Visualization Manager"]["Displays"])
            if "Topic" in display]


@pytest.fixture(scope="module")
def stack(topic_displays):
    """The probe, once the sim and trajectory nodes publish every display topic; it
    subscribes to each topic with its display's QoS, as rviz2 would."""
    arguments = ["--ros-args", "--params-file", str(PARAMS_FILE)]
    with contextlib.ExitStack() as nodes:
        sim = nodes.enter_context(NodeProcess([executable("ctr_sim_node"), *arguments]))
        trajectory = nodes.enter_context(
            NodeProcess([executable("ctr_trajectory_node"), *arguments]))
        sim.wait_for("simulating", timeout=STARTUP_TIMEOUT_S)
        trajectory.wait_for(r"path of \d+ goals", timeout=STARTUP_TIMEOUT_S)
        probe = nodes.enter_context(TopicProbe("rviz_config_probe"))
        topics = {display["Topic"]["Value"] for display in topic_displays}
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while missing := sorted(topic for topic in topics
                                if not probe.node.get_publishers_info_by_topic(topic)):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no publisher of {missing} within {STARTUP_TIMEOUT_S} s;"
                                   f"\nsim:\n{sim.output}\ntrajectory:\n{trajectory.output}")
            time.sleep(0.05)  # the interval of polling the graph, not a wait for an event
        # Subscribed only now, after the nodes' first messages: the latched ones (the desired
        # path is published once) must still arrive through a Transient Local display.
        for display in topic_displays:
            topic = display["Topic"]
            probe.subscribe(topic["Value"],
                            _message_class(DISPLAY_MESSAGE_TYPES[display["Class"]]),
                            _display_qos(topic))
        yield probe
        nodes.close()
        for node in (sim, trajectory):
            assert node.process.returncode == 0, node.output


def test_config_has_the_layout_rviz2_reads(config) -> None:
    manager = config["Visualization Manager"]
    assert isinstance(manager["Displays"], list) and manager["Displays"]
    for display in _flatten(manager["Displays"]):
        assert {"Class", "Name", "Enabled"} <= display.keys(), display
    names = [display["Name"] for display in _flatten(manager["Displays"])]
    assert len(names) == len(set(names)), names
    assert manager["Global Options"]["Fixed Frame"]
    assert all("Class" in tool for tool in manager["Tools"])
    view = manager["Views"]["Current"]
    assert view["Class"] == "rviz_default_plugins/Orbit"
    assert view["Target Frame"] == "<Fixed Frame>"
    assert "rviz_common/Displays" in {panel["Class"] for panel in config["Panels"]}
    # Metres at the robot's scale (~0.4 m at full extension): rviz's defaults, 1 m cells
    # seen from 10 m, would show it as a speck.
    grid = next(display for display in manager["Displays"]
                if display["Class"] == "rviz_default_plugins/Grid")
    assert 0.005 <= grid["Cell Size"] <= 0.05
    assert 0.1 <= view["Distance"] <= 2.0


def test_every_display_is_a_known_class_shown_with_its_message_type(config) -> None:
    displays = _flatten(config["Visualization Manager"]["Displays"])
    for display in displays:
        assert display["Class"] in DISPLAY_MESSAGE_TYPES, display["Class"]
        has_topic = DISPLAY_MESSAGE_TYPES[display["Class"]] is not None
        assert ("Topic" in display) == has_topic, display
        if has_topic:
            assert {"Value", "Depth", "Durability Policy", "History Policy",
                    "Reliability Policy"} <= display["Topic"].keys(), display
    assert REQUIRED_TOPICS <= {display["Topic"]["Value"] for display in displays
                               if "Topic" in display}


def test_fixed_frame_is_the_frame_the_stack_publishes_in(config, topic_displays,
                                                         stack) -> None:
    fixed_frame = config["Visualization Manager"]["Global Options"]["Fixed Frame"]
    parameters = yaml.safe_load(PARAMS_FILE.read_text(encoding="utf-8"))
    for node in ("ctr_sim_node", "ctr_trajectory_node"):
        assert parameters[node]["ros__parameters"]["frame_id"] == fixed_frame, node
    # No TF in the stack: RViz shows a message only if it is stamped in the fixed frame.
    for display in topic_displays:
        topic = display["Topic"]["Value"]
        message = stack.wait_for_messages(topic, timeout=MESSAGE_TIMEOUT_S)[0]
        assert _frame_ids(message) == {fixed_frame}, topic


def test_display_topics_are_published_with_their_type_and_a_matching_qos(
        topic_displays, stack) -> None:
    for display in topic_displays:
        topic = display["Topic"]["Value"]
        display_qos = _display_qos(display["Topic"])
        publishers = stack.node.get_publishers_info_by_topic(topic)
        assert publishers, topic
        for publisher in publishers:
            assert publisher.topic_type == DISPLAY_MESSAGE_TYPES[display["Class"]], topic
            offered = publisher.qos_profile
            compatibility, reason = qos_check_compatible(offered, display_qos)
            assert compatibility == QoSCompatibility.OK, f"{topic}: {reason}"
            # Compatible is not enough: a Volatile display of a latched topic would miss
            # what was published before RViz started (the desired path, published once).
            assert display_qos.durability == offered.durability, topic
            if display_qos.reliability == ReliabilityPolicy.RELIABLE:
                assert offered.reliability == ReliabilityPolicy.RELIABLE, topic


def test_publish_point_tool_publishes_on_clicked_point(config) -> None:
    # The policy node takes goals from /clicked_point; a click publishes one point only.
    tools = [tool for tool in config["Visualization Manager"]["Tools"]
             if tool["Class"] == "rviz_default_plugins/PublishPoint"]
    assert len(tools) == 1
    assert tools[0]["Topic"]["Value"] == "/clicked_point"
    assert tools[0]["Single click"] is True


def _installed_globs(setup_file: Path) -> dict[str, list[str]]:
    """setup.py's ``data_files`` entries ``(destination, glob(pattern))``, by destination
    (``PACKAGE_NAME`` substituted), read with ast rather than by running setup()."""
    tree = ast.parse(setup_file.read_text(encoding="utf-8"))
    constants = {target.id: node.value.value for node in tree.body
                 if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
                 for target in node.targets if isinstance(target, ast.Name)}

    def text(node: ast.expr) -> str:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.JoinedStr):
            return "".join(text(part) for part in node.values)
        if isinstance(node, ast.FormattedValue) and isinstance(node.value, ast.Name):
            return str(constants[node.value.id])
        raise ValueError(f"unexpected expression in data_files: {ast.unparse(node)}")

    globs: dict[str, list[str]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Tuple) and len(node.elts) == 2:
            destination, files = node.elts
            if isinstance(files, ast.Call) and getattr(files.func, "id", None) == "glob":
                globs.setdefault(text(destination), []).append(text(files.args[0]))
    return globs


def test_setup_installs_the_rviz_config() -> None:
    globs = _installed_globs(BRINGUP / "setup.py")
    relative = RVIZ_FILE.relative_to(BRINGUP).as_posix()
    assert any(fnmatch.fnmatch(relative, pattern)
               for pattern in globs.get("share/ctr_bringup/rviz", [])), globs
