"""The workspace builds with colcon as on a ROS 2 install, with and without
``--symlink-install``, into the layout ``ros2 run`` uses (install/<pkg>/lib/<pkg>/<exe>), and
what it installs runs from outside the repository after ``source install/setup.bash``: the
installed policy node, with its default parameters (the shipped default policy, found
through the ament index), drives the installed sim (noise off) to a /ctr/goal and to a
/ctr/reach goal within 1 mm; the installed launch file names only installed files; and the
venv's executables still work in that environment."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from launch_standins import entities, load_launch_description
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ctr_ros_util.harness import NodeProcess, TopicProbe, goal_message, ros_env, wait_future

import ctr_core
from ctr_interfaces.action import Reach

ROOT = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)
EXECUTABLES = {
    "ctr_sim_node": ["ctr_sim_node"],
    "ctr_trajectory_node": ["ctr_trajectory_node"],
    "ctr_policy_node": ["ctr_policy_node"],
    "ctr_bringup": ["ctr_launch", "ctr_record"],
}
SHARED_FILES = [
    "ctr_bringup/share/ctr_bringup/config/ctr_stack.yaml",
    "ctr_bringup/share/ctr_bringup/launch/ctr_stack.launch.py",
    "ctr_bringup/share/ctr_bringup/rviz/ctr.rviz",
    "ctr_interfaces/share/ctr_interfaces/msg/JointDelta.msg",
    "ctr_interfaces/share/ctr_interfaces/action/Reach.action",
    "ctr_core/share/ctr_core/policies/ego_decay_robust/policy.json",
    "ctr_core/share/ctr_core/policies/ego_decay/actor.safetensors",
]
# Started by the launch file but not part of this workspace (a ROS 2 install's package).
EXTERNAL_EXECUTABLES = {("rviz2", "rviz2")}
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
NOISE_FREE = "-p rotation_noise_std:=0.0 -p extension_noise_std:=0.0 -p tracking_noise_std:=0.0"
# Prints where ctr_core was imported from, and how many of its solver's kernels were compiled
# and how many loaded from the on-disk cache, once every kernel the nodes use has run.
KERNEL_LOAD = """
import ctr_core, ctr_core._solver as solver
from ctr_core.kernels import compile_all
from numba.core.registry import CPUDispatcher
compile_all()
kernels = [value for value in vars(solver).values() if isinstance(value, CPUDispatcher)]
print(ctr_core.__file__, *(sum(sum(getattr(kernel.stats, counts).values()) for kernel in kernels)
                          for counts in ("cache_misses", "cache_hits")))
