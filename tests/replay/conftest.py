"""The run the replay tests share: one robot through the slalom."""

from __future__ import annotations

import pytest

from toolbox.avoidance import make_filter
from toolbox.controllers import make_controller
from toolbox.simulate import RunResult, simulate
from toolbox.world import load_scenario


@pytest.fixture(scope="session")
def slalom_run() -> RunResult:
    """PID through the slalom under the qp safety filter (the README's run)."""
    return simulate(load_scenario("slalom"), make_controller("pid"), make_filter("qp"))
