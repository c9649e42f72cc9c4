"""``ctr_launch``: start the stack on a machine without ``ros2 launch`` (this project's PyPI
ROS 2), with the shipped parameters plus overrides.

    ctr_launch [ARGUMENT:=VALUE ...] [NODE.PARAM:=VALUE ...] [--bag DIR] [--without NODE]
               [--duration S] [--domain-id N]

It takes the launch file's arguments by the same names (``ctr_stack.launch.py``):
``controller:=policy|jacobian``, ``policy:=NAME_OR_DIR`` (a shipped policy, or an exported
policy directory), ``record:=true`` (also record /ctr/* to a bag, ``--bag DIR``),
``rviz:=true`` (start rviz2 with the shipped config), ``params_file:=FILE``,
``use_sim_time:=true`` and ``lockstep:=true`` (the sim advances only once the controller has
answered; every node on sim time). ``NODE.PARAM:=VALUE`` sets one parameter of one node (``sim``,
``trajectory``, ``policy``), after the arguments.

Sim, policy and trajectory nodes (and the recorder and rviz2, when asked) run as separate
processes; their output is forwarded line by line behind ``[sim]``, ``[policy]``,
``[trajectory]``, ``[record]``, ``[rviz]``. The stack is up once every node has said it is
ready; ``--duration`` counts from then (with ``lockstep:=true``, in sim seconds: the sim holds
at that sim time and the stack stops then), and a recording made before the sim is up is warned
about. Ctrl-C (or SIGTERM, or the end of ``--duration``) stops them in order: controller
first, recorder last, so the bag holds everything. If a node exits on its own, the launcher
stops the others and exits with status 1. DDS stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the environment says otherwise.

On a ROS 2 install, ``ros2 launch ctr_bringup ctr_stack.launch.py`` does the same with the
same parameter file and arguments.
"""

from __future__ import annotations

import argparse
import os
import re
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
    """One process of the stack: its short label, ROS package, executable, and the log line
    (a regex) by which it says it is ready."""

    label: str
    package: str
    executable: str
    ready: str = ""


NODES = (
    NodeSpec("sim", "ctr_sim_node", "ctr_sim_node", r"simulating '"),
    NodeSpec("trajectory", "ctr_trajectory_node", "ctr_trajectory_node", r"path of \d+ goals"),
    NodeSpec("policy", "ctr_policy_node", "ctr_policy_node", r"waiting for a goal"),
)
RECORDER = NodeSpec("record", PACKAGE, "ctr_record")
RVIZ = NodeSpec("rviz", "rviz2", "rviz2")
# Stop the controller first (no commands to a stopping sim), the recorder last.
STOP_ORDER = ("rviz", "policy", "trajectory", "sim", "record")
# Nodes the loop does not need: when one exits the rest of the stack goes on.
OPTIONAL_NODES = ("record", "rviz")
RECORDER_GONE_HINT = ("; its bag lacks what came after its last flush and its metadata: "
                      "ctr_record --reindex BAG makes it readable")
RVIZ_FILE = "ctr.rviz"
# How long the stack may take to come up before the launcher says what it waits for.
SLOW_START_S = 5.0
# After a lockstep run holds: time for the messages in flight to reach the recorder (wall s).
DRAIN_S = 1.0


@dataclass(frozen=True)
class LaunchArgument:
    """One argument of ``ctr_stack.launch.py``, which ``ctr_launch`` takes by the same name."""

    name: str
    default: str
    description: str
    choices: tuple[str, ...] = ()


BOOLEAN = ("true", "false")
LAUNCH_ARGUMENTS = (
    LaunchArgument("controller", "policy", "the tip controller: a trained policy or the "
                   "model-based jacobian baseline", ("policy", "jacobian")),
    LaunchArgument("policy", "ego_decay_robust", "controller:=policy: a shipped policy's name "
                   "(ego_decay_robust, ego_decay) or an exported policy directory"),
    LaunchArgument("record", "false", "also record /ctr/* to a bag", BOOLEAN),
    LaunchArgument("rviz", "false", "start rviz2 with the shipped config", BOOLEAN),
    LaunchArgument("params_file", "", "parameter YAML for all nodes; empty: the shipped "
                   "config/ctr_stack.yaml"),
    LaunchArgument("use_sim_time", "false", "every node runs on /clock", BOOLEAN),
    LaunchArgument("lockstep", "false", "the sim advances only once the controller has "
                   "answered (sim time: deterministic, as fast as the CPUs allow; implies "
                   "use_sim_time; --duration in sim seconds)", BOOLEAN),
)
# The arguments that are node parameters of the same name, and the nodes they go to (rviz2
# takes use_sim_time too); the launch file and ctr_launch both pass them from this table.
ARGUMENT_PARAMETERS = {
    "controller": ("policy",),
    "policy": ("policy",),
    "use_sim_time": ("sim", "trajectory", "policy"),
    "lockstep": ("sim", "policy"),
}
# A boolean parameter that is also true when another argument is: lockstep runs on sim time.
IMPLIED_BY = {"use_sim_time": "lockstep"}
# What the recorder must record before a lockstep run's goals start, by the node publishing it.
RECORDED_BEFORE_GOALS = {
    "sim": ("/ctr/joint_states", "/ctr/tip_pose", "/ctr/tip_pose_true", "/ctr/backbone",
            "/ctr/markers"),
    "policy": ("/ctr/joint_delta", "/ctr/status"),
}
# The sim's line when a lockstep run reaches its sim duration (lockstep_stop_s).
LOCKSTEP_HELD = r"lockstep: holding at"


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


