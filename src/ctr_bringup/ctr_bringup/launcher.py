"""``ctr_launch``: start the stack on a machine without ``ros2 launch`` (this project's PyPI
ROS 2), with the shipped parameters plus overrides.

    ctr_launch [--params-file FILE] [--record [--bag DIR]] [--without NODE] [--duration S]
               [--domain-id N] [NODE.PARAM:=VALUE ...]

Sim, policy and trajectory nodes (and the recorder with ``--record``) run as separate
processes; their output is forwarded line by line behind ``[sim]``, ``[policy]``,
``[trajectory]``, ``[record]``. Ctrl-C (or SIGTERM, or the end of ``--duration``) stops them
in order: controller first, recorder last, so the bag holds everything. If a node exits on its
own, the launcher stops the others and exits with status 1. DDS stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the environment says otherwise.

On a ROS 2 install, ``ros2 launch ctr_bringup ctr_stack.launch.py`` does the same with the
same parameter file.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ctr_core.processes import die_with_parent

PACKAGE = "ctr_bringup"
PARAMS_FILE = "ctr_stack.yaml"


@dataclass(frozen=True)
class NodeSpec:
    """One process of the stack: its short label, ROS package and executable."""

    label: str
    package: str
    executable: str


NODES = (
    NodeSpec("sim", "ctr_sim_node", "ctr_sim_node"),
    NodeSpec("trajectory", "ctr_trajectory_node", "ctr_trajectory_node"),
    NodeSpec("policy", "ctr_policy_node", "ctr_policy_node"),
)
RECORDER = NodeSpec("record", PACKAGE, "ctr_record")
# Stop the controller first (no commands to a stopping sim), the recorder last.
STOP_ORDER = ("policy", "trajectory", "sim", "record")


class LaunchError(RuntimeError):
    """The stack cannot be started as asked."""


def _ament_path(lookup: str, package: str) -> Path | None:
    """``get_package_<lookup>`` of the ament index, or None where there is no index (the venv
    without AMENT_PREFIX_PATH) or no such package."""
    try:
        from ament_index_python import packages
        return Path(getattr(packages, f"get_package_{lookup}")(package))
    except (ImportError, OSError, LookupError):  # PackageNotFoundError is a KeyError
        return None


def default_params_file() -> Path:
    """The shipped parameter file: from the ament index on a colcon install, else from this
    package's source tree (the venv's editable install)."""
    shared = _ament_path("share_directory", PACKAGE)
    if shared is not None and (shared / "config" / PARAMS_FILE).is_file():
        return shared / "config" / PARAMS_FILE
    return Path(__file__).resolve().parents[1] / "config" / PARAMS_FILE


def find_executable(spec: NodeSpec) -> str:
    """Path of a node's executable: beside this Python (the venv's bin), under
    ``<prefix>/lib/<package>`` of a colcon install, or on PATH."""
    beside = Path(sys.executable).parent / spec.executable
    if beside.is_file():
        return str(beside)
    prefix = _ament_path("prefix", spec.package)
    if prefix is not None and (prefix / "lib" / spec.package / spec.executable).is_file():
        return str(prefix / "lib" / spec.package / spec.executable)
    found = shutil.which(spec.executable)
    if found is None:
        raise LaunchError(f"executable '{spec.executable}' of package '{spec.package}' not "
                          "found (run `make setup`, or source a colcon install)")
    return found


def parse_overrides(items: list[str]) -> dict[str, list[str]]:
    """``NODE.PARAM:=VALUE`` items as ``--ros-args -p PARAM:=VALUE`` arguments per node label.

    :raises LaunchError: an item of another form, or an unknown node label
    """
    labels = {spec.label for spec in NODES}
    overrides: dict[str, list[str]] = {label: [] for label in labels}
    for item in items:
        target, separator, value = item.partition(":=")
        label, dot, name = target.partition(".")
        if not separator or not dot or not name:
            raise LaunchError(f"override '{item}' is not NODE.PARAM:=VALUE "
                              f"(NODE one of {', '.join(sorted(labels))})")
        if label not in labels:
            raise LaunchError(f"override '{item}': unknown node '{label}' "
                              f"(one of {', '.join(sorted(labels))})")
        overrides[label] += ["-p", f"{name}:={value}"]
    return overrides


def _terminate_with_parent() -> None:
    """In the child before exec: SIGTERM it if the launcher dies, even by SIGKILL, so that no
    node outlives its launcher. Elsewhere Ctrl-C and SIGTERM still stop the children in
    order."""
    die_with_parent(signal.SIGTERM)


class Stack:
    """The running processes, their forwarded output, and an orderly stop."""

    def __init__(self, environment: dict[str, str]) -> None:
        self.environment = environment
        self.processes: dict[str, subprocess.Popen] = {}
        self._print_lock = threading.Lock()
        self._readers: list[threading.Thread] = []
        self.stopping = False

    def say(self, label: str, line: str) -> None:
        with self._print_lock:
            print(f"[{label}] {line}", flush=True)

    def start(self, label: str, command: list[str]) -> None:
        process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=self.environment, start_new_session=True, bufsize=1,
            preexec_fn=_terminate_with_parent)
        self.processes[label] = process

    def forward_output(self) -> None:
        """Start forwarding every process's output (after all are started: no threads while
        forking)."""
        for label, process in self.processes.items():
            reader = threading.Thread(target=self._forward, args=(label, process), daemon=True)
            reader.start()
            self._readers.append(reader)

    def _forward(self, label: str, process: subprocess.Popen) -> None:
        for line in process.stdout:
            self.say(label, line.rstrip("\n"))

    def died(self) -> tuple[str, int] | None:
        """A node that exited on its own: (label, exit code)."""
        for label, process in self.processes.items():
            code = process.poll()
            if code is not None:
                return label, code
        return None

    def stop(self, timeout: float = 10.0) -> None:
        """SIGINT each running process in :data:`STOP_ORDER`, SIGKILL after ``timeout``."""
        self.stopping = True
        for label in STOP_ORDER:
            process = self.processes.get(label)
            if process is None or process.poll() is not None:
                continue
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.say("ctr_launch", f"{label} did not stop within {timeout:g} s: killed")
                process.kill()
                process.wait()
        for reader in self._readers:
            reader.join(2.0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ctr_launch", description="Start the CTR stack (sim, trajectory, policy, and "
        "optionally the recorder) as separate processes.")
    parser.add_argument("--params-file", type=Path, default=None,
                        help="ROS parameter YAML for all nodes (default: the shipped one)")
    parser.add_argument("--record", action="store_true", help="also record /ctr/* to a bag")
    parser.add_argument("--bag", type=Path, default=None,
                        help="bag directory for --record (default: rosbag2_<time>)")
    parser.add_argument("--without", action="append", default=[],
                        choices=[spec.label for spec in NODES], help="do not start this node")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop after this many seconds (default: run until Ctrl-C)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID for the nodes (default: the environment's)")
    parser.add_argument("overrides", nargs="*", metavar="NODE.PARAM:=VALUE",
                        help="parameter overrides, e.g. policy.controller:=jacobian")
    return parser


def main(argv: list[str] | None = None) -> int:
    arguments = build_parser().parse_args(argv)
    try:
        overrides = parse_overrides(arguments.overrides)
        params_file = arguments.params_file or default_params_file()
        if not params_file.is_file():
            raise LaunchError(f"parameter file '{params_file}' not found")
        if arguments.duration is not None and not arguments.duration > 0:
            raise LaunchError(f"--duration must be > 0, got {arguments.duration}")
        if arguments.domain_id is not None and not 0 <= arguments.domain_id <= 232:
            raise LaunchError(f"--domain-id must be in 0..232, got {arguments.domain_id}")
        specs = [spec for spec in NODES if spec.label not in arguments.without]
        commands = {spec.label: [find_executable(spec), "--ros-args", "--params-file",
                                 str(params_file), *overrides[spec.label]] for spec in specs}
        if arguments.record:
            commands["record"] = [find_executable(RECORDER)] + (
                ["-o", str(arguments.bag)] if arguments.bag else [])
    except LaunchError as error:
        print(f"ctr_launch: error: {error}", file=sys.stderr)
        return 2

    environment = dict(os.environ)
    environment.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    environment["PYTHONUNBUFFERED"] = "1"
    # A child venv python must bootstrap its own library path (see the shared ROS notes).
    environment.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    if arguments.domain_id is not None:
        environment["ROS_DOMAIN_ID"] = str(arguments.domain_id)

    stack = Stack(environment)
    interrupted = threading.Event()

    def request_stop(signum, frame) -> None:
        interrupted.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    status = 0
    try:
        # The recorder first, so that it sees every topic from the start.
        for label in ("record", "sim", "trajectory", "policy"):
            if label in commands:
                stack.start(label, commands[label])
        stack.forward_output()
        deadline = None if arguments.duration is None else time.monotonic() + arguments.duration
        while not interrupted.is_set():
            dead = stack.died()
            if dead is not None:
                label, code = dead
                stack.say("ctr_launch", f"{label} exited with status {code}: stopping the stack")
                status = 1
                break
            if deadline is not None and time.monotonic() >= deadline:
                break
            interrupted.wait(0.1)
    finally:
        stack.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


if __name__ == "__main__":
    sys.exit(main())
