"""Estimates of a run's memory and time, before it runs: arithmetic, bounds, refusals."""

from __future__ import annotations

import math
import time
import tracemalloc

import pytest

from toolbox.avoidance import FILTERS, PassThrough, make_filter
from toolbox.budget import (
    ROBOT_BYTES,
    ROBOT_TICK_SECONDS,
    TICK_SECONDS,
    Budget,
    BudgetError,
    check_budget,
    estimate_batch,
    estimate_simulate,
    memory_limit,
    total,
)
from toolbox.controllers import CONTROLLERS, make_controller
from toolbox.params import SimParams
from toolbox.simulate import simulate
from toolbox.world import Scenario

NO_SCANS = SimParams(record_scans=False)


def test_the_estimate_is_the_documented_arithmetic():
    b = estimate_batch(100, 40.0, "pid", "none", sim=NO_SCANS)
    ticks = 2000
    # The loop's row: state, target, three commands and the look-ahead index (14 numbers of
    # 8 bytes), and the PID's 5 memory floats.
    row = 8 * 14 + 8 * 5
    fixed = ROBOT_BYTES["controller"]["pid"] + ROBOT_BYTES["filter"]["none"]
    assert b.bytes == (ticks + 1) * 100 * row + 8 * ticks + 100 * fixed
    assert b.robot_ticks == ticks * 100
    cost = ROBOT_TICK_SECONDS["controller"]["pid"]
    assert b.seconds == pytest.approx(ticks * (TICK_SECONDS + 100 * cost))


def test_recorded_scans_and_light_logs_change_the_memory_as_they_should():
    full = estimate_batch(10, 40.0, "pid", "vfh", sim=NO_SCANS)
    scans = estimate_batch(10, 40.0, "pid", "vfh")  # 401 scans of 72 rays, kept twice
    assert scans.bytes - full.bytes == 2 * 401 * 10 * 72 * 8
    light = estimate_batch(10, 40.0, "pid", "vfh", sim=SimParams(record_scans=False, log_every=0))
    assert light.bytes < full.bytes / 50 and light.seconds == full.seconds


def far_worlds(n: int, t_max: float) -> list[Scenario]:
    # A goal no robot reaches in time and nothing in the way: every run lasts to t_max.
    return [
        Scenario(
            name="far", start=[0, 0, 0], goal=[500.0, 0.0], obstacles=[[2, 3, 0.3]], t_max=t_max
        )
    ] * n


@pytest.mark.parametrize(
    ("controller", "filter_name", "t_max"),
    [("pid", "none", 10.0), ("sm", "vfh", 10.0), ("pid", "qp", 4.0), ("mpc", "none", 2.0)],
)
@pytest.mark.parametrize("record_scans", [True, False])
def test_the_memory_estimate_bounds_what_a_run_allocates(
    controller, filter_name, t_max, record_scans
):
    worlds = far_worlds(4, t_max)
    ctrl, filt = make_controller(controller), make_filter(filter_name)
    sim = SimParams(record_scans=record_scans)
    simulate(worlds[:1], ctrl, filt, sim=sim)  # build and compile the Functions first
    tracemalloc.start()
    try:
        result = simulate(worlds, ctrl, filt, sim=sim)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert result.outcome.tolist() == ["timeout"] * 4  # every robot ran to its limit
    budget = estimate_simulate(worlds, ctrl, filt, sim=sim)
    # Within a small allowance for the worlds and a tick's temporaries.
    assert peak <= budget.bytes * 1.05 + 64 * 1024, (peak, budget.bytes)
    assert budget.bytes < 3 * peak  # and not wildly above it


def test_a_huge_time_limit_is_refused_at_once_with_the_estimate():
    t0 = time.perf_counter()
    budget = estimate_batch(1, 1e12, "pid", "vfh")
    with pytest.raises(BudgetError, match=r"needs at most .* PiB of logs and about .* years"):
        check_budget(budget, max_bytes=4 * 2**30)
    assert time.perf_counter() - t0 < 1.0
    assert isinstance(BudgetError("x"), ValueError)  # the CLI's one-line errors


def test_limits_name_what_was_exceeded_and_can_be_lifted():
    budget = Budget(bytes=5 * 2**30, seconds=10.0, robot_ticks=1)
    with pytest.raises(BudgetError, match=r"more than the memory limit of 4\.0 GiB$"):
        check_budget(budget, max_bytes=4 * 2**30)
    with pytest.raises(BudgetError, match=r"more than the time limit of about 5 s$"):
        check_budget(budget, max_bytes=math.inf, max_seconds=5.0)
    check_budget(budget, max_bytes=math.inf, max_seconds=None)  # no limits: nothing raised