def shared_file(folder: str, name: str) -> Path:
    """A file this package installs under ``share/ctr_bringup/<folder>``: from the ament index
    on a colcon install, else from this package's own tree (the venv's editable install)."""
    shared = _ament_path("share_directory", PACKAGE)
    if shared is not None and (shared / folder / name).is_file():
        return shared / folder / name
    return Path(__file__).resolve().parents[1] / folder / name


def default_params_file() -> Path:
    """The shipped parameter file."""
    return shared_file("config", PARAMS_FILE)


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
                          "found (run `make setup`, or source a ROS 2 or colcon install)")
    return found


def parse_arguments(items: list[str]) -> tuple[dict[str, str], dict[str, list[str]]]:
    """``ARGUMENT:=VALUE`` and ``NODE.PARAM:=VALUE`` items: the launch arguments (every one,
    defaults filled in) and the ``--ros-args -p PARAM:=VALUE`` arguments per node label.

    :raises LaunchError: an item of another form, an unknown argument or node label, or a
        value outside an argument's choices
    """
    labels = sorted(spec.label for spec in NODES)
    declared = {argument.name: argument for argument in LAUNCH_ARGUMENTS}
    arguments = {argument.name: argument.default for argument in LAUNCH_ARGUMENTS}
    overrides: dict[str, list[str]] = {label: [] for label in labels}
    for item in items:
        target, separator, value = item.partition(":=")
        label, dot, name = target.partition(".")
        if separator and not dot and target in declared:
            choices = declared[target].choices
            if choices and value.lower() not in choices:
                raise LaunchError(f"{item}: {target} must be one of {', '.join(choices)}")
            arguments[target] = value.lower() if choices else value
            continue
        if not separator or not dot or not name:
            raise LaunchError(f"'{item}' is neither ARGUMENT:=VALUE (ARGUMENT one of "
                              f"{', '.join(declared)}) nor NODE.PARAM:=VALUE (NODE one of "
                              f"{', '.join(labels)})")
        if label not in labels:
            raise LaunchError(f"override '{item}': unknown node '{label}' "
                              f"(one of {', '.join(labels)})")
        overrides[label] += ["-p", f"{name}:={value}"]
    return arguments, overrides


def node_parameters(arguments: dict[str, str]) -> dict[str, list[str]]:
    """What the launch arguments set in each node (:data:`ARGUMENT_PARAMETERS`), as
    ``--ros-args`` items by node label."""
    parameters: dict[str, list[str]] = {spec.label: [] for spec in NODES}
    for name, labels in ARGUMENT_PARAMETERS.items():
        for label in labels:
            parameters[label] += ["-p", f"{name}:={parameter_value(arguments, name)}"]
    return parameters


def parameter_value(arguments: dict[str, str], name: str) -> str:
    """The value an argument gives its node parameter (true also when implied)."""
    implied = name in IMPLIED_BY and arguments[IMPLIED_BY[name]] == "true"
    return "true" if implied else arguments[name]


def _terminate_with_parent() -> None:
    """In the child before exec: SIGTERM it if the launcher dies, even by SIGKILL, so that no
    node outlives its launcher. Elsewhere Ctrl-C and SIGTERM still stop the children in
    order."""
    die_with_parent(signal.SIGTERM)


