"""Security (issue item 8): no code path that reads a user file can run code from it (no
pickle, eval/exec, unsafe YAML, pickling torch/numpy loads), robot YAML with Python tags and
policies next to pickle payloads are harmless, formula-like waypoint cells are refused, and
``ctr_launch`` keeps DDS on this machine with the domain id it is given."""

from __future__ import annotations

import ast
import json
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from reliability_util import write_random_policy
from ctr_ros_util.harness import ros_env

import ctr_core
from ctr_core import trajectories
from ctr_core.observation import make_observation
from ctr_core.runtime import PolicyRuntime

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("src", "training")

# Calls that deserialise code or objects: module-qualified names (aliases resolved).
FORBIDDEN = {
    "pickle.load", "pickle.loads", "pickle.Unpickler", "_pickle.load", "_pickle.loads",
    "cPickle.load", "cPickle.loads", "cloudpickle.load", "cloudpickle.loads", "dill.load",
    "dill.loads", "joblib.load", "marshal.load", "marshal.loads", "shelve.open",
    "pandas.read_pickle", "jsonpickle.decode", "yaml.unsafe_load", "yaml.full_load",
    "yaml.unsafe_load_all", "yaml.full_load_all", "eval", "exec", "builtins.eval",
    "builtins.exec", "__import__",
}
SAFE_YAML_LOADERS = {"SafeLoader", "CSafeLoader", "BaseLoader", "CBaseLoader"}


def _qualified(node: ast.expr, aliases: dict[str, str]) -> str | None:
    """``a.b.c`` of a Name/Attribute chain, its first part resolved through the imports."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    parts.append(aliases.get(node.id, node.id))
    return ".".join(reversed(parts))


def _keyword(call: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def unsafe_calls(source: str, filename: str = "<source>") -> list[str]:
    """Every call in ``source`` that could run code from the data it loads, as
    ``file:line: call``."""
    tree = ast.parse(source, filename)
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                aliases[(alias.asname or alias.name).split(".")[0]] = \
                    alias.name if alias.asname else alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:
                aliases[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = _qualified(node.func, aliases)
        if name is None:
            continue
        bad = name in FORBIDDEN
        if name in ("yaml.load", "yaml.load_all"):
            loader = _keyword(node, "Loader") or (node.args[1] if len(node.args) > 1 else None)
            loader_name = _qualified(loader, aliases) if loader is not None else None
            bad = loader_name is None or loader_name.rsplit(".", 1)[-1] not in SAFE_YAML_LOADERS
        elif name == "torch.load":
            weights_only = _keyword(node, "weights_only")
            bad = not (isinstance(weights_only, ast.Constant) and weights_only.value is True)
        elif name in ("numpy.load", "np.load"):
            allow = _keyword(node, "allow_pickle")
            bad = allow is not None and not (isinstance(allow, ast.Constant)
                                             and allow.value is False)
        if bad:
            found.append(f"{filename}:{node.lineno}: {ast.unparse(node.func)}(...)")
    return found


def test_the_scanner_finds_each_unsafe_call() -> None:
    """The check below is only as good as this: each pattern, also behind an alias, is found;
    the safe forms are not."""
    unsafe = {
        "import pickle\npickle.load(f)": 1,
        "import pickle as p\np.loads(b)": 1,
        "from pickle import loads\nloads(b)": 1,
        "import cloudpickle\ncloudpickle.loads(b)": 1,
        "eval('1')\nexec('x = 1')": 2,
        "import yaml\nyaml.load(text)": 1,
        "import yaml\nyaml.load(text, Loader=yaml.Loader)": 1,
        "import yaml\nyaml.load(text, yaml.FullLoader)": 1,
        "import yaml\nyaml.unsafe_load(text)": 1,
        "from yaml import full_load\nfull_load(text)": 1,
        "import torch\ntorch.load(path)": 1,
        "import torch as th\nth.load(path, weights_only=False)": 1,
        "import numpy as np\nnp.load(path, allow_pickle=True)": 1,
        "from numpy import load\nload(path, allow_pickle=flag)": 1,
        "import pandas as pd\npd.read_pickle(path)": 1,
    }
    for source, count in unsafe.items():
        assert len(unsafe_calls(source)) == count, source
    safe = ("import yaml\nyaml.safe_load(text)\nyaml.load(text, Loader=yaml.SafeLoader)\n"
            "import torch\ntorch.load(path, weights_only=True)\n"
            "import numpy as np\nnp.load(path)\nnp.load(path, allow_pickle=False)\n"
            "import json\njson.loads(text)\nmodel.eval()\nresult.load(path)\n")
    assert unsafe_calls(safe) == []


def test_no_module_deserialises_code() -> None:
    files = sorted(path for folder in SCANNED for path in (ROOT / folder).rglob("*.py")
                   if "__pycache__" not in path.parts and ".egg-info" not in str(path))
    assert len(files) > 20, files
    found = [hit for path in files
             for hit in unsafe_calls(path.read_text(), str(path.relative_to(ROOT)))]
    assert found == []


@pytest.mark.parametrize("document", [
    "!!python/object/apply:os.system ['touch {marker}']",
    "name: x\ntubes:\n  - !!python/object/apply:os.system ['touch {marker}']\n",
    "name: !!python/object/new:subprocess.check_output [['touch', '{marker}']]\ntubes: []\n",
    "name: !!python/name:os.system\ntubes: []\n",
])
def test_robot_yaml_with_python_tags_is_refused(document: str, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    robot_file = tmp_path / "robot.yaml"
    robot_file.write_text(document.format(marker=marker))
    with pytest.raises(ctr_core.RobotDescriptionError, match="not valid YAML"):
        ctr_core.load_robot(robot_file)
    assert not marker.exists()


class _Payload:
    """Pickles to a call of ``os.system`` (never unpickled here)."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


