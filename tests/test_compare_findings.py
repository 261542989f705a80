"""The comparison report's findings in the library: ranks, safe combinations, the numbers of
a comparison, the fault table's worst cell, and what they refuse."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from toolbox.avoidance import DWAClassic, SafetyFilter
from toolbox.compare import (
    Comparison,
    compare,
    never_collide,
    rank_controllers,
    run_numbers,
    summary_numbers,
    timing_numbers,
    wilson_interval,
)
from toolbox.controllers import make_controller
from toolbox.diagnostics import batch_diagnostics, fewest_admissible_tick, qp_stall_hold
from toolbox.robustness import fault_numbers, fault_table, worst_fault
from toolbox.simulate import simulate
from toolbox.world import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def _summary(goals: dict[str, int], n: int = 200) -> dict:
    return {
        c: {
            "vfh": {
                "n": n,
                "counts": {"goal": g, "collision": n - g},
                "rates": {"goal": g / n},
                "success_ci95": list(wilson_interval(g, n)),
            }
        }
        for c, g in goals.items()
    }


def test_rank_names_the_controllers_the_batch_cannot_tell_apart():
    r = rank_controllers(_summary({"p": 20, "pid": 180, "pp": 175, "sm": 150}), "vfh")
    assert r["best"] == "pid"
    assert r["near"] == ["pid", "pp"]  # 150 of 200 lies below pid's interval
    assert r["goals"] == {"pid": 180, "pp": 175}
    assert r["rate"] == pytest.approx(0.9)


def test_rank_of_a_tie_goes_to_the_earlier_controller():
    r = rank_controllers(_summary({"p": 50, "pid": 50}), "vfh")
    assert r["best"] == "p" and r["near"] == ["p", "pid"]


def test_rank_refuses_a_filter_it_has_not_got():
    with pytest.raises(ValueError, match="filter='qp'"):
        rank_controllers(_summary({"p": 5}), "qp")


def test_never_collide_counts_the_sweep_and_every_world():
    summary = {"pid": {"pf": {"counts": {"collision": 0}}, "qp": {"counts": {"collision": 0}}}}
    runs = {
        "a": {"pid": {"pf": {"outcome": "goal"}, "qp": {"outcome": "stalled"}}},
        "b": {"pid": {"pf": {"outcome": "collision"}, "qp": {"outcome": "goal"}}},
    }
    assert never_collide(summary, runs, ["pf", "qp"]) == ["pid/qp"]


@pytest.fixture(scope="module")
def small() -> Comparison:
    return compare(
        load_scenario("single_obstacle"), ["pid"], ["none", "qp"], extra=batch_diagnostics
    )


def test_the_numbers_of_a_comparison_are_its_runs(small):
    runs = run_numbers(small, ["outcome", "path_ratio"])
    assert set(runs["single_obstacle"]["pid"]["qp"]) == {"outcome", "path_ratio"}
    assert runs["single_obstacle"]["pid"]["qp"]["outcome"] == small.run("pid", "qp")["outcome"]
    s = summary_numbers(small, ["path_ratio"])["pid"]["qp"]
    assert set(s["medians"]) == {"path_ratio"}
    # The wall-clock part of the extras stays out of the numbers.
    assert "timing" in small.extras[("pid", "qp")] and "timing" not in s["diagnostics"]
    assert s["diagnostics"]["filter"] == small.extras[("pid", "qp")]["filter"]
    t = timing_numbers(small)
    assert t["solve_median_ms"]["pid"]["none"] is None
    assert t["solve_median_ms"]["pid"]["qp"] > 0


def test_the_fan_is_the_plan_with_fewest_admissible_samples():
    run = simulate(load_scenario("single_obstacle"), make_controller("pid"), DWAClassic())
    tick = fewest_admissible_tick(run)
    mem = run.filter_memory
    assert mem["replanned"][tick, 0] and mem["active"][tick, 0]
    planned = mem["replanned"][:, 0] & mem["active"][:, 0] & (mem["n_admissible"][:, 0] > 0)
    assert mem["n_admissible"][tick, 0] == mem["n_admissible"][planned, 0].min() > 0


def test_the_fan_refuses_a_run_of_another_filter():
    run = simulate(load_scenario("single_obstacle"), make_controller("pid"), SafetyFilter())
    with pytest.raises(ValueError, match="not a dwa_classic run"):
        fewest_admissible_tick(run)


def test_the_stall_hold_refuses_seeds_that_do_not_match_the_worlds(small):
    with pytest.raises(ValueError, match="seeds has 3 seeds"):
        qp_stall_hold(small, [0, 1, 2], ["pid"])


def test_the_worst_fault_of_the_committed_table():
    n = json.loads((ROOT / "reports" / "compare" / "numbers.json").read_text())
    table = n["faults"]["table"]
    for f in n["faults"]["filters"]:
        kind, sev = worst_fault(table, f)
        most = max(
            int(cells[f]["collision"])
            for k, by_sev in table.items()
            if k != "healthy"
            for cells in by_sev.values()
        )
        assert kind != "healthy" and int(table[kind][sev][f]["collision"]) == most
    with pytest.raises(ValueError, match="filter_name='mpc'"):
        worst_fault(table, "mpc")


def test_fault_numbers_refuse_seeds_that_do_not_match_the_worlds():
    worlds = [load_scenario("open_field")]
    t = fault_table(worlds, "pid", ["qp"], faults={"dropout": [0.1]})
    with pytest.raises(ValueError, match="seeds has 2 seeds"):
        fault_numbers(t, [0, 1])
    numbers = fault_numbers(t, [0])
    assert numbers["runs_per_filter"] == 2  # healthy and one severity, one world
    assert numbers["qp"]["min_clearance_m"] == min(
        cells["qp"]["min_clearance_m"] for by in numbers["table"].values() for cells in by.values()
    )
