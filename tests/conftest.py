"""Suite-wide set-up.

- The run's ``ROS_DOMAIN_ID`` is reserved before any test starts a node: the one the
  environment names if no other participant on this machine uses it, else a free one. Another
  test run on the machine (a CI job beside this one) then never shares it.
- The solver's numba kernels are compiled once, in this process, before any test starts a
  node. On a fresh clone the on-disk cache is empty, and without this the first node process
  would spend its start-up timeout compiling (tens of seconds on a loaded machine); with it
  every node loads the cached kernels.
"""

from __future__ import annotations

import os

import pytest


def pytest_configure(config) -> None:
    from ctr_ros_util.harness import session_domain_id

    requested = os.environ.get("ROS_DOMAIN_ID")
    config.ros_domain_note = f"ROS_DOMAIN_ID {session_domain_id()} (reserved for this run" + (
        f"; {requested} was in use)" if requested and requested != session_domain_id() else ")")


def pytest_report_header(config) -> str:
    return config.ros_domain_note


@pytest.fixture(scope="session", autouse=True)
def compiled_solver() -> None:
    import ctr_core

    ctr_core.load_robot().warm_up()