class Stack:
    """The running processes, their forwarded output, which of them said they are ready, and
    an orderly stop."""

    def __init__(self, environment: dict[str, str], transcript: list[str] | None = None
                 ) -> None:
        self.environment = environment
        self.transcript = transcript  # every line said, if given
        self.processes: dict[str, subprocess.Popen] = {}
        self.watches: dict[str, list[tuple[re.Pattern, threading.Event]]] = {}
        self.ready: dict[str, threading.Event] = {}
        self._print_lock = threading.Lock()
        self._readers: list[threading.Thread] = []
        self.stopping = False
        self.gone: dict[str, int] = {}  # optional nodes that exited: their exit codes

    def say(self, label: str, line: str) -> None:
        with self._print_lock:
            print(f"[{label}] {line}", flush=True)
            if self.transcript is not None:
                self.transcript.append(f"[{label}] {line}")

    def start(self, label: str, command: list[str], ready: str = "") -> None:
        """Start a process; ``ready``: the regex of the line by which it says it is ready."""
        process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=self.environment, start_new_session=True, bufsize=1,
            preexec_fn=_terminate_with_parent)
        self.processes[label] = process
        if ready:
            self.ready[label] = self.watch(label, ready)

    def watch(self, label: str, pattern: str) -> threading.Event:
        """An event set once the process ``label`` prints a line matching ``pattern``
        (register before :meth:`forward_output`)."""
        event = threading.Event()
        self.watches.setdefault(label, []).append((re.compile(pattern), event))
        return event

    def forward_output(self, labels: list[str] | None = None) -> None:
        """Start forwarding the output of the processes ``labels`` (default: all started)."""
        for label in self.processes if labels is None else labels:
            reader = threading.Thread(target=self._forward, args=(label, self.processes[label]),
                                      daemon=True)
            reader.start()
            self._readers.append(reader)

    def _forward(self, label: str, process: subprocess.Popen) -> None:
        watches = self.watches.get(label, [])
        for line in process.stdout:
            self.say(label, line.rstrip("\n"))
            for pattern, event in watches:
                if pattern.search(line):
                    event.set()

    def waiting_for(self) -> list[str]:
        """The labels of the nodes that have not yet said they are ready."""
        return [label for label, event in self.ready.items() if not event.is_set()]

    def died(self) -> tuple[str, int] | None:
        """A node that exited on its own, and was not yet noted :attr:`gone`: (label, exit
        code)."""
        for label, process in self.processes.items():
            code = process.poll()
            if code is not None and label not in self.gone:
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
    arguments = "; ".join(
        f"{argument.name} ({'|'.join(argument.choices) or 'default ' + repr(argument.default)}):"
        f" {argument.description}" for argument in LAUNCH_ARGUMENTS)
    parser = argparse.ArgumentParser(
        prog="ctr_launch", description="Start the CTR stack (sim, trajectory, policy, and "
        "optionally the recorder and rviz2) as separate processes.")
    parser.add_argument("--bag", type=Path, default=None,
                        help="bag directory for record:=true (default: rosbag2_<time>)")
    parser.add_argument("--without", action="append", default=[],
                        choices=[spec.label for spec in NODES], help="do not start this node")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop this many seconds after the stack is up (lockstep:=true: "
                             "sim seconds; default: run until Ctrl-C)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID for the nodes (default: the environment's)")
    parser.add_argument("arguments", nargs="*", metavar="ARGUMENT:=VALUE|NODE.PARAM:=VALUE",
                        help=f"launch arguments ({arguments}), then parameter overrides, e.g. "
                             "policy.goal_tolerance:=0.002")
    return parser


def commands_for(arguments: dict[str, str], overrides: dict[str, list[str]],
                 without: list[str], bag: Path | None) -> dict[str, tuple[list[str], str]]:
    """The command line and ready pattern of every process to start, by label.

    :raises LaunchError: a missing parameter file, executable or rviz config
    """
    params_file = Path(arguments["params_file"]) if arguments["params_file"] \
        else default_params_file()
    if not params_file.is_file():
        raise LaunchError(f"parameter file '{params_file}' not found")
    parameters = node_parameters(arguments)
    commands = {spec.label: ([find_executable(spec), "--ros-args", "--params-file",
                              str(params_file), *parameters[spec.label],
                              *overrides[spec.label]], spec.ready)
                for spec in NODES if spec.label not in without}
    if arguments["record"] == "true":
        commands["record"] = ([find_executable(RECORDER)]
                              + (["-o", str(bag)] if bag else []), "")
    if arguments["rviz"] == "true":
        config = shared_file("rviz", RVIZ_FILE)
        if not config.is_file():
            raise LaunchError(f"rviz config '{config}' not found")
        commands["rviz"] = ([find_executable(RVIZ), "-d", str(config), "--ros-args", "-p",
                             f"use_sim_time:={parameter_value(arguments, 'use_sim_time')}"],
                            "")
    return commands


