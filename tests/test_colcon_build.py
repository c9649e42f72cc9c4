"""The workspace builds with colcon as on a ROS 2 install, giving the layout `ros2 run` uses
(install/<pkg>/lib/<pkg>/<exe>), and an executable runs from that install tree."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rosutil import ros_env

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = {
    "ctr_sim_node": ["ctr_sim_node"],
    "ctr_trajectory_node": ["ctr_trajectory_node"],
    "ctr_policy_node": ["ctr_policy_node"],
    "ctr_bringup": ["ctr_launch", "ctr_record"],
}


def test_colcon_build_gives_the_ros2_run_layout(tmp_path: Path) -> None:
    venv = Path(sys.prefix)
    env = ros_env(VIRTUAL_ENV=str(venv), PATH=f"{venv / 'bin'}{os.pathsep}{os.environ['PATH']}",
                  CMAKE_PREFIX_PATH=str(venv), AMENT_PREFIX_PATH=str(venv))
    install = tmp_path / "install"
    build = subprocess.run(
        [str(venv / "bin" / "colcon"), "--log-base", str(tmp_path / "log"), "build",
         "--base-paths", str(ROOT / "src"), "--build-base", str(tmp_path / "build"),
         "--install-base", str(install),
         "--cmake-args", "-DBUILD_TESTING=OFF", f"-DPython3_EXECUTABLE={sys.executable}"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    for package, names in EXECUTABLES.items():
        for name in names:
            assert (install / package / "lib" / package / name).is_file(), (package, name)
    assert (install / "ctr_bringup" / "share" / "ctr_bringup" / "config"
            / "ctr_stack.yaml").is_file()
    assert (install / "ctr_bringup" / "share" / "ctr_bringup" / "launch"
            / "ctr_stack.launch.py").is_file()
    assert (install / "ctr_interfaces" / "share" / "ctr_interfaces" / "msg"
            / "JointDelta.msg").is_file()
    # What `ros2 run ctr_trajectory_node ctr_trajectory_node --ros-args -p path:=spiral`
    # executes, after `source install/setup.bash`: it starts and rejects the parameter.
    executable = install / "ctr_trajectory_node" / "lib" / "ctr_trajectory_node" / \
        "ctr_trajectory_node"
    run = subprocess.run(
        ["bash", "-c", f"source {install / 'setup.bash'} && {executable} --ros-args "
         "-p path:=spiral"], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr
    assert "path must be one of" in run.stderr
