"""The launch file and ``ctr_launch`` take the same arguments and pass each to the node it is
meant for. The launch file runs here against stand-ins of the launch API (tests/launch_standins;
launch_ros is not on PyPI); tests/test_colcon_build.py loads the installed copy and checks that
every file and executable it names is installed."""

from __future__ import annotations

from pathlib import Path

import pytest
from launch_standins import entities, load_launch_description, stand_in

from ctr_bringup import launcher

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "src" / "ctr_bringup" / "launch" / "ctr_stack.launch.py"
SHARE = ROOT / "src" / "ctr_bringup"  # the source tree holds what setup.py installs to share/
# What each node must get from the launch arguments (written out, not read from the table).
EXPECTED_NODE_ARGUMENTS = {
    "ctr_sim_node": {"use_sim_time", "lockstep"},
    "ctr_trajectory_node": {"use_sim_time"},
    "ctr_policy_node": {"controller", "policy", "use_sim_time", "lockstep"},
}


def configuration(name: str):
    return stand_in("LaunchConfiguration", name)


@pytest.fixture(scope="module")
def description(monkeypatch_module):
    import ament_index_python.packages as packages

    monkeypatch_module.setattr(packages, "get_package_share_directory",
                               lambda package: str(SHARE) if package == "ctr_bringup"
                               else pytest.fail(f"the launch file looks up {package}"))
    return load_launch_description(LAUNCH_FILE)


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as patch:
        yield patch


def test_the_launch_file_declares_ctr_launchs_arguments(description) -> None:
    declared = {entity.args[0]: entity.kwargs for entity in
                entities(description, "DeclareLaunchArgument")}
    assert list(declared) == [argument.name for argument in launcher.LAUNCH_ARGUMENTS]
    assert set(declared) == {"controller", "policy", "record", "rviz", "params_file",
                             "use_sim_time", "lockstep"}
    for argument in launcher.LAUNCH_ARGUMENTS:
        kwargs = declared[argument.name]
        assert kwargs["description"] == argument.description
        assert kwargs["choices"] == (list(argument.choices) or None)
        if argument.name == "params_file":
            assert Path(kwargs["default_value"]) == SHARE / "config" / "ctr_stack.yaml"
        else:
            assert kwargs["default_value"] == argument.default
    assert declared["controller"]["default_value"] == "policy"
    assert declared["policy"]["default_value"] == "ego_decay_robust"


def test_every_argument_reaches_the_node_it_is_meant_for(description) -> None:
    nodes = {entity.kwargs.get("name", entity.kwargs["executable"]): entity
             for entity in entities(description, "Node")}
    for name, expected in EXPECTED_NODE_ARGUMENTS.items():
        parameters = nodes[name].kwargs["parameters"]
        assert parameters[0] == configuration("params_file"), name
        assert set(parameters[1]) == expected, name
        for argument in expected - {"use_sim_time"}:
            value = parameters[1][argument]
            assert value.args == (configuration(argument),), (name, argument)
        # Sim time when asked for, and in lockstep.
        assert parameters[1]["use_sim_time"].args == (stand_in("PythonExpression", [
            "'", configuration("use_sim_time"), "' == 'true' or '", configuration("lockstep"),
            "' == 'true'"]),), name
        assert "condition" not in nodes[name].kwargs, f"{name} must always start"
    assert nodes["ctr_policy_node"].kwargs["parameters"][1]["use_sim_time"].kwargs == \
        {"value_type": bool}
    recorder = nodes["ctr_record"]
    assert recorder.kwargs["package"] == "ctr_bringup"
    assert recorder.kwargs["condition"] == stand_in("IfCondition", configuration("record"))
    rviz = nodes["rviz2"]
    assert rviz.kwargs["condition"] == stand_in("IfCondition", configuration("rviz"))
    assert rviz.kwargs["arguments"][0] == "-d"
    assert Path(rviz.kwargs["arguments"][1]) == SHARE / "rviz" / "ctr.rviz"
    assert rviz.kwargs["parameters"][0]["use_sim_time"] == \
        nodes["ctr_sim_node"].kwargs["parameters"][1]["use_sim_time"]
    assert (SHARE / "rviz" / "ctr.rviz").is_file() and \
        (SHARE / "config" / "ctr_stack.yaml").is_file()