def main(argv: list[str] | None = None, transcript: list[str] | None = None) -> int:
    """``ctr_launch``; ``transcript``: a list to which every output line is also appended."""
    options = build_parser().parse_intermixed_args(argv)
    try:
        arguments, overrides = parse_arguments(options.arguments)
        if options.duration is not None and not options.duration > 0:
            raise LaunchError(f"--duration must be > 0, got {options.duration}")
        if options.domain_id is not None and not 0 <= options.domain_id <= 232:
            raise LaunchError(f"--domain-id must be in 0..232, got {options.domain_id}")
        lockstep_duration = arguments["lockstep"] == "true" and options.duration is not None
        if lockstep_duration:  # the sim holds at that sim time, and says so
            overrides["sim"][:0] = ["-p", f"lockstep_stop_s:={options.duration}"]
        commands = commands_for(arguments, overrides, options.without, options.bag)
    except LaunchError as error:
        print(f"ctr_launch: error: {error}", file=sys.stderr)
        return 2

    environment = dict(os.environ)
    environment.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    environment["PYTHONUNBUFFERED"] = "1"
    # A child venv python must bootstrap its own library path (the ROS wheels'
    # bootstrapper skips that when it sees this guard inherited).
    environment.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    if options.domain_id is not None:
        environment["ROS_DOMAIN_ID"] = str(options.domain_id)

    stack = Stack(environment, transcript)
    interrupted = threading.Event()

    def request_stop(signum, frame) -> None:
        interrupted.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    status = 0
    try:
        # The recorder first, so that it sees every topic from the start.
        # A lockstep sim holds its first tick until the controller has a goal: start the goal
        # stream only once the recorder records the rest, so the bag has every tick.
        deferred = None
        if arguments["lockstep"] == "true" and "record" in commands and "trajectory" in commands:
            deferred = ("trajectory", commands.pop("trajectory"))
        for label in ("record", "sim", "trajectory", "policy", "rviz"):
            if label in commands:
                stack.start(label, *commands[label])
        held = stack.watch("sim", LOCKSTEP_HELD) if lockstep_duration else None
        recorded = [stack.watch("record", rf"recording {re.escape(topic)} \[")
                    for label in RECORDED_BEFORE_GOALS if label in commands
                    for topic in RECORDED_BEFORE_GOALS[label]] if deferred else []
        stack.forward_output()
        status = supervise(stack, interrupted, options.duration, "record" in commands, held,
                           deferred, recorded)
    finally:
        stack.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


def supervise(stack: Stack, interrupted: threading.Event, duration: float | None,
              recording: bool, held: threading.Event | None = None,
              deferred: tuple[str, tuple[list[str], str]] | None = None,
              before_deferred: list[threading.Event] = ()) -> int:
    """Run until Ctrl-C, a node's exit (status 1), or the end: ``duration`` wall seconds after
    the stack is up or, given ``held`` (a lockstep run), once the sim holds at its sim
    duration and what is in flight has had :data:`DRAIN_S` to arrive. An optional node's exit
    (:data:`OPTIONAL_NODES`) is said and the rest goes on; a recorder that failed makes the
    status 1 at the end. Say what the stack waits for when it is slow to come up, and warn
    when a recording ends before the sim was up (the bag then holds no sim topics).
    ``deferred``: a (label, (command, ready pattern)) started once every event of
    ``before_deferred`` (the recorder's) is set."""
    started = time.monotonic()
    up_at: float | None = None
    slow_said = False
    while not interrupted.is_set():
        dead = stack.died()
        if dead is not None:
            label, code = dead
            if label not in OPTIONAL_NODES:
                stack.say("ctr_launch", f"{label} exited with status {code}: stopping the stack")
                return 1
            stack.gone[label] = code
            stack.say("ctr_launch", f"{label} exited with status {code}: the stack goes on "
                      "without it" + (RECORDER_GONE_HINT if label == "record" and code else ""))
            if label == "record":
                recording, before_deferred = False, ()  # nothing more to wait for
        now = time.monotonic()
        if deferred is not None and all(event.is_set() for event in before_deferred):
            label, (command, ready) = deferred
            stack.start(label, command, ready)
            stack.forward_output([label])
            deferred = None
        if up_at is None:
            waiting = stack.waiting_for() + ([deferred[0]] if deferred else [])
            if not waiting:
                up_at = now
                stack.say("ctr_launch", f"stack up in {now - started:.1f} s" + (
                    "" if duration is None else
                    f"; running for {duration:g} s{' of sim time' if held else ''}"))
            elif not slow_said and now - started > SLOW_START_S:
                slow_said = True
                stack.say("ctr_launch", f"waiting for {', '.join(waiting)} to start"
                          + ("; recording, but the bag holds their topics only once they "
                             "publish" if recording else ""))
        if held is not None:
            if held.is_set():
                interrupted.wait(DRAIN_S)
                break
        elif duration is not None and up_at is not None and now - up_at >= duration:
            break
        interrupted.wait(0.1)
    if recording and "sim" in stack.waiting_for():
        stack.say("ctr_launch", "warning: stopped before the sim was up: the bag holds no sim "
                  "topics")
    return 1 if stack.gone.get("record") else 0


if __name__ == "__main__":
    sys.exit(main())
