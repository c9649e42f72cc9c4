"""Stand-ins for the ROS 2 launch API (``launch``, ``launch_ros``), which is not on PyPI: each
records what a launch file passes it, so that a test can load the file's launch description
on this machine and check what it would start, with which parameters and conditions."""

from __future__ import annotations

import importlib.util
import sys
import types
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator


class Recorded:
    """A launch entity as constructed: its positional and keyword arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.kwargs = kwargs

    def __eq__(self, other: object) -> bool:
        # By class name: each load makes its own stand-in classes.
        return isinstance(other, Recorded) and type(other).__name__ == type(self).__name__ \
            and (other.args, other.kwargs) == (self.args, self.kwargs)

    def __hash__(self) -> int:
        return hash((type(self).__name__, repr(self.args)))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(*{self.args!r}, **{self.kwargs!r})"


# The modules and names the stand-ins provide; a launch file that imports anything else fails
# to load, which the test reports.
API = {
    "launch": ["LaunchDescription"],
    "launch.actions": ["DeclareLaunchArgument", "ExecuteProcess", "GroupAction",
                       "IncludeLaunchDescription", "SetEnvironmentVariable"],
    "launch.conditions": ["IfCondition", "UnlessCondition"],
    "launch.substitutions": ["LaunchConfiguration", "PathJoinSubstitution", "PythonExpression"],
    "launch_ros.actions": ["Node", "SetParameter"],
    "launch_ros.parameter_descriptions": ["ParameterFile", "ParameterValue"],
    "launch_ros.substitutions": ["FindPackageShare"],
}


def stand_in_modules() -> dict[str, types.ModuleType]:
    modules = {}
    for module_name, names in API.items():
        module = types.ModuleType(module_name)
        for name in names:
            setattr(module, name, type(name, (Recorded,), {}))
        modules[module_name] = module
    for parent in ("launch", "launch_ros"):
        modules.setdefault(parent, types.ModuleType(parent))
        for module_name, module in modules.items():
            if module_name.startswith(parent + "."):
                setattr(modules[parent], module_name.split(".", 1)[1], module)
    return modules


@contextmanager
def stand_ins() -> Iterator[dict[str, types.ModuleType]]:
    """Within the block, ``import launch`` (and the rest of :data:`API`) gives the stand-ins."""
    modules = stand_in_modules()
    saved = {name: sys.modules.get(name) for name in modules}
    sys.modules.update(modules)
    try:
        yield modules
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def load_launch_description(path: Path) -> Recorded:
    """Run a launch file's ``generate_launch_description()`` against the stand-ins."""
    with stand_ins():
        spec = importlib.util.spec_from_file_location(f"launch_file_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module.generate_launch_description()


def stand_in(kind: str, *args: Any, **kwargs: Any) -> Recorded:
    """A stand-in entity to compare with a loaded one, e.g.
    ``stand_in("LaunchConfiguration", "policy")``."""
    return type(kind, (Recorded,), {})(*args, **kwargs)


def entities(description: Recorded, kind: str) -> list[Recorded]:
    """The description's entities of one stand-in class, e.g. ``"Node"``."""
    return [entity for entity in description.args[0] if type(entity).__name__ == kind]
