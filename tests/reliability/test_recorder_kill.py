"""The recorder killed during a run of the default stack (``ctr_launch record:=true``: sim,
trajectory, the shipped default policy, ctr_record), in real time: ctr_launch says so and how
to recover the bag, the loop goes on, and the bag, once reindexed, holds what the recorder
had flushed before the kill."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

from reliability_util import RELIABLE
from rosbags.rosbag2 import Reader
from ctr_ros_util.harness import NodeProcess, TopicProbe, child_pids, executable, ros_env

from ctr_interfaces.msg import ControllerStatus

# /ctr/status messages the bag on disk must hold before the recorder is killed (about a
# second of the loop at 100 Hz, over several of ctr_record's 1 s flushes).
FLUSHED_BEFORE_KILL = 100


def reindex(bag: Path) -> None:
    result = subprocess.run([executable("ctr_record"), "--reindex", str(bag)], env=ros_env(),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def status_count(bag: Path) -> int:
    """/ctr/status messages in a reindexed bag."""
    with Reader(bag) as reader:
        status = [connection for connection in reader.connections
                  if connection.topic == "/ctr/status"]
        return sum(1 for _ in reader.messages(connections=status))


def flushed_statuses(bag: Path, scratch: Path) -> int:
    """/ctr/status messages the recorder has flushed so far: those of a copy of the bag as it
    is on disk now, reindexed (as after a kill). Counted, not timed, so a recorder that a
    loaded machine slows down is waited for."""
    copy = scratch / f"{bag.name}-{time.monotonic_ns()}"
    shutil.copytree(bag, copy)
    reindex(copy)
    return status_count(copy)


def test_recorder_killed_while_the_stack_runs(tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    with NodeProcess([executable("ctr_launch"), "record:=true", "--bag", str(bag)],
                     name="ctr_launch") as stack, TopicProbe() as probe:
        stack.wait_for(r"\[ctr_launch\] stack up in", timeout=90)
        stack.wait_for(r"\[record\] recording /ctr/status \[", timeout=30)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        steps = probe.wait_for_messages("/ctr/status", timeout=30,
                                        condition=lambda m: m.steps > 0)[0].steps
        # Several flushes of the recorder with the loop running, then kill it.
        deadline = time.monotonic() + 120
        while (flushed := flushed_statuses(bag, tmp_path)) < FLUSHED_BEFORE_KILL:
            assert time.monotonic() < deadline, f"{flushed} statuses flushed; {stack.output}"
        os.kill(child_pids(stack.process.pid, ("ctr_record",))["ctr_record"], signal.SIGKILL)
        stack.wait_for(r"\[ctr_launch\] record exited with status -9: the stack goes on "
                       r"without it; .*ctr_record --reindex BAG", timeout=10)

        # The loop goes on: a further 2 s of statuses from a controller still stepping.
        since = len(probe.messages["/ctr/status"])
        later = probe.wait_for_messages("/ctr/status", since + 200, timeout=30)[since:]
        assert later[-1].state == ControllerStatus.STATE_CONTROLLING, later[-1]
        assert any(m.steps != steps for m in later)
        assert stack.process.poll() is None, stack.output
        assert "stopping the stack" not in stack.output
        # Stopped by the user: status 1, as the recording asked for is incomplete.
        assert stack.stop() == 1, stack.output
    assert "Traceback" not in stack.output

    # Nothing flushed before the kill is lost.
    reindex(bag)
    assert status_count(bag) >= flushed