"""
# Goals the shipped default policy reaches from full extension in the env with margin (goal
# 17: 0.17 mm after 21 steps; goal 28: 0.41 mm after 29 steps).
GOAL_SEEDS = (17, 28)


def build_environment() -> dict[str, str]:
    """The venv active, its ament prefix exported before any setup file is sourced."""
    return ros_env(VIRTUAL_ENV=str(VENV), PATH=f"{VENV / 'bin'}{os.pathsep}{os.environ['PATH']}",
                   CMAKE_PREFIX_PATH=str(VENV), AMENT_PREFIX_PATH=str(VENV))


def sourced(install: Path, command: str, cwd: Path) -> list[str]:
    """``command`` run from ``cwd`` after ``source install/setup.bash``, as a user would."""
    return ["bash", "-c", f"cd {shlex.quote(str(cwd))} && source "
            f"{shlex.quote(str(install / 'setup.bash'))} && exec {command}"]


def _goal(seed: int) -> np.ndarray:
    return ctr_core.load_robot().sample_tip(np.random.default_rng(seed), min_z=0.1).position


def _wait_true_tip_within(probe: TopicProbe, goal: np.ndarray, tolerance: float,
                          timeout: float) -> None:
    def within(message: PoseStamped) -> bool:
        tip = message.pose.position
        return np.linalg.norm(np.array([tip.x, tip.y, tip.z]) - goal) <= tolerance

    probe.wait_for_messages("/ctr/tip_pose_true", condition=within, timeout=timeout)


@pytest.fixture(scope="class")
def install(request, tmp_path_factory) -> Path:
    """A workspace built by ``colcon build`` with the test class's ``BUILD_OPTIONS``."""
    workspace = tmp_path_factory.mktemp(f"colcon_{request.cls.__name__}")
    build = subprocess.run(
        [str(VENV / "bin" / "colcon"), "--log-base", str(workspace / "log"), "build",
         "--base-paths", str(ROOT / "src"), "--build-base", str(workspace / "build"),
         "--install-base", str(workspace / "install"), *request.cls.BUILD_OPTIONS,
         "--cmake-args", "-DBUILD_TESTING=OFF", f"-DPython3_EXECUTABLE={sys.executable}"],
        cwd=workspace, env=build_environment(), capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return workspace / "install"


class InstallChecks:
    """What a workspace install must do, for each way of building one (the subclasses: a
    class each, so that test workers can build the two at once)."""

    BUILD_OPTIONS: list[str] = []

    def test_the_install_has_the_ros2_run_layout_and_the_shared_files(
            self, install: Path) -> None:
        for package, names in EXECUTABLES.items():
            for name in names:
                assert (install / package / "lib" / package / name).is_file(), (package, name)
        for path in SHARED_FILES:
            assert (install / path).is_file(), path
        # What `ros2 run ctr_trajectory_node ctr_trajectory_node --ros-args -p path:=spiral`
        # executes: it starts and rejects the parameter.
        executable = install / "ctr_trajectory_node" / "lib" / "ctr_trajectory_node" / \
            "ctr_trajectory_node"
        run = subprocess.run(sourced(install, f"{executable} --ros-args -p path:=spiral",
                                     Path("/tmp")),
                             env=build_environment(), capture_output=True, text=True, timeout=120)
        assert run.returncode == 2, run.stdout + run.stderr
        assert "path must be one of" in run.stderr
        # The workspace's ctr_core loads its kernels from its own cache (colcon build compiled
        # them, or copied the source tree's): no node start compiles for a minute.
        command = f"{sys.executable} -c {shlex.quote(KERNEL_LOAD)}"
        loaded = subprocess.run(sourced(install, command, Path("/tmp")), env=build_environment(),
                                capture_output=True, text=True, timeout=300)
        assert loaded.returncode == 0, loaded.stdout + loaded.stderr
        location, compiled, loaded_from_cache = loaded.stdout.split()
        # (a symlink install imports it from the build folder's links to the sources)
        assert Path(location).is_relative_to(install.parent), location
        assert (int(compiled), int(loaded_from_cache) > 0) == (0, True), loaded.stdout

    def test_the_installed_launch_file_names_only_installed_files(
            self, install: Path, monkeypatch) -> None:
        prefixes = [str(path) for path in sorted(install.iterdir()) if path.is_dir()]
        monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join([*prefixes, str(VENV)]))
        description = load_launch_description(
            install / "ctr_bringup" / "share" / "ctr_bringup" / "launch" / "ctr_stack.launch.py")
        defaults = {entity.args[0]: entity.kwargs["default_value"]
                    for entity in entities(description, "DeclareLaunchArgument")}
        assert Path(defaults["params_file"]).is_file()
        assert Path(defaults["params_file"]).is_relative_to(install)
        nodes = entities(description, "Node")
        assert len(nodes) == 5
        for node in nodes:
            package, executable = node.kwargs["package"], node.kwargs["executable"]
            if (package, executable) in EXTERNAL_EXECUTABLES:
                continue
            assert (install / package / "lib" / package / executable).is_file(), executable
        for node in nodes:
            for argument in node.kwargs.get("arguments", []):
                if isinstance(argument, str) and argument.startswith("/"):
                    assert Path(argument).is_file() and Path(argument).is_relative_to(install)

    def test_the_installed_default_policy_node_drives_the_installed_sim(
            self, install: Path, tmp_path: Path) -> None:
        environment = build_environment()
        lib = {package: install / package / "lib" / package for package in EXECUTABLES}
        policy_command = sourced(install, str(lib["ctr_policy_node"] / "ctr_policy_node"),
                                 tmp_path)
        sim_command = sourced(install, f"{lib['ctr_sim_node'] / 'ctr_sim_node'} --ros-args "
                              f"{NOISE_FREE}", tmp_path)
        with NodeProcess(policy_command, name="installed policy node", **environment) as policy, \
                NodeProcess(sim_command, name="installed sim", **environment) as sim, \
                TopicProbe() as probe:
            started = policy.wait_for(r"controller policy:(\S+) ", timeout=60)
            assert started.group(1) == "ego_decay_robust"
            sim.wait_for("simulating", timeout=120)
            probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
            topic_goal, reach_goal = (_goal(seed) for seed in GOAL_SEEDS)
            probe.publisher("/ctr/goal", PointStamped, RELIABLE).publish(goal_message(topic_goal))
            _wait_true_tip_within(probe, topic_goal, 1e-3, timeout=60)

            client = ActionClient(probe.node, Reach, "/ctr/reach")
            assert client.wait_for_server(timeout_sec=30)
            request = Reach.Goal(target=goal_message(reach_goal))
            request.timeout.sec = 30
            # (Requests from the spin thread: rclpy 7.1's action client can lose the answer to
            # one made from another thread; see TopicProbe.in_spin_thread.)
            handle = wait_future(probe.in_spin_thread(client.send_goal_async, request))
            assert handle.accepted
            answer = wait_future(probe.in_spin_thread(handle.get_result_async))
            assert answer.status == GoalStatus.STATUS_SUCCEEDED, answer.result.error_msg
            assert answer.result.success and answer.result.error <= 1e-3
            _wait_true_tip_within(probe, reach_goal, 1e-3, timeout=10)
            assert policy.stop() == 0, policy.output
            assert sim.stop() == 0, sim.output

    def test_the_venv_executables_still_work_with_the_install_sourced(
            self, install: Path, tmp_path: Path) -> None:
        environment = build_environment()
        with NodeProcess(sourced(install, str(VENV / "bin" / "ctr_policy_node"), tmp_path),
                         name="venv policy node", **environment) as policy:
            assert policy.wait_for(r"controller policy:(\S+) ", timeout=60).group(1) == \
                "ego_decay_robust"
            assert policy.stop() == 0, policy.output
        command = sourced(install, f"{VENV / 'bin' / 'ctr_launch'} controller:=mpc", tmp_path)
        run = subprocess.run(command, env=environment, capture_output=True, text=True, timeout=60)
        assert run.returncode == 2 and "controller must be one of" in run.stderr, run.stderr


class TestCopyInstall(InstallChecks):
    BUILD_OPTIONS = []


class TestSymlinkInstall(InstallChecks):
    BUILD_OPTIONS = ["--symlink-install"]