def test_ctr_launch_passes_the_same_arguments_to_the_same_nodes() -> None:
    arguments, overrides = launcher.parse_arguments(
        ["controller:=jacobian", "policy:=ego_decay", "use_sim_time:=TRUE",
         "policy.goal_tolerance:=0.002"])
    assert arguments["record"] == "false" and arguments["use_sim_time"] == "true"
    parameters = launcher.node_parameters(arguments)
    labels = {spec.package: spec.label for spec in launcher.NODES}
    for package, expected in EXPECTED_NODE_ARGUMENTS.items():
        items = parameters[labels[package]]
        assert {item.split(":=")[0] for item in items[1::2]} == expected, package
        assert "use_sim_time:=true" in items
    assert "controller:=jacobian" in parameters["policy"]
    assert "lockstep:=false" in parameters["sim"] and "lockstep:=false" in parameters["policy"]
    locked = launcher.node_parameters(launcher.parse_arguments(["lockstep:=true"])[0])
    assert all("use_sim_time:=true" in items for items in locked.values())
    assert "lockstep:=true" in locked["sim"] and "lockstep:=true" in locked["policy"]
    assert "policy:=ego_decay" in parameters["policy"]
    assert overrides["policy"] == ["-p", "goal_tolerance:=0.002"]
    commands = launcher.commands_for(arguments, overrides, without=[], bag=None)
    policy_command = commands["policy"][0]
    # The overrides come after the arguments, so a NODE.PARAM:=VALUE wins over an argument.
    assert policy_command.index("goal_tolerance:=0.002") > \
        policy_command.index("controller:=jacobian")
    assert set(commands) == {"sim", "trajectory", "policy"}


@pytest.mark.parametrize("items, message", [
    (["controller:=mpc"], "controller must be one of policy, jacobian"),
    (["record:=yes"], "record must be one of true, false"),
    (["speed:=3"], "neither ARGUMENT:=VALUE"),
    (["robot.rate_hz:=3"], "unknown node 'robot'"),
    (["params_file:=/no/such/file.yaml"], "parameter file '/no/such/file.yaml' not found"),
])
def test_ctr_launch_refuses_bad_arguments(items, message, capsys) -> None:
    assert launcher.main(items) == 2
    assert message in capsys.readouterr().err


def test_rviz_is_started_with_the_shipped_config_or_refused_clearly(monkeypatch) -> None:
    arguments, overrides = launcher.parse_arguments(["rviz:=true"])
    monkeypatch.setattr(launcher.shutil, "which", lambda name: None)
    with pytest.raises(launcher.LaunchError, match="executable 'rviz2'"):
        launcher.commands_for(arguments, overrides, without=["sim", "trajectory", "policy"],
                              bag=None)
    monkeypatch.setattr(launcher.shutil, "which", lambda name: f"/opt/bin/{name}")
    command = launcher.commands_for(arguments, overrides,
                                    without=["sim", "trajectory", "policy"], bag=None)
    assert command["rviz"][0][:3] == ["/opt/bin/rviz2", "-d", str(SHARE / "rviz" / "ctr.rviz")]


def test_a_recording_stopped_before_the_sim_was_up_is_warned_about(capsys) -> None:
    import threading

    stack = launcher.Stack(environment={})
    stack.ready = {"sim": threading.Event(), "policy": threading.Event()}
    stack.ready["policy"].set()
    interrupted = threading.Event()
    interrupted.set()  # Ctrl-C before the sim said it was ready
    assert launcher.supervise(stack, interrupted, duration=None, recording=True) == 0
    assert "warning: stopped before the sim was up: the bag holds no sim topics" in \
        capsys.readouterr().out
    stack.ready["sim"].set()
    assert launcher.supervise(stack, interrupted, duration=None, recording=True) == 0
    assert "warning" not in capsys.readouterr().out


def test_an_optional_node_that_exits_leaves_the_stack_running(capsys) -> None:
    """The recorder killed: said, with how to recover its bag, and the loop goes on (status 1
    at the end: the recording asked for is incomplete); a loop node's exit stops the stack."""
    import os
    import sys
    import threading

    stack = launcher.Stack(environment=dict(os.environ))
    stack.start("record", [sys.executable, "-c", "import os; os.kill(os.getpid(), 9)"])
    stack.start("sim", [sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stack.processes["record"].wait(30)
        assert launcher.supervise(stack, threading.Event(), duration=0.5, recording=True) == 1
        out = capsys.readouterr().out
        assert "[ctr_launch] record exited with status -9: the stack goes on without it; " \
               "its bag lacks" in out and "ctr_record --reindex BAG" in out
        assert stack.processes["sim"].poll() is None  # still running at the end
        assert out.count("record exited") == 1
    finally:
        stack.stop()

    stack = launcher.Stack(environment=dict(os.environ))
    stack.start("sim", [sys.executable, "-c", "raise SystemExit(3)"])
    stack.processes["sim"].wait(30)
    assert launcher.supervise(stack, threading.Event(), duration=30.0, recording=False) == 1
    assert "[ctr_launch] sim exited with status 3: stopping the stack" in capsys.readouterr().out
