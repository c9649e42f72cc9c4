"""A test run's ROS domain is its own: the harness reserves it (a bound port in the domain's
range) before any node starts, and another run that asks for it, or starts at the same moment
asking for the same one, gets a different one."""

from __future__ import annotations

import subprocess
import sys

from ctr_ros_util.harness import (DOMAIN_IDS, domain_in_use, joining_env, ros_env,
                                  session_domain_id)

# A run that reserves its domain, prints it and holds it until its stdin closes.
HOLDER = ("import sys; from ctr_ros_util.harness import session_domain_id; "
          "print(session_domain_id(), flush=True); sys.stdin.read()")


def _holders(requested: str, count: int, **env: str) -> list[str]:
    """The domains that ``count`` runs started together, each asking for ``requested``, hold
    at once."""
    runs = [subprocess.Popen([sys.executable, "-c", HOLDER], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True,
                             env=ros_env(ROS_DOMAIN_ID=requested, **env))
            for _ in range(count)]
    try:
        return [run.stdout.readline().strip() for run in runs]
    finally:
        for run in runs:
            run.communicate(timeout=30)


def test_another_run_asking_for_this_runs_domain_gets_another() -> None:
    ours = session_domain_id()
    (theirs,) = _holders(ours, 1)
    assert theirs != ours and int(theirs) in DOMAIN_IDS
    assert ros_env()["ROS_DOMAIN_ID"] == ours


def test_a_child_process_started_to_join_this_run_gets_its_domain() -> None:
    # The soak's goal flood, a probe in a process of its own: in another domain it would
    # meet none of the stack's subscribers.
    ours = session_domain_id()
    assert _holders(ours, 2, **joining_env()) == [ours, ours]
    # Joining names the domain it joins: a child asking for another is a run of its own.
    free = next(str(domain) for domain in DOMAIN_IDS
                if domain != int(ours) and not domain_in_use(domain))
    (theirs,) = _holders(free, 1, **joining_env())
    assert theirs == free


def test_a_runs_own_reservation_does_not_mark_its_domain_in_use() -> None:
    # So that unused_domain_id gives a run its own domain while none of its nodes is up.
    check = ("from ctr_ros_util.harness import domain_in_use, session_domain_id; "
             "print(domain_in_use(int(session_domain_id())))")
    run = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True,
                         env=ros_env(), timeout=30)
    assert run.stdout.strip() == "False", run.stderr


def test_runs_started_together_on_a_free_domain_get_one_each() -> None:
    free = next(str(domain) for domain in DOMAIN_IDS
                if domain != int(session_domain_id()) and not domain_in_use(domain))
    domains = _holders(free, 3)
    assert free in domains  # a free domain that is asked for is the one given
    assert len(set(domains)) == 3
