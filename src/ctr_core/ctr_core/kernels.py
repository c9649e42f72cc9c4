"""The model's numba kernels: compile them ahead (``python -m ctr_core.kernels``), and say so
when a start-up has to compile them.

numba caches compiled kernels on disk beside their source (``__pycache__``), so each install
tree has its own cache: ``make setup`` fills the venv's, and ctr_core's ``setup.py install``
(what ``colcon build`` runs) fills the installed copy's. Without a cache the first solve
compiles for about a minute; with one it loads in a second or two.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

from ctr_core.robot import Robot, load_robot

# How long loading cached kernels may take (about 1 s here, longer on a loaded machine) before
# the wait is announced as a compile (about a minute).
CACHED_LOAD_S = 3.0
COLD_COMPILE_NOTE = ("compiling the model's numba kernels (no cache for this install yet): "
                     "about a minute; `python -m ctr_core.kernels` compiles them ahead")


def compile_all(robot: Robot | None = None) -> None:
    """Compile (or load) every kernel the nodes, the env and the demos use."""
    robot = robot or load_robot()
    robot.warm_up()
    robot.equilibria(robot.home_joints)
    robot.forward_batch(robot.home_joints[None, :])


def warm_up_announced(robot: Robot, announce: Callable[[str], None]) -> None:
    """:meth:`Robot.warm_up`, announcing a cold compile at once: if the kernels have not
    loaded within :data:`CACHED_LOAD_S`, ``announce`` gets one line with the expected wait.

    :param robot: the robot whose kernels to load
    :param announce: where the line goes (a node's logger)
    """
    timer = threading.Timer(CACHED_LOAD_S, announce, args=(COLD_COMPILE_NOTE,))
    timer.daemon = True
    timer.start()
    try:
        robot.warm_up()
    finally:
        timer.cancel()


def main() -> None:
    started = time.perf_counter()
    compile_all()
    source = Path(__file__).resolve().parent
    print(f"ctr_core: model kernels compiled or loaded in {time.perf_counter() - started:.1f} s"
          f" (cache beside {source})")


if __name__ == "__main__":
    main()