def test_policy_loads_through_safetensors_and_json_only(tmp_path: Path,
                                                        monkeypatch) -> None:
    marker = tmp_path / "pwned"
    folder = write_random_policy(tmp_path / "policy")
    payload = pickle.dumps(_Payload(f"touch {marker}"))
    for name in ("actor.pkl", "model.zip", "policy.pth", "actor.pt", "actor.npy"):
        (folder / name).write_bytes(payload)
    metadata = json.loads((folder / "policy.json").read_text())
    metadata["__reduce__"] = ["os.system", [f"touch {marker}"]]
    metadata["py/object"] = "os.system"
    metadata["name"] = {"py/reduce": [{"py/function": "os.system"}, [f"touch {marker}"]]}
    (folder / "policy.json").write_text(json.dumps(metadata))

    def refuse(*args, **kwargs):
        raise AssertionError("the policy loader unpickled something")

    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, refuse)
    runtime = PolicyRuntime.load(folder, robot_digest=ctr_core.load_robot().description.digest())
    assert runtime.metadata["__reduce__"] == ["os.system", [f"touch {marker}"]]  # plain data
    assert isinstance(runtime.metadata["name"], dict)
    observation = make_observation(np.zeros(6), np.array([0.0, -0.12, 0.37]),
                                   np.array([0.0, -0.1, 0.35]), 1e-3, runtime.representation)
    assert np.all(np.isfinite(runtime.joint_delta(observation)))
    assert not marker.exists()

    # A pickle in place of the metadata or the weights is refused, not run.
    (folder / "policy.json").write_bytes(payload)
    with pytest.raises(ctr_core.runtime.PolicyLoadError, match="not JSON"):
        PolicyRuntime.load(folder)
    write_random_policy(folder)
    (folder / "actor.safetensors").write_bytes(payload)
    with pytest.raises(ctr_core.runtime.PolicyLoadError, match="corrupt"):
        PolicyRuntime.load(folder)
    assert not marker.exists()


@pytest.mark.parametrize("rows", [
    "=cmd|' /C calc'!A0,0.1,0.2\n0.1,0.0,0.25\n",           # as the header row
    "x,y,z\n0.1,0.0,0.25\n@SUM(1+1)*cmd|' /C calc'!A0,0.1,0.2\n",
    "0.1,0.0,0.25\n+cmd|' /C calc'!A0,0.1,0.2\n",
    "0.1,0.0,0.25\n0.1,-HYPERLINK(\"http://x\"),0.2\n",
])
def test_formula_like_waypoint_cells_are_refused(rows: str, tmp_path: Path) -> None:
    path = tmp_path / "waypoints.csv"
    path.write_text(rows)
    with pytest.raises(ValueError, match="looks like a spreadsheet formula"):
        trajectories.load_waypoints(path)


