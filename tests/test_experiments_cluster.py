"""The cluster path of ``ctr-experiment``: a head started with ``ray start --head`` on
loopback, the smoke spec sent to it with ``--address``, and the head stopped by its PID (a file
of its own, so that a test worker runs it beside the local-instance tests)."""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import time
from pathlib import Path

from experiment_util import BIN, SMOKE, experiment

from ctr_training import runs
from ctr_training.experiment import LOOPBACK_ONLY, expected_stages
from ctr_training.spec import load_spec


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _listening_sockets(pids: set[int]) -> list[str]:
    """The local addresses ``pids`` listen on (TCP, from ``ss``)."""
    listing = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True).stdout
    return [line.split()[3] for line in listing.splitlines()
            if any(f"pid={pid}," in line for pid in pids)]


def _descendants(pid: int) -> set[int]:
    children = set()
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(line.split(":\t", 1) for line in status.read_text().splitlines()
                          if ":\t" in line)
        except (OSError, ValueError):
            continue
        if fields.get("PPid", "").strip() == str(pid):
            child = int(status.parent.name)
            children |= {child} | _descendants(child)
    return children


def test_the_smoke_spec_runs_on_a_cluster_through_its_address(tmp_path: Path) -> None:
    """A head started with ``ray start --head`` on loopback, the smoke spec sent to it with
    ``--address``, and the head stopped by its PID."""
    port = _free_port()
    # The head and the driver share a token (Ray's token authentication), as a cluster's
    # nodes do; and the head listens on loopback only.
    environment = dict(os.environ, **LOOPBACK_ONLY, RAY_AUTH_MODE="token",
                       RAY_AUTH_TOKEN=secrets.token_hex(32))
    head = subprocess.Popen(
        [str(BIN / "ray"), "start", "--head", "--block", "--node-ip-address", "127.0.0.1",
         "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
         "--disable-usage-stats"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=environment,
        cwd=tmp_path)
    try:
        for line in head.stdout:  # ready once it prints how to connect
            if "ray status" in line or head.poll() is not None:
                break
        assert head.poll() is None, "ray start --head exited"
        processes = _descendants(head.pid)
        addresses = _listening_sockets(processes | {head.pid})
        assert addresses and all("127.0.0.1" in address for address in addresses), addresses
        done = experiment("run", str(SMOKE), "--address", f"127.0.0.1:{port}",
                          "--seeds", "1", "--results", str(tmp_path / "results"),
                          "--out", str(tmp_path / "runs"), environment=environment)
        assert done.returncode == 0, done.stdout + done.stderr
        assert f"(127.0.0.1:{port})" in done.stdout
        rows = runs.read_rows(tmp_path / "results" / "runs.csv")
        assert {row["trial"] for row in rows} == {"ego_decay-seed0"}
        assert expected_stages(load_spec(SMOKE)) <= {(row["stage"], row["eval_seed"])
                                                     for row in rows}
    finally:
        head.send_signal(signal.SIGTERM)
        head.wait(60)
    deadline = time.monotonic() + 30
    while any(Path(f"/proc/{pid}").exists() for pid in processes) and \
            time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [pid for pid in processes if Path(f"/proc/{pid}").exists()]
