"""Driver of ``reports/compare/``: every controller beside every avoidance filter (SPEC §4).

Wires :mod:`toolbox.compare` to one report: a table per shipped scenario (and one probe of the
U-trap), the Monte-Carlo sweep over seeded clutter worlds, two variants (VFH's VFH+-style gap
rule; filters fed the raw controller output), a check of the stall rule, figures, and the
analysis text. Every number the text quotes is in ``numbers.json``.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from analysis.compare_words import SEED_FILTERS, report_text, timing_text
from toolbox.avoidance import FILTERS, VFH, DWAClassic, SafetyFilter
from toolbox.avoidance.envelope import (
    FAMILIES,
    Envelope,
    closed_loop_check,
    envelope_families,
    envelope_numbers,
    falsify,
    stop_claim_check,
)
from toolbox.avoidance.invariance import InvarianceResult, invariance_check
from toolbox.avoidance.safety_filter import qp_plane
from toolbox.compare import (
    clutter_worlds,
    compare,
    monte_carlo,
    run_numbers,
    summary_numbers,
    timing_numbers,
    winners,
)
from toolbox.controllers import SEED_CONTROLLERS, make_controller
from toolbox.diagnostics import (
    batch_diagnostics,
    collision_totals,
    emergency_stop_budget,
    fewest_admissible_tick,
    qp_stall_hold,
    stall_check,
    stall_totals,
)
from toolbox.harness import Progress, report_main
from toolbox.params import (
    DT,
    DWAClassicParams,
    DWAParams,
    LidarParams,
    PotentialFieldParams,
    PParams,
    QPParams,
    RobotParams,
    SimParams,
    StateMachineParams,
    VFHParams,
    ZoneParams,
)
from toolbox.plotting import (
    plot_barrier_history,
    plot_comparison_grid,
    plot_dwa_fan,
    plot_filter_internals,
    plot_outcome_rates,
    plot_qp_plane,
)
from toolbox.replay import comparison_replays
from toolbox.reporting import Report, Tolerance
from toolbox.robustness import FAULTS, fault_numbers, fault_table
from toolbox.simulate import simulate
from toolbox.world import (
    Scenario,
    clearance,
    closed_gap_share,
    load_scenario,
    scenario_names,
    surface_bounds,
)

NAME = "compare"
#: Seeds of the Monte-Carlo worlds (``clutter``): 200 per combination.
SEEDS = range(200)
#: The seed's four controllers. The MPC is compared where it is meant to work, tracking the
#: figure-eight (reports/figure_eight); over 200 clutter worlds under every filter it would
#: cost minutes of the report's budget for point-to-point runs it was not built for.
REPORT_CONTROLLERS = SEED_CONTROLLERS
#: States of the invariance check of the ``qp`` filter.
INVARIANCE_STATES = 100_000
#: The largest disc clearance of the invariance check's states [m].
INVARIANCE_CLEARANCE = 0.5
#: States of each check of the ``qp`` filter's envelope (the stop's claim, the closed loop).
ENVELOPE_STATES = 100_000
#: The actuator gains beyond the envelope the checks also run at [1/s].
BEYOND_K_ACT = (0.5, 1.0)
#: Worlds per family of the envelope's table (seeds 10,000 on, none of the Monte-Carlo's).
ENVELOPE_WORLDS = 50
#: Controllers of the envelope's table.
ENVELOPE_CONTROLLERS = ("p", "pid", "pp")
#: Processes for the sweeps (each combination is one batch in one process; the numbers do not
#: depend on it).
WORKERS = min(2, os.cpu_count() or 1)
#: The worlds of the fault table (SPEC §8): every filter under every fault and severity.
FAULT_SEEDS = range(10)
#: The blind sensor beside the fault table: every ray drops out (beyond the table's
#: severities and the envelope's faults).
TOTAL_DROPOUT = 1.0
#: The probe: the U-trap started at x = 1 m instead of 0, closer to the U's mouth (its arms
#: begin at x = 2 m), where the robot meets
#: the inside of the U instead of skirting its outside.
PROBE = "u_trap_mouth"
PROBE_START = (1.0, 0.0, 0.0)
#: The replays (index.html links them): per world, PID under every filter, and every
#: controller under this filter, each a batch in one world.
REPLAY_CONTROLLER, REPLAY_FILTER = "pid", "qp"
#: Metrics quoted per run: everything of toolbox.metrics.METRICS except wall time.
TABLE_METRICS = (
    "outcome",
    "time_to_goal_s",
    "end_time_s",
    "path_length_m",
    "path_ratio",
    "min_clearance_m",
    "jerk_mean_m_s3",
    "jerk_peak_m_s3",
    "ang_acc_mean_rad_s2",
    "ang_acc_peak_rad_s2",
    "effort_m2_s",
    "filter_share",
)
#: Declared once. numbers.json is deterministic floating point on one platform (the same
#: worlds, seeds and code give the same bits); the tolerances only absorb last-digit
#: differences between NumPy/CasADi builds. Wall-clock times are not in numbers.json: they go
#: to Report.timing (manifest.json) and timing.md, which --check does not compare.
TOLERANCES = {
    "*": Tolerance(rtol=1e-6, atol=1e-9),
}


def _probe(u_trap: Scenario) -> Scenario:
    return Scenario(
        name=PROBE,
        start=np.asarray(PROBE_START),
        obstacles=u_trap.obstacles,
        goal=u_trap.goal,
        t_max=u_trap.t_max,
        seed=u_trap.seed,
        description="u_trap started at x = 1 m, closer to the mouth of the U (a probe)",
    )


def _dwa_classic_numbers() -> dict[str, Any]:
    p = DWAClassicParams()
    f = DWAClassic(p)
    return {
        "grid": [p.n_v, p.n_omega],
        "horizon_s": p.horizon,
        "rollout_dt_s": p.rollout_dt,
        "window_time_s": p.window_time,
        "margin_m": p.margin,
        "weights": [p.alpha_heading, p.alpha_clearance, p.alpha_speed],
        "tail_steps": f.n_tail,
    }


def _qp_numbers(p: QPParams, inv: InvarianceResult) -> dict[str, Any]:
    """The safety filter's stated parameters and its invariance check."""
    return {
        "gamma": p.gamma,
        "w_omega": p.w_omega,
        "margin_m": p.margin_m,
        "d_safe_m": p.robot.robot_radius + p.margin_m,
        "capsule_m": [p.capsule_min, p.capsule_max],
        "capsule_time_s": p.capsule_time,
        "relief_m": p.relief,
        "relief_floor_m": -p.relief / p.gamma,
        "slack_penalty": p.slack_penalty,
        "eps": p.eps_abs,
        "check_tol": p.check_tol,
        "max_rows": p.max_rows,
        "rule": {
            "held_ratio": p.held_ratio,
            "turn_rate_rad_s": p.turn_rate,
            "side_memory_s": p.side_memory,
            "stuck_time_s": p.stuck_time,
            "back_off_time_s": p.back_off_time,
            "back_off_speed_m_s": p.back_off_speed,
        },
        "invariance": {**inv.numbers(), "max_clearance_m": INVARIANCE_CLEARANCE},
    }