def test_plain_waypoints_with_a_header_and_negative_numbers_load(tmp_path: Path) -> None:
    path = tmp_path / "waypoints.csv"
    path.write_text("x,y,z\n0.1,-0.02,0.25\n-0.01,+0.02,0.3\n")
    np.testing.assert_allclose(trajectories.load_waypoints(path),
                               [[0.1, -0.02, 0.25], [-0.01, 0.02, 0.3]])


def test_binary_user_files_are_refused_cleanly(tmp_path: Path) -> None:
    """A binary file (a pickle, say) where text is expected is an error that names the file,
    not a UnicodeDecodeError from deep inside (which the nodes would not turn into one line)."""
    binary = tmp_path / "payload.bin"
    binary.write_bytes(pickle.dumps(_Payload("true")) + bytes(range(128, 256)))
    with pytest.raises(ctr_core.RobotDescriptionError, match="cannot read robot file"):
        ctr_core.load_robot(binary)
    with pytest.raises(ValueError, match="cannot read waypoints") as caught:
        trajectories.load_waypoints(binary)
    assert not isinstance(caught.value, UnicodeDecodeError)


# ctr_launch's environment for its nodes ---------------------------------------------------

def _children(pid: int) -> list[int]:
    children = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        children += [int(child) for child in (task / "children").read_text().split()]
    return children


def _environ(pid: int) -> dict[str, str]:
    raw = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    return dict(item.decode().split("=", 1) for item in raw if b"=" in item)


class _Launcher:
    """``ctr_launch`` with the sim node only, in an environment given as is (``NodeProcess``
    always sets the discovery range), its output collected by a thread."""

    def __init__(self, environment: dict[str, str], arguments: list[str]) -> None:
        self.lines: list[str] = []
        self.process = subprocess.Popen(
            [str(Path(sys.executable).parent / "ctr_launch"), "--without", "trajectory",
             "--without", "policy", *arguments], env=environment, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)

    def sim_environment(self, timeout: float = 60.0) -> dict[str, str]:
        """The environment of the sim node, once it has started."""
        deadline = time.monotonic() + timeout
        while not any("[sim]" in line and "simulating" in line for line in list(self.lines)):
            if time.monotonic() > deadline or self.process.poll() is not None:
                raise AssertionError(f"the sim did not start:\n{''.join(self.lines)}")
            time.sleep(0.05)  # polling the collected output
        children = _children(self.process.pid)
        assert len(children) == 1, children
        assert b"ctr_sim_node" in Path(f"/proc/{children[0]}/cmdline").read_bytes()
        return _environ(children[0])

    def stop(self) -> int:
        """SIGTERM (the launcher stops its node with SIGINT and exits); its exit code."""
        self.process.terminate()
        try:
            return self.process.wait(30)
        finally:
            if self.process.poll() is None:  # did not stop: kill its node, then it
                for child in _children(self.process.pid):
                    os.kill(child, signal.SIGKILL)
                self.process.kill()
                self.process.wait()
            self._reader.join(5)


def test_launcher_keeps_dds_local_with_the_domain_id_given() -> None:
    domain = ros_env()["ROS_DOMAIN_ID"]
    base = ros_env()
    unset = {k: v for k, v in base.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    unset["ROS_DOMAIN_ID"] = str((int(domain) % 100) + 101)  # overridden by --domain-id
    kept = dict(base, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF")  # no discovery at all: harmless
    launchers = [_Launcher(unset, ["--domain-id", domain]), _Launcher(kept, [])]
    try:
        environments = [launcher.sim_environment() for launcher in launchers]
    finally:
        codes = [launcher.stop() for launcher in launchers]
    # No discovery range in the environment: LOCALHOST; --domain-id reaches the node.
    assert environments[0]["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert environments[0]["ROS_DOMAIN_ID"] == domain
    # A range the environment sets is kept, and so is its domain without --domain-id.
    assert environments[1]["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "OFF"
    assert environments[1]["ROS_DOMAIN_ID"] == domain
    assert codes == [0, 0]
