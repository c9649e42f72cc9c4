"""The recorder killed during a run of the default stack (``ctr_launch record:=true``: sim,
trajectory, the shipped default policy, ctr_record), in real time: ctr_launch says so and how
to recover the bag, the loop goes on, and the bag, once reindexed, holds what the recorder
had flushed."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

from reliability_util import RELIABLE
from rosbags.rosbag2 import Reader
from ctr_ros_util.harness import NodeProcess, TopicProbe, child_pids, executable, ros_env

from ctr_interfaces.msg import ControllerStatus

FLUSH_S = 1.0  # ctr_record's default flush interval


def test_recorder_killed_while_the_stack_runs(tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    with NodeProcess([executable("ctr_launch"), "record:=true", "--bag", str(bag)],
                     name="ctr_launch") as stack, TopicProbe() as probe:
        stack.wait_for(r"\[ctr_launch\] stack up in", timeout=90)
        stack.wait_for(r"\[record\] recording /ctr/status \[", timeout=30)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        steps = probe.wait_for_messages("/ctr/status", timeout=30,
                                        condition=lambda m: m.steps > 0)[0].steps
        # Several flushes of the recorder with the loop running (4 s of statuses at 100 Hz),
        # then kill it.
        since = len(probe.messages["/ctr/status"])
        probe.wait_for_messages("/ctr/status", since + int(100 * 4 * FLUSH_S), timeout=30)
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

    result = subprocess.run([executable("ctr_record"), "--reindex", str(bag)], env=ros_env(),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    with Reader(bag) as reader:
        status = [connection for connection in reader.connections
                  if connection.topic == "/ctr/status"]
        assert status and sum(1 for _ in reader.messages(connections=status)) >= 100