# ------------------------------------------------------------------------------------ build


def build(args: argparse.Namespace) -> Report:
    """Compute the comparison report."""
    robot, lidar, zones, sim = RobotParams(), LidarParams(), ZoneParams(), SimParams()
    controllers, filters = list(REPORT_CONTROLLERS), list(FILTERS)
    shipped = [load_scenario(name) for name in scenario_names()]
    worlds = [*shipped, _probe(load_scenario("u_trap"))]
    avoiding = [f for f in filters if f != "none"]
    seed_filters = [f for f in SEED_FILTERS if f in filters]
    combos = len(controllers) * len(filters)
    nearest = {"vfh-nearest": VFH(VFHParams(gap_rule="nearest_to_target"))}
    strict = {"qp-strict": SafetyFilter(QPParams(break_symmetry=False))}
    # dwa_classic's two decisions undone: the detour aim off, then also the controller's
    # command ignored (the textbook planner of Fox et al.). It then steers by the target
    # alone, so one controller's batch (pid's) shows it.
    textbook = {
        "dwa_classic-no-detour": DWAClassic(DWAClassicParams(detour=False)),
        "dwa_classic-textbook": DWAClassic(DWAClassicParams(detour=False, follow_command=False)),
    }
    # Every combination's stalled runs, again without stall detection; but the state
    # machine's with the new filters, which stall by design (its TURN mode, above) and would
    # cost most of the check's time.
    skip_sm = [f for f in ("qp", "dwa_classic") if f in filters and "sm" in controllers]
    pairs = [(c, f) for c in controllers for f in filters if not (c == "sm" and f in skip_sm)]
    progress = Progress(
        # table, sweep; VFH+ table and sweep; strict qp table and sweep; raw-command sweep;
        # two stall checks; the fault table
        2 * combos
        + 4 * len(controllers)
        + len(controllers) * len(seed_filters)
        + 2 * len(pairs)
        + (2 + sum(len(v) for v in FAULTS.values())) * len(avoiding)
        + (len(FAMILIES) + len(FAULTS)) * len(ENVELOPE_CONTROLLERS)
        + 2 * len(textbook),
        label="compare report",
    )

    table = compare(
        worlds, controllers, filters, extra=batch_diagnostics, progress=progress, workers=WORKERS
    )
    mc = monte_carlo(
        SEEDS, controllers, filters, extra=batch_diagnostics, progress=progress, workers=WORKERS
    )
    nearest_table = compare(worlds, controllers, nearest, keep_results=False, progress=progress)
    nearest_mc = monte_carlo(SEEDS, controllers, nearest, progress=progress, workers=WORKERS)
    strict_table = compare(
        worlds, controllers, strict, keep_results=False, extra=batch_diagnostics, progress=progress
    )
    strict_mc = monte_carlo(
        SEEDS, controllers, strict, extra=batch_diagnostics, progress=progress, workers=WORKERS
    )
    textbook_table = compare(worlds, ["pid"], textbook, keep_results=False, progress=progress)
    textbook_mc = monte_carlo(SEEDS, ["pid"], textbook, progress=progress, workers=WORKERS)
    raw_mc = monte_carlo(
        SEEDS,
        controllers,
        seed_filters,
        progress=progress,
        sim=SimParams(record_scans=False, clamp_before_filter=False),
        workers=WORKERS,
    )
    invariance = invariance_check(INVARIANCE_STATES, max_clearance=INVARIANCE_CLEARANCE)
    env, beyond = Envelope(), Envelope(k_act=BEYOND_K_ACT)
    envelope = envelope_numbers(
        env,
        (stop_claim_check(ENVELOPE_STATES), closed_loop_check(ENVELOPE_STATES), falsify()),
        envelope_families(
            ENVELOPE_WORLDS, ENVELOPE_CONTROLLERS, workers=WORKERS, progress=progress
        ),
        beyond,
        (stop_claim_check(ENVELOPE_STATES, envelope=beyond), falsify(envelope=beyond)),
    )
    faults = fault_table(
        clutter_worlds(FAULT_SEEDS), "pid", avoiding, progress=progress, workers=WORKERS
    )
    blind = fault_table(
        clutter_worlds(FAULT_SEEDS),
        "pid",
        avoiding,
        faults={"dropout": [TOTAL_DROPOUT]},
        healthy=False,
        progress=progress,
        workers=WORKERS,
    )
    qp_runs = {
        c: simulate(load_scenario("single_obstacle"), make_controller(c), SafetyFilter())
        for c in controllers
    }
    mc_worlds = clutter_worlds(SEEDS)
    stall = {
        "scenarios": stall_check(table, worlds, pairs, progress=progress),
        "monte_carlo": stall_check(mc, mc_worlds, pairs, progress=progress),
    }

    p_gain, sm_tol, vfh = PParams().kp_lin, StateMachineParams().tol, VFHParams()
    stop = emergency_stop_budget(robot, lidar, zones, sim.dt)
    runs = run_numbers(table, TABLE_METRICS)
    numbers: dict[str, Any] = {
        "setup": {
            "controllers": controllers,
            "filters": filters,
            "scenarios": [w.name for w in shipped],
            "probe": PROBE,
            "probe_start": list(PROBE_START),
            "u_trap_arms_start_x_m": surface_bounds(worlds[-1].obstacles)[0],
            "gap_away_threshold_deg": 90.0,
            "mc_worlds": len(SEEDS),
            "mc_seeds": [SEEDS[0], SEEDS[-1]],
            "pre_clamp": True,
            "zones": {"r_det": zones.r_det, "r_warn": zones.r_warn, "r_crit": zones.r_crit},
            "stop_half_angle_deg": math.degrees(zones.stop_half_angle),
            "robot_radius_m": robot.robot_radius,
            **stop,
            "p_kp_lin": p_gain,
            "p_raw_command_6m": p_gain * 6.0,
            "p_factor_that_bites_6m": robot.v_max / (p_gain * 6.0),
            "omega_max_rad_s": robot.omega_max,
            "pf_max_steer_rad_s": PotentialFieldParams().k_steer * math.pi,
            "goal_to_surface_m": {
                w.name: float(clearance(w.final_point[None], w.obstacles, 0.0)[0]) for w in shipped
            },
            "dwa_k_turn": DWAParams().k_turn,
            "vfh_k_gap": vfh.k_gap,
            "vfh_speed_factor": vfh.speed_factor,
            "vfh_turn_rate_behind_rad_s": vfh.k_gap * math.pi,
            "sm_tol_rad": sm_tol,
            "sm_tol_deg": math.degrees(sm_tol),
            "mc_circles_with_closed_gap_share": closed_gap_share(mc_worlds, 2 * zones.r_crit),
            "stall_window_s": sim.stall_window,
            "stall_progress_m": sim.stall_progress,
            "stall_fraction": sim.stall_fraction,
            "stall_check_skips_sm": skip_sm,
        },
        "scenarios": runs,
        "winners": winners(table),
        "diagnostics": {
            f"{c}/{f}": {k: v for k, v in table.extras[(c, f)].items() if k != "timing"}
            for c in controllers
            for f in avoiding
        },
        "monte_carlo": summary_numbers(mc, TABLE_METRICS),
        "variants": {
            "vfh_nearest": {
                "scenarios": {
                    w: {c: nearest_table.run(c, "vfh-nearest", w)["outcome"] for c in controllers}
                    for w in nearest_table.scenarios
                },
                "monte_carlo": summary_numbers(nearest_mc, TABLE_METRICS),
            },
            "raw_command": {"monte_carlo": summary_numbers(raw_mc, TABLE_METRICS)},
            "dwa_classic_textbook": {
                "scenarios": {
                    w: {f: textbook_table.run("pid", f, w)["outcome"] for f in textbook}
                    for w in textbook_table.scenarios
                },
                "monte_carlo": summary_numbers(textbook_mc, TABLE_METRICS)["pid"],
            },
            "qp_strict": {
                "scenarios": run_numbers(strict_table, TABLE_METRICS),
                "monte_carlo": summary_numbers(strict_mc, TABLE_METRICS),
            },
        },
        "qp": {
            **_qp_numbers(QPParams(), invariance),
            "envelope": envelope,
            **qp_stall_hold(mc, SEEDS, [c for c in controllers if c != "sm"]),
            "stalled_seeds": {
                c: [SEEDS[i] for i in np.flatnonzero(mc.metrics[(c, "qp")]["outcome"] == "stalled")]
                for c in controllers
            },
        },
        "collision_totals": collision_totals(mc, avoiding),
        "faults": {
            **fault_numbers(faults, FAULT_SEEDS, lidar, sim),
            "blind": {
                "dropout": TOTAL_DROPOUT,
                "cells": blind.numbers()["dropout"][f"{TOTAL_DROPOUT:g}"],
            },
        },
        "stall_check": stall,
        # What the stalled runs became without stall detection (they can no longer stall).
        "stall_totals": stall_totals(stall.values()),
    }
    # Wall-clock: manifest.json and timing.md only.
    timing = {
        "scenarios": timing_numbers(table),
        "monte_carlo": timing_numbers(mc),
        "qp_strict_monte_carlo": timing_numbers(strict_mc),
    }

    figures: dict[str, Any] = {
        f"grid_{w}": plot_comparison_grid(
            table, w, zones, title=f"{w}: controllers (rows) × filters (columns)"
        )
        for w in table.scenarios
    }
    figures["monte_carlo"] = plot_outcome_rates(
        mc.summary(), title=f"Outcomes in {len(SEEDS)} seeded clutter worlds per combination"
    )
    internals: dict[str, Any] = {}
    if "vfh" in filters:
        internals["vfh"] = (table.results[("pid", "vfh")], table.scenarios.index("single_obstacle"))
    if "pf" in filters:
        internals["pf"] = (table.results[("pid", "pf")], table.scenarios.index(PROBE))
    if "dwa" in filters:
        internals["dwa"] = (table.results[("pid", "dwa")], table.scenarios.index("u_trap"))
    figures["internals"] = plot_filter_internals(internals, title="Filter internals over a run")
    figures["qp_plane"] = plot_qp_plane(qp_plane(qp_runs["pid"]))
    figures["qp_barrier"] = plot_barrier_history(qp_runs)
    if "dwa_classic" in filters:
        fan_run = simulate(load_scenario("single_obstacle"), make_controller("pid"), DWAClassic())
        fan_tick = fewest_admissible_tick(fan_run)
        scan = fan_run.scan_at(fan_tick)
        plan = DWAClassic().plan(
            fan_run.filter_inputs[fan_tick],
            scan,
            fan_run.states[fan_tick],
            fan_run.targets[fan_tick],
        )
        figures["dwa_fan"] = plot_dwa_fan(plan, fan_run.obstacles)
        numbers["dwa_classic"] = {
            **_dwa_classic_numbers(),
            "fan": {
                "scenario": "single_obstacle",
                "controller": "pid",
                "tick": fan_tick,
                "admissible": int(plan.admissible[0].sum()),
                "samples": int(plan.admissible[0].size),
            },
        }

    # The replays hold no number of the report: not rebuilt under --check.
    replays = (
        {}
        if args.check
        else comparison_replays(worlds, table, REPLAY_CONTROLLER, REPLAY_FILTER, zones)
    )
    return Report(
        name=NAME,
        text=report_text(numbers, filters, controllers, DT),
        numbers=numbers,
        figures=figures,
        replays=replays,
        timing=timing,
        timing_text=timing_text(timing, filters, controllers, len(SEEDS)),
        parameters={
            "controllers": controllers,
            "filters": filters,
            "scenarios": [w.name for w in worlds],
            "seeds": [SEEDS[0], SEEDS[-1]],
            "gains": "SPEC defaults",
            "filter_parameters": "SPEC defaults",
            "pre_clamp": True,
            "dt": sim.dt,
        },
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``reports/compare/`` or check it."""
    return report_main(
        NAME,
        build,
        TOLERANCES,
        argv,
        description="Every controller beside every obstacle-avoidance filter of the registry: "
        "a table per shipped scenario, 100 seeded clutter worlds per combination, variants, a "
        "check of the stall rule, figures and the analysis.",
    )
