"""Suite-wide set-up: compile the solver's numba kernels once, in this process, before any
test starts a node. On a fresh clone the on-disk cache is empty, and without this the first
node process would spend its start-up timeout compiling (tens of seconds on a loaded machine);
with it every node loads the cached kernels."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def compiled_solver() -> None:
    import ctr_core

    ctr_core.load_robot().warm_up()