def test_total_adds_time_and_takes_the_peak_of_concurrent_batches():
    parts = [Budget(10, 1.0, 2), Budget(30, 2.0, 2), Budget(20, 3.0, 2)]
    assert total(parts) == Budget(30, 6.0, 6)
    assert total(parts, workers=2) == Budget(50, 3.0, 6)
    assert total(parts, workers=8) == Budget(60, 2.0, 6)  # never more workers than batches


def test_every_registry_name_has_a_cost_and_unknown_objects_take_the_dearest():
    for table in (ROBOT_TICK_SECONDS, ROBOT_BYTES):
        assert set(table["controller"]) == set(CONTROLLERS)
        assert set(table["filter"]) == set(FILTERS)

    class Mine(PassThrough):
        name = "mine"

    dearest = max(ROBOT_TICK_SECONDS["filter"].values())
    gap = estimate_batch(1, 1.0, "pid", Mine()).seconds - estimate_batch(1, 1.0, "pid").seconds
    assert gap == pytest.approx(50 * dearest)


def test_filter_costs_are_the_measured_numbers_declared_on_their_classes():
    # The numbers of the table the classes replaced (budget.py before the move), by hand.
    seconds = {"none": 0.0, "pf": 100e-6, "dwa": 100e-6, "vfh": 100e-6, "qp": 300e-6}
    seconds["dwa_classic"] = 200e-6
    bytes_ = {"none": 0, "pf": 8192, "dwa": 8192, "vfh": 8192, "qp": 49152, "dwa_classic": 16384}
    for name, cost in seconds.items():
        assert ROBOT_TICK_SECONDS["filter"][name] == cost
        assert FILTERS[name].tick_seconds == cost  # on the class, not in a table
        assert ROBOT_BYTES["filter"][name] == bytes_[name]
        assert FILTERS[name].robot_bytes == bytes_[name]


def test_a_filter_registered_at_run_time_is_costed_from_its_class(monkeypatch):
    class Costly(PassThrough):
        name = "costly"
        tick_seconds = 1e-3
        robot_bytes = 10**6

    monkeypatch.setitem(FILTERS, "costly", Costly)
    assert ROBOT_TICK_SECONDS["filter"]["costly"] == 1e-3
    assert ROBOT_BYTES["filter"]["costly"] == 10**6
    base = estimate_batch(4, 1.0, "pid", "none", sim=NO_SCANS)
    costly = estimate_batch(4, 1.0, "pid", "costly", sim=NO_SCANS)
    assert costly.seconds - base.seconds == pytest.approx(50 * 4 * 1e-3)  # 50 ticks, 4 robots
    assert costly.bytes - base.bytes == 4 * 10**6
    # A class that declares no cost is taken at the dearest registered filter.
    monkeypatch.setitem(FILTERS, "unknown_cost", type("U", (PassThrough,), {"name": "u"}))
    monkeypatch.setattr(FILTERS["unknown_cost"], "tick_seconds", None)
    assert "unknown_cost" not in ROBOT_TICK_SECONDS["filter"]


@pytest.mark.parametrize(
    ("n", "t_max", "match"),
    [(0, 1.0, "n must be an integer >= 1"), (1, math.inf, "t_max must be finite and > 0")],
)
def test_bad_estimate_arguments(n, t_max, match):
    with pytest.raises(ValueError, match=match):
        estimate_batch(n, t_max, "pid")


def test_the_default_memory_limit_is_at_most_4_gib():
    assert 0 < memory_limit() <= 4 * 2**30


def test_estimate_compare_is_one_batch_per_combination():
    from toolbox.compare import estimate_compare
    from toolbox.world import load_scenario

    world = load_scenario("clutter")
    got = estimate_compare([world] * 50, ["pid", "sm"], ["none", "qp"], workers=2)
    parts = [
        estimate_batch(50, 40.0, c, f, sim=NO_SCANS) for c in ("pid", "sm") for f in ("none", "qp")
    ]
    assert got == total(parts, workers=2)
    with pytest.raises(ValueError, match="scenarios must not be empty"):
        estimate_compare([], ["pid"], ["none"])


def test_estimate_sweep_follows_the_sweeps_batches():
    from toolbox.sweep import RunSpec, estimate_sweep

    specs = [RunSpec("clutter", "pid", seed=s) for s in range(300)]
    specs += [RunSpec("open_field", "pid", filter="vfh")]
    light = SimParams(record_scans=False, log_every=0)
    parts = [
        estimate_batch(256, 40.0, "pid", sim=light),
        estimate_batch(44, 40.0, "pid", sim=light),
        estimate_batch(1, 30.0, "pid", "vfh", sim=light),
    ]
    assert estimate_sweep(specs) == total(parts)
