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

from toolbox.avoidance import FILTERS, VFH, DWAClassic, SafetyFilter
from toolbox.avoidance.envelope import (
    FAMILIES,
    Envelope,
    closed_loop_check,
    envelope_families,
    falsify,
    stop_claim_check,
)
from toolbox.avoidance.invariance import invariance_check
from toolbox.avoidance.safety_filter import qp_plane
from toolbox.compare import (
    Comparison,
    clutter_worlds,
    compare,
    mean_tick_time,
    monte_carlo,
    winners,
)
from toolbox.controllers import SEED_CONTROLLERS, make_controller
from toolbox.diagnostics import (
    collision_totals,
    emergency_stop_budget,
    failure_diagnostics,
    filter_statistics,
    stall_check,
    stall_totals,
    tick_time_stats,
)
from toolbox.harness import Progress, report_main
from toolbox.params import (
    DT,
    DWAClassicParams,
    DWAParams,
    FaultParams,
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
from toolbox.replay import replay_html
from toolbox.reporting import Replay, Report, Tolerance, format_number
from toolbox.robustness import FAULTS, FaultTable, fault_table, format_fault_table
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
#: SPEC §4's filters of the seed: the variants (VFH+ rule, raw command) are about them.
SEED_FILTERS = ("pf", "dwa", "vfh")
#: States of the invariance check of the ``qp`` filter.
INVARIANCE_STATES = 100_000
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


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, str) and value not in ("inf", "-inf"):
        return value
    return format_number(value, digits)


def _pct(rate: float) -> str:
    """A share as a whole percentage: halves round up, and only none reads 0 % or all 100 %.

    ``round`` rounds halves to even (2.5 % would read 2 %, 3.5 % 4 %); a share above zero that
    rounds to 0 reads ``< 1 %``, and one below one that rounds to 100 reads ``> 99 %``.
    """
    value = 100.0 * float(rate)
    whole = math.floor(value + 0.5 + 1e-9)  # 1e-9: 2.5 stored as 2.4999999999999996
    if value > 0 and whole == 0:
        return "< 1 %"
    if value < 100 and whole == 100:
        return "> 99 %"
    return f"{whole} %"


#: The outcome columns of a table row (a diverged run, never seen in these batches, is counted
#: in the row's total).
OUTCOME_COLUMNS = ("goal", "collision", "stalled", "timeout")


def _triple(counts: dict[str, int]) -> str:
    """``goal / collision / stalled`` of one batch, shares of one row (:func:`_row_pcts`)."""
    r = _row_pcts(counts, OUTCOME_COLUMNS)
    return f"{r['goal']} / {r['collision']} / {r['stalled']}"


def _row_pcts(counts: dict[str, int], keys: Sequence[str]) -> dict[str, str]:
    """The outcome shares of one row as whole percentages that sum to 100.

    Largest remainders: each share is floored, and the points left go to the largest
    fractional parts (ties to the earlier outcome), so a row of goal / collision / stalled /
    timeout sums to 100 % where rounding each would give 99 or 101. A count above zero never
    reads 0 % (``< 1 %``), nor one short of all 100 % (``> 99 %``).
    """
    total = sum(int(v) for v in counts.values())
    if total == 0:
        return {k: "—" for k in keys}
    exact = {k: 100.0 * int(v) / total for k, v in counts.items()}
    whole = {k: math.floor(e + 1e-9) for k, e in exact.items()}
    left = 100 - sum(whole.values())
    order = sorted(exact, key=lambda k: -(exact[k] - whole[k]))
    for k in order[:left]:
        whole[k] += 1
    out = {}
    for k in keys:
        c = int(counts.get(k, 0))
        if c > 0 and whole[k] == 0:
            out[k] = "< 1 %"
        elif c < total and whole[k] == 100:
            out[k] = "> 99 %"
        else:
            out[k] = f"{whole[k]} %"
    return out


def _and(items: Sequence[str]) -> str:
    items = list(items)
    if not items:
        return "none"
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


# ---------------------------------------------------------------------------------- numbers


def _run_numbers(comp: Comparison) -> dict[str, Any]:
    """``[world][controller][filter][metric]``."""
    return {
        w: {
            c: {
                f: {k: v for k, v in comp.run(c, f, w).items() if k in TABLE_METRICS}
                for f in comp.filters
            }
            for c in comp.controllers
        }
        for w in comp.scenarios
    }


def _extra(result: Any) -> dict[str, Any]:
    """What every batch keeps besides its metrics: diagnostics, filter statistics, timing."""
    return {
        **failure_diagnostics(result),
        "filter": filter_statistics(result),
        "timing": tick_time_stats(result),
    }


def _diagnostics(extras: dict[str, Any]) -> dict[str, Any]:
    # Wall-clock times go to the report's timing (manifest.json, timing.md), not numbers.json.
    return {k: v for k, v in extras.items() if k != "timing"}


def _mc_numbers(comp: Comparison) -> dict[str, Any]:
    """``[controller][filter]``: rates, counts, Wilson interval, medians, diagnostics."""
    summary = comp.summary()
    out: dict[str, Any] = {}
    for c in comp.controllers:
        out[c] = {}
        for f in comp.filters:
            s = summary[c][f]
            entry = {k: s[k] for k in ("n", "counts", "rates", "success_ci95")}
            entry["medians"] = {k: v for k, v in s["medians"].items() if k in TABLE_METRICS}
            if (c, f) in comp.extras:
                entry["diagnostics"] = _diagnostics(comp.extras[(c, f)])
            out[c][f] = entry
    return out


def _timing(comp: Comparison) -> dict[str, Any]:
    # Two significant digits: enough for a reader, and less churn in the committed file.
    def two(x: float) -> float:
        return float(f"{x:.2g}")

    tick = mean_tick_time(comp)

    def ms(c: str, f: str, key: str) -> float | None:
        value = comp.extras.get((c, f), {}).get("timing", {}).get(key)
        return None if value is None else two(1e3 * value)

    out: dict[str, Any] = {
        "tick_ms_per_robot": {
            c: {f: two(1e3 * tick[c][f]) for f in comp.filters} for c in comp.controllers
        },
        "batch_s": {
            c: {f: two(comp.seconds[(c, f)]) for f in comp.filters} for c in comp.controllers
        },
    }
    if comp.extras:
        for key in ("tick_median", "tick_p99", "solve_median", "solve_p99"):
            out[f"{key}_ms"] = {
                c: {f: ms(c, f, f"{key}_s") for f in comp.filters} for c in comp.controllers
            }
    return out


def _timing_text(timing: dict[str, Any], filters: list[str], controllers: list[str]) -> str:
    """``timing.md``: the wall times per tick of :func:`_timing`, as tables."""
    mc = timing["monte_carlo"]

    def ms(value: float | None) -> str:
        return _fmt(value, 2)

    lines = [
        "# Compute time of the comparison report",
        "",
        "Wall time measured on the machine that ran the report (`manifest.json` names it and "
        "holds these values under `timing`); it depends on the machine and on what else ran "
        "on it, so `--check` does not compare it. [Back to the report](report.md).",
        "",
        f"## Per tick and robot in the {len(SEEDS)} clutter worlds [ms]",
        "",
        "The batch's tick shared among the robots still running: the whole closed loop, not "
        "the filter alone. Each cell: the mean over the runs (the median / the 99th percentile "
        "over the batch's ticks). `manifest.json` also holds the batches' wall times and the "
        "same for the shipped scenarios and the strict QP variant.",
        "",
        "| filter | " + " | ".join(controllers) + " |",
        "|---|" + "---|" * len(controllers),
    ]
    for f in filters:
        lines.append(
            f"| {f} | "
            + " | ".join(
                f"{ms(mc['tick_ms_per_robot'][c][f])} ({ms(mc['tick_median_ms'][c][f])} / "
                f"{ms(mc['tick_p99_ms'][c][f])})"
                for c in controllers
            )
            + " |"
        )
    if "qp" in filters:
        lines += [
            "",
            "## The QP safety filter's OSQP update and solve, per solve [ms]",
            "",
            "| controller | median | p99 |",
            "|---|---|---|",
        ]
        for c in controllers:
            median, p99 = mc["solve_median_ms"][c]["qp"], mc["solve_p99_ms"][c]["qp"]
            lines.append(f"| {c} | {ms(median)} | {ms(p99)} |")
    lines.append("")
    return "\n".join(lines)


def _dwa_fan_run() -> tuple[Any, int]:
    """The pid run with dwa_classic on single_obstacle; its plan with fewest (some) admissible."""
    run = simulate(load_scenario("single_obstacle"), make_controller("pid"), DWAClassic())
    mem = run.filter_memory
    planned = np.flatnonzero(
        mem["replanned"][:, 0] & mem["active"][:, 0] & (mem["n_admissible"][:, 0] > 0)
    )
    tick = int(planned[np.argmin(mem["n_admissible"][planned, 0])])
    return run, tick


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


def _qp_stalls(mc: Comparison, controllers: list[str]) -> dict[str, Any]:
    """The qp runs that stalled in clutter, run again: how held they were at the end."""
    shares, speeds = [], []
    window = round(SimParams().stall_window / SimParams().dt)
    for c in controllers:
        stalled = np.flatnonzero(mc.metrics[(c, "qp")]["outcome"] == "stalled")
        if not stalled.size:
            continue
        r = simulate(
            clutter_worlds([SEEDS[i] for i in stalled]), make_controller(c), SafetyFilter()
        )
        for i in range(r.n):
            k = int(r.end_tick[i])
            last = slice(max(k - window, 0), k)
            held = r.filter_memory["held"][last, i] | (r.filter_memory["back_ticks"][last, i] > 0)
            shares.append(float(held.mean()))
            speeds.append(float(np.abs(r.states[last, i, 3]).mean()))
    return {
        "stalled_held_share": [min(shares), max(shares)] if shares else [],
        "stalled_mean_speed_m_s": float(np.mean(speeds)) if speeds else None,
    }


def _qp_numbers(p: QPParams, inv: Any) -> dict[str, Any]:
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
        "invariance": {
            "states": inv.n,
            "drawn": inv.drawn,
            "violated": inv.violated,
            "violated_by_status": inv.violated_by_status,
            "status_counts": inv.status_counts,
            "min_h_after_m": inv.min_h_after,
            "collisions": inv.collisions,
            "max_clearance_m": 0.5,
        },
    }


# ------------------------------------------------------------------------------------- text


def _scenario_table(w: str, per: dict[str, Any]) -> list[str]:
    lines = [
        "| controller | filter | outcome | time [s] | path [m] | path / line | min clearance [m] "
        "| jerk mean / peak [m/s³] | dω/dt mean / peak [rad/s²] | effort [m²/s] | filtered |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c, fs in per.items():
        for f, r in fs.items():
            lines.append(
                f"| {c} | {f} | {r['outcome']} | {_fmt(r['end_time_s'], 4)} | "
                f"{_fmt(r['path_length_m'])} | {_fmt(r['path_ratio'])} | "
                f"{_fmt(r['min_clearance_m'], 2)} | {_fmt(r['jerk_mean_m_s3'])} / "
                f"{_fmt(r['jerk_peak_m_s3'])} | {_fmt(r['ang_acc_mean_rad_s2'])} / "
                f"{_fmt(r['ang_acc_peak_rad_s2'])} | {_fmt(r['effort_m2_s'])} | "
                f"{_pct(r['filter_share'])} |"
            )
    return lines


def _median_cell(m: dict[str, Any], digits: int = 3) -> str:
    if m["median"] is None:
        return "—"
    return f"{_fmt(m['median'], digits)} [{_fmt(m['q25'], digits)}, {_fmt(m['q75'], digits)}]"


def _mc_table(mc: dict[str, Any]) -> list[str]:
    lines = [
        "| controller | filter | goal (95 % CI) | collision | stalled | timeout | time to goal [s] "
        "| path / line | min clearance [m] | jerk mean [m/s³] | filtered |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c, fs in mc.items():
        for f, s in fs.items():
            ci, med = s["success_ci95"], s["medians"]
            r = _row_pcts(s["counts"], OUTCOME_COLUMNS)
            share = med["filter_share"]
            filtered = (
                "—"
                if share["median"] is None
                else f"{_pct(share['median'])} [{_pct(share['q25'])}, {_pct(share['q75'])}]"
            )
            lines.append(
                f"| {c} | {f} | {r['goal']} ({_pct(ci[0])}–{_pct(ci[1])}) | "
                f"{r['collision']} | {r['stalled']} | {r['timeout']} | "
                f"{_median_cell(med['time_to_goal_s'])} | {_median_cell(med['path_ratio'])} | "
                f"{_median_cell(med['min_clearance_m'], 2)} | "
                f"{_median_cell(med['jerk_mean_m_s3'])} | {filtered} |"
            )
    return lines


def _rate_list(mc: dict[str, Any], f: str, outcome: str) -> str:
    return ", ".join(f"{c} {_pct(mc[c][f]['rates'][outcome])}" for c in mc)


def _outcomes_of(runs: dict[str, Any], w: str, f: str) -> str:
    return ", ".join(f"{c} {per[f]['outcome']}" for c, per in runs[w].items())


def _dwa_classic_text(n: dict[str, Any], controllers: list[str]) -> list[str]:
    """The section on the textbook sampled DWA."""
    d, mc, runs = n["dwa_classic"], n["monte_carlo"], n["scenarios"]
    fan, worlds = d["fan"], n["setup"]["mc_worlds"]
    collided = sum(mc[c]["dwa_classic"]["counts"]["collision"] for c in controllers)
    shipped = sum(
        runs[w][c]["dwa_classic"]["outcome"] == "collision" for w in runs for c in controllers
    )
    return [
        "## The textbook DWA `dwa_classic`",
        "",
        f"Fox, Burgard and Thrun's sampled DWA: every {d['window_time_s']:g} s an "
        f"{d['grid'][0]} × {d['grid'][1]} grid of commands over the dynamic window (what (4)-(5) "
        "reach in that period), each held for "
        f"{d['horizon_s']:g} s and then zero for {d['tail_steps']} steps, rolled out as one batch "
        f"through the model's RK4 step at {d['rollout_dt_s']:g} s; a sample whose rollout comes "
        f"within {d['margin_m']:g} m of a return beyond the robot radius is inadmissible; the "
        f"rest are scored {d['weights'][0]:g} heading + {d['weights'][1]:g} clearance + "
        f"{d['weights'][2]:g} speed, each normalised by its sum. Its decisions (the command "
        "grid, the detour aim, the cap of v by the controller's command) are in "
        "`toolbox/avoidance/dwa_classic.py`.",
        "",
        "- Goal / collision / stalled in clutter: "
        + "; ".join(f"{c} {_triple(mc[c]['dwa_classic']['counts'])}" for c in controllers)
        + f"; {collided} collisions in the {worlds} worlds and {shipped} on the scenarios."
        + (
            " Its admissibility check holds the whole rollout, not one tick: a command is "
            "admissible when the robot can still stop short of every return after holding it, "
            "so holding it between plans is safe while the held scan shows the obstacles."
            if collided + shipped == 0
            else " The collisions come from what its rollouts cannot see: a held scan that "
            "has not yet shown an obstacle's flank."
        ),
        "- Commands changed by the filter (share of ticks) in the clutter batches: "
        + "; ".join(
            f"{c} {_pct(mc[c]['dwa_classic']['diagnostics']['filter']['intervention_share'])}"
            for c in controllers
        )
        + ". Its wall time per tick is in [timing.md](timing.md).",
        *_textbook_lines(n),
        f"- The fan below: pid on single_obstacle at tick {fan['tick']}, the plan with the "
        f"fewest admissible samples of that run, but some ({fan['admissible']} of "
        f"{fan['samples']}).",
        "",
        "![a fan of dwa_classic rollouts](fig_dwa_fan.png)",
        "",
    ]


def _textbook_lines(n: dict[str, Any]) -> list[str]:
    """What the textbook method does: dwa_classic with its two decisions undone, pid's batch."""
    t = n["variants"]["dwa_classic_textbook"]
    full = n["monte_carlo"]["pid"]["dwa_classic"]
    names = {
        "dwa_classic": "as shipped",
        "dwa_classic-no-detour": "the detour aim off",
        "dwa_classic-textbook": "the textbook core (the detour aim off and the controller's "
        "command ignored)",
    }
    rows = {"dwa_classic": full, **t["monte_carlo"]}

    def cell(e: dict[str, Any]) -> str:
        r = _row_pcts(e["counts"], OUTCOME_COLUMNS)
        return f"{r['goal']} / {r['collision']} / {r['stalled']} / {r['timeout']}"

    at_goal = {
        f: [w for w, per in t["scenarios"].items() if per[f] == "goal"] for f in t["monte_carlo"]
    }
    return [
        "- What the textbook method does without the two decisions (`DWAClassicParams(detour="
        "False)`, then also `follow_command=False`), behind pid (the textbook core ignores "
        "the command, so any controller's batch shows it); goal / collision / stalled / "
        "timeout in clutter: "
        + "; ".join(f"{names[f]} {cell(e)}" for f, e in rows.items())
        + ". On the scenarios the goal is reached "
        + "; ".join(
            f"{names[f].split(' (')[0]}: {_and(ws) if ws else 'nowhere'}"
            for f, ws in at_goal.items()
        )
        + ".",
    ]


def _qp_text(n: dict[str, Any], controllers: list[str]) -> list[str]:
    """The section on the OSQP safety filter."""
    q, mc, runs = n["qp"], n["monte_carlo"], n["scenarios"]
    strict = n["variants"]["qp_strict"]["monte_carlo"]
    strict_runs = n["variants"]["qp_strict"]["scenarios"]
    inv, rule = q["invariance"], q["rule"]
    worlds = n["setup"]["mc_worlds"]
    collisions = sum(mc[c]["qp"]["counts"]["collision"] for c in controllers) + sum(
        runs[w][c]["qp"]["outcome"] == "collision" for w in runs for c in controllers
    )
    lines = [
        "## The OSQP safety filter `qp`",
        "",
        "Each tick the filter solves min (v − v_nom)² + w_ω (ω − ω_nom)² over the clamp's box "
        f"(w_ω = {q['w_omega']:g}) subject to one row per return within r_det: "
        f"h_i(x⁺(u)) ≥ (1 − γ) h_i(x), γ = {q['gamma']:g}, with x⁺ the model's RK4 step. "
        "The barrier is the clearance of everything the disc sweeps if the robot is stopped "
        "now (its stopping path under u = 0, from its pose to where it comes to rest, a tube "
        "around a polyline through exact points of the path), and of a steering "
        f"capsule of {q['capsule_m'][0]:g}–{q['capsule_m'][1]:g} m along the heading at rest "
        f"(length growing {q['capsule_time_s']:g} s × v), one row each per return, less "
        f"d_safe = {_fmt(q['d_safe_m'], 4)} m (robot radius plus a "
        f"{_fmt(q['margin_m'], 4)} m margin derived from the ray spacing at the range where "
        "the robot must first see an obstacle). A distance-only barrier has relative "
        "degree two (the command reaches v only through (4)); the stopping path's length "
        "moves about 0.019 m per tick and m/s of v_cmd, and the stop leaves it where it is, "
        "so the stop is always feasible. The rows are linearised at u = 0 from CasADi's "
        "Jacobian of the "
        "RK4 step and gradient of the barrier, each bound capped at what the stop achieves "
        f"and, for a row at h ≥ 0, relieved by {_fmt(q['relief_m'])} m (which the nonlinear "
        "check holds at 0); a row below zero gets no relief and may not sink. One OSQP "
        "problem per robot, updated and "
        f"warm-started, eps {q['eps']:g} with polishing, every solution post-checked "
        f"({q['check_tol']:g}); fallbacks: the slack QP (penalty {q['slack_penalty']:g}), "
        "then the stop. The derivation in full is the docstring of "
        "`toolbox/avoidance/safety_filter.py`.",
        "",
        f"- **Collisions: {collisions}** over every controller on every scenario and in the "
        f"{worlds} clutter worlds.",
        "- Goal rate in clutter with the symmetry rule → without it (strictly minimal "
        "intervention): "
        + "; ".join(
            f"{c} {_pct(mc[c]['qp']['rates']['goal'])} → "
            f"{_pct(strict[c]['qp-strict']['rates']['goal'])}"
            for c in controllers
        )
        + "; collisions without it: "
        + ", ".join(f"{c} {strict[c]['qp-strict']['counts']['collision']}" for c in controllers)
        + ".",
        f"- The rule: when the QP cut v below {rule['held_ratio']:g} v_nom, the nominal ω "
        f"becomes {rule['turn_rate_rad_s']:g} rad/s toward the side whose nearest return is "
        f"farther (kept {rule['side_memory_s']:g} s); held {rule['stuck_time_s']:g} s, it "
        f"backs off at {rule['back_off_speed_m_s']:g} m/s for {rule['back_off_time_s']:g} s. "
        "Share of clutter ticks it acted on: "
        + ", ".join(
            f"{c} {_pct(mc[c]['qp']['diagnostics']['filter']['rule_share'])}" for c in controllers
        )
        + ". It is why the filter is no longer strictly minimal-intervention on those ticks.",
        "- Without the rule, single_obstacle (the obstacle dead ahead, a symmetric approach): "
        + ", ".join(
            f"{c} {strict_runs['single_obstacle'][c]['qp-strict']['outcome']}" for c in controllers
        )
        + "; with it: "
        + ", ".join(f"{c} {runs['single_obstacle'][c]['qp']['outcome']}" for c in controllers)
        + ".",
    ]
    if "sm" in controllers:
        lines.append(
            f"- The state machine reaches the goal in {_pct(mc['sm']['qp']['rates']['goal'])} "
            "of the clutter worlds: each time the QP steers it more than its tolerance off the "
            "goal direction its TURN mode sets v = 0 and turns it back into the obstacle, "
            "where the QP holds it; the rule acts only on a forward nominal command (v_nom > 0), "
            "which TURN never gives. It stalls by design, never collides."
        )
    stalled = {c: mc[c]["qp"]["counts"]["stalled"] for c in controllers if c != "sm"}
    seeds = sorted({s for c in stalled for s in q["stalled_seeds"][c]})
    lines += [
        "- u_trap ("
        + ", ".join(f"{c} {runs['u_trap'][c]['qp']['outcome']}" for c in controllers)
        + ") is a local minimum: the goal lies behind the U's closed end, and a filter only "
        "changes the command near the robot; leaving the U needs a planner in front of it. "
        "The clutter stalls that remain ("
        + ", ".join(f"{c} {k}" for c, k in stalled.items())
        + f" of {worlds}; seeds {', '.join(map(str, seeds)) or 'none'})"
        + (
            ": over their last stall window the QP held the robot (v cut below half of v_nom) "
            f"on {_pct(q['stalled_held_share'][0])}–{_pct(q['stalled_held_share'][1])} of the "
            f"ticks while it moved at {_fmt(q['stalled_mean_speed_m_s'], 2)} m/s on average: "
            "it cycles in a pocket between obstacles (held, back off, turn, approach again), "
            "a local minimum of the same kind that the rule's short back-off does not leave."
            if q["stalled_held_share"]
            else "."
        ),
        "",
        "| controller | goal | collision | stalled | ticks: nominal / solved / backtracked / "
        "slack / stop / invalid input | commands changed | min h [m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in controllers:
        e = mc[c]["qp"]
        d = e["diagnostics"]["filter"]
        st = d["status_counts"]
        r = _row_pcts(e["counts"], OUTCOME_COLUMNS)
        lines.append(
            f"| {c} | {r['goal']} | {r['collision']} | "
            f"{r['stalled']} | {st['nominal']} / {st['solved']} / "
            f"{st['backtracked']} / {st['slack']} / {st['stop']} / {st['invalid_input']} | "
            f"{_pct(d['intervention_share'])} | "
            f"{_fmt(d['min_h_m'], 2)} |"
        )
    lines += [
        "",
        "The ticks by status: `nominal`, the controller's command kept every row and passed "
        "unchanged; `solved`, the QP's solution replaced it; `backtracked`, the solution (or, "
        "for a robot inside its margin, the nominal command) broke the nonlinear barrier, "
        "which the rows only linearise, and was scaled toward the stop until it kept every "
        "row; `slack`, the QP was infeasible and its slack version answered; `stop`, neither "
        "solved and the robot was stopped; `invalid input`, a non-finite command or state, "
        "answered by the stop.",
        "",
        "Its wall time per tick and per solve is in [timing.md](timing.md).",
        "",
        "A negative min h is a return a new scan revealed inside the capsule (the held scan "
        "saw the obstacle's flank from farther away); a row below zero gets no relief and no "
        "applied command lowers it, so h does not fall further while the robot turns away.",
        "",
        "**One tick of the filter's own post-condition** (a check of the implementation, not "
        "of the geometry: it evaluates the filter's barrier again, so the envelope's checks "
        "below judge by the true circles instead). "
        f"{inv['states']:,} states drawn next to one circle (disc "
        f"clearance up to {inv['max_clearance_m']:g} m, any heading, v and ω and nominal "
        f"command anywhere in the box), kept where every h_i ≥ 0 ({inv['drawn']:,} drawn). "
        f"After one tick under the filter's command: **{inv['violated']}** with some h_i < 0; "
        + (
            "(by status: "
            + ", ".join(f"{k} {v}" for k, v in inv["violated_by_status"].items() if v)
            + "), "
            if inv["violated"]
            else ""
        )
        + f"worst h after the tick {_fmt(inv['min_h_after_m'], 2)} m"
        + (
            f" (within the relief's floor {_fmt(q['relief_floor_m'])} m)"
            if q["relief_floor_m"] <= inv["min_h_after_m"] < 0
            else (
                f", below the relief's floor {_fmt(q['relief_floor_m'])} m: the rows are the "
                "barrier linearised in u, and the nonlinear h after the tick fell short of the "
                "linear prediction by that much (the capsule's ends move with the cosine and "
                "sine of the heading, and its length and the nearest point are clipped). It "
                f"is {_fmt(-inv['min_h_after_m'] / q['margin_m'], 2)} of the "
                f"{q['margin_m']:g} m margin"
                if inv["min_h_after_m"] < q["relief_floor_m"]
                else ""
            )
        )
        + f"; {inv['collisions']} collisions. Statuses over the states: "
        + ", ".join(f"{k} {v}" for k, v in inv["status_counts"].items())
        + ".",
        "",
        *_envelope_text(q["envelope"]),
        "",
        "![the QP's (v, ω) plane](fig_qp_plane.png)",
        "",
        "![min h over runs](fig_qp_barrier.png)",
        "",
    ]
    return lines


def _claim_numbers(claim: Any) -> dict[str, Any]:
    return {
        "states": claim.kept,
        "drawn": claim.drawn,
        "robot_draws": claim.draws,
        "collisions": claim.collisions,
        "within_1mm": claim.within_mm,
        "worst_clearance_m": claim.worst,
    }


def _falsify_numbers(worst: Any) -> dict[str, Any]:
    r = worst.worst_robot
    return {
        "evaluations": worst.evaluations,
        "feasible": worst.feasible,
        "restarts": worst.restarts,
        "worst_clearance_m": worst.worst,
        "worst_robot": {
            "k_act": r.k_act,
            "beta_lin": r.beta_lin,
            "beta_ang": r.beta_ang,
            "v_max": r.v_max,
            "omega_max": r.omega_max,
        },
        "worst_state": [float(v) for v in worst.worst_state],
    }


def _envelope_numbers(
    env: Envelope,
    checks: tuple[Any, Any, Any],
    families: Any,
    beyond: Envelope,
    beyond_checks: tuple[Any, Any],
) -> dict[str, Any]:
    """The checks of the ``qp`` filter's envelope against the true geometry, and beyond it."""
    claim, loop, worst = checks
    return {
        "ranges": {
            name: list(getattr(env, name))
            for name in ("v_max", "omega_max", "k_act", "beta_lin", "beta_ang")
        },
        "claim": _claim_numbers(claim),
        "closed_loop": {
            "states": loop.states,
            "robots": loop.robots,
            "robot_draws": loop.draws,
            "collisions": loop.collisions,
            "worst_clearance_m": loop.worst,
            "start_h_negative": loop.start_h_negative,
            "inside_margin": loop.inside,
            "inside_sink_m": loop.sink,
            "by_command": loop.by_command,
        },
        "falsification": _falsify_numbers(worst),
        "beyond": {
            "k_act": list(beyond.k_act),
            "claim": _claim_numbers(beyond_checks[0]),
            "falsification": _falsify_numbers(beyond_checks[1]),
        },
        "families": families["families"],
        "families_seeds": families["seeds"],
        "families_worlds": families["n_worlds"],
    }


#: A robot inside its margin "came no nearer" its surface to this [m]: the recovery rule's
#: round-off (_NONLINEAR_TOL per tick, 75 ticks) with room to spare.
_SINK_TOL = 1e-6


def _envelope_text(e: dict[str, Any]) -> list[str]:
    """The envelope checks, from the numbers alone."""
    c, loop, f = e["claim"], e["closed_loop"], e["falsification"]
    total = c["collisions"] + loop["collisions"] + int(f["worst_clearance_m"] < 0)
    fams = ", ".join(
        f"{name} {v['collisions']} of {v['robots']}" for name, v in loop["by_command"].items()
    )
    r = f["worst_robot"]
    g = e["ranges"]
    span = (
        f"v_max {g['v_max'][0]:g}–{g['v_max'][1]:g} m/s, ω_max {g['omega_max'][0]:g}–"
        f"{g['omega_max'][1]:g} rad/s, k_act {g['k_act'][0]:g}–{g['k_act'][1]:g} 1/s, β_lin "
        f"{g['beta_lin'][0]:g}–{g['beta_lin'][1]:g} and β_ang {g['beta_ang'][0]:g}–"
        f"{g['beta_ang'][1]:g} 1/s"
    )
    b = e["beyond"]
    bc, bf = b["claim"], b["falsification"]
    b_total = bc["collisions"] + int(bf["worst_clearance_m"] < 0)
    return [
        "**The envelope, checked against the true geometry.** Robots are drawn across the "
        f"envelope ({span}; `toolbox/avoidance/envelope.py`), with 1–5 circles no smaller "
        "than the envelope's smallest obstacle for that robot; no barrier is evaluated to "
        "judge.",
        "",
        f"- *The claim*: {c['states']:,} states with every h_i ≥ 0 ({c['drawn']:,} drawn, "
        f"{c['robot_draws']} robot draws), each rolled under the stop with the RK4 step until "
        f"at rest: **{c['collisions']}** collisions of the disc with a true circle; smallest "
        f"true clearance {_fmt(c['worst_clearance_m'] * 1000, 2)} mm "
        f"({c['within_1mm']} states within 1 mm).",
        f"- *The closed loop*: {loop['robots']:,} robots for 1.5 s ({loop['states']:,} "
        "robot-ticks), scans at 10 Hz and held between, adversarial nominal commands, "
        f"{loop['start_h_negative']} started with some h_i < 0: **{loop['collisions']}** "
        f"collisions ({fams}); smallest true clearance "
        f"{_fmt(loop['worst_clearance_m'] * 1000, 2)} mm. Of the "
        f"{loop['inside_margin']} started at rest inside their margin (a return nearer "
        "than R + margin), "
        + (
            f"none came nearer the surface it started at (to {_SINK_TOL * 1e6:g} µm)."
            if loop["inside_sink_m"] <= _SINK_TOL
            else "the most one came nearer the surface it started at is "
            f"{_fmt(loop['inside_sink_m'] * 1000, 3)} mm: rows below zero never sink, but "
            "a later scan, its rays turned with the robot, can show the nearest return "
            "outside the margin, where its row may fall to 0."
        ),
        f"- *A falsification search* ({f['restarts']} restarts of an evolution strategy, "
        f"{f['evaluations']:,} cases, {f['feasible']:,} with every h_i ≥ 0) maximising the "
        "penetration under the stop over the robot, the state and the circles: the worst "
        f"true clearance it found is {_fmt(f['worst_clearance_m'] * 1000, 2)} mm (k_act "
        f"{_fmt(r['k_act'], 2)} 1/s, β {_fmt(r['beta_lin'], 2)} / {_fmt(r['beta_ang'], 2)} "
        f"1/s, v_max {_fmt(r['v_max'], 2)} m/s, ω_max {_fmt(r['omega_max'], 2)} rad/s).",
        "",
        (
            "No check found a collision."
            if total == 0
            else f"The checks found {total} collisions: the envelope as stated does not hold."
        ),
        "",
        f"*Beyond the envelope*, with k_act {b['k_act'][0]:g}–{b['k_act'][1]:g} 1/s (the rest "
        f"as above; checked, not claimed), the claim's check over {bc['states']:,} states finds "
        f"**{bc['collisions']}** collisions (smallest true clearance "
        f"{_fmt(bc['worst_clearance_m'] * 1000, 2)} mm) and the falsification search's worst "
        f"case is {_fmt(bf['worst_clearance_m'] * 1000, 2)} mm (k_act "
        f"{_fmt(bf['worst_robot']['k_act'], 2)} 1/s, v_max "
        f"{_fmt(bf['worst_robot']['v_max'], 2)} m/s)"
        + (
            ": so slow an actuator stops over metres at speed, farther than the envelope's "
            "checks reach, which is why the envelope starts at "
            f"k_act {g['k_act'][0]:g} 1/s."
            if b_total
            else ": none there either. The shadows' rows keep a long curled stop out of what "
            "the scan does not show; the guarantee is still claimed only where the checks run "
            "on every draw."
        ),
        "",
        *_families_text(e),
    ]


#: What each row of the envelope's table is.
_FAMILY_TEXT = {
    "fast": "v_max 2 m/s, ω_max 4 rad/s",
    "slow_actuator": "k_act 2 1/s",
    "slowest_actuator": "k_act 1 1/s (the envelope's edge)",
    "thin_poles": "circles of radius 0.03–0.08 m",
    "dense": "36 circles (3× SPEC's clutter), gaps 0.42 m",
    "close_start": "an extra circle 5–20 mm from the start disc, 15–60° off the heading",
}


def _families_text(e: dict[str, Any]) -> list[str]:
    """The envelope's table: closed-loop runs at its edges, from the numbers alone."""
    fam = e["families"]
    seeds = e["families_seeds"]
    lines = [
        f"**At the envelope's edges.** {e['families_worlds']} clutter worlds per row (seeds "
        f"{seeds[0]:,}–{seeds[1]:,}, none of the Monte-Carlo's), the `qp` filter written for "
        "the row's robot; each fault at the fault table's severest level, the filter told "
        "the scan's age where it is delayed (`QPParams.sight_time`).",
        "",
        "| family | what | controller | collisions | goal | stalled | timeout "
        "| smallest clearance [m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, per in fam.items():
        what = _FAMILY_TEXT.get(name, name.removeprefix("fault_") + " at its severest")
        for c, r in per.items():
            lines.append(
                f"| {name} | {what} | {c} | {r['collisions']} of {r['worlds']} | "
                f"{_pct(r['goal_rate'])} | {r['stalled']} | {r['timeout']} | "
                f"{_fmt(r['min_clearance_m'], 3)} |"
            )
    hits = sum(r["collisions"] for per in fam.values() for r in per.values())
    blind = [n for n, per in fam.items() if all(r["goal_rate"] == 0 for r in per.values())]
    lines += [
        "",
        f"Collisions over the table: **{hits}**."
        + (
            " Rows where no run reached the goal ("
            + ", ".join(blind)
            + "): the filter stops where its sensor cannot be trusted, which is safe and "
            "goes nowhere."
            if blind
            else ""
        ),
    ]
    return lines


def _fault_text(f: dict[str, Any], setup: dict[str, Any]) -> list[str]:
    """The fault table and what it says, from the numbers alone."""
    filters, runs = f["filters"], f["runs_per_filter"]
    table = f["table"]
    hits = f["collisions"]
    others = [x for x in filters if x != "qp"]
    cells = [(kind, sev) for kind in table if kind != "healthy" for sev in table[kind]]
    worst: dict[str, tuple[str, str]] = {}
    for x in others:
        worst[x] = max(cells, key=lambda ks: int(table[ks[0]][ks[1]][x]["collision"]))
    qp = f["qp"]
    qp_line = (
        f"`qp` collided in none of its {runs} runs"
        if hits.get("qp", 0) == 0
        else f"`qp` collided in {hits['qp']} of its {runs} runs"
    )
    lines = [
        "## Sensor faults (SPEC §8)",
        "",
        f"Every filter that reads scans, with `{f['controller']}`, on {f['worlds']} seeded "
        f"`clutter` worlds (seeds {f['seeds'][0]}–{f['seeds'][1]}), healthy and under each "
        "fault of SPEC §8 at three severities: a share of rays that drop out (they read "
        "`range_max`, flagged as no return: a lie no filter can detect), read NaN, or read a "
        f"spurious range up to {_fmt(f['spurious_range_m'])} m; a scan that freezes at a time "
        "(earlier is worse); scans delayed by whole scan periods; Gaussian range noise σ. "
        "The faults are drawn per ray and scan from each world's seed, the same for every "
        "filter. A cell reads goal/collision/stalled/timeout/diverged runs, then the smallest "
        "clearance over the runs in cm (negative: a collision).",
        "",
        "How the filters read a lying sensor: a NaN, infinite or out-of-limits range is a "
        f"return at `range_min` = {_fmt(f['range_min_m'])} m (never free space), so the "
        "emergency stop holds wherever one lies in the direction of travel (in `qp`, which "
        "has no emergency stop, an untrusted ray ahead zeroes forward speed); a scan older "
        f"than {_fmt(f['max_scan_age_s'])} s stops the robot (a frozen scan, a delay of "
        f"{f['stale_delay_periods']} periods). `qp` holds the trusted returns of its last "
        f"{qp['held_scans']} scans as world points, keeps a point older than them until a "
        "scan shows free space beyond it or the surface again (a dropped ray is no evidence), "
        f"and widens its margin by {_fmt(qp['noise_margin'])} σ of the sensor's declared "
        "noise.",
        "",
        format_fault_table(table, filters),
        f"{qp_line} (every fault, every severity); its smallest clearance was "
        f"{_fmt(100 * qp['min_clearance_m'])} cm. Collisions over the {runs} runs of each "
        "other filter: "
        + "; ".join(
            f"{x} {hits[x]} (most under {worst[x][0]} {worst[x][1]}: "
            f"{table[worst[x][0]][worst[x][1]][x]['collision']} of {f['worlds']})"
            if hits[x]
            else f"{x} 0"
            for x in others
        )
        + ". Where a fault blinds the sensor (most rays NaN, frozen early, delayed past the "
        "age limit) every filter stops the robot, and the runs end `stalled` or at the time "
        "limit instead of in a collision.",
        "",
        *_blind_lines(f),
    ]
    return lines


def _blind_lines(f: dict[str, Any]) -> list[str]:
    """The blind sensor: every ray dropped out, which reads as free space."""
    b, worlds = f["blind"], f["worlds"]
    cells = b["cells"]
    hit = {x: int(cells[x]["collision"]) for x in f["filters"]}
    if not any(hit.values()):
        verdict = "no filter collides."
    elif all(hit.values()):
        verdict = (
            "every filter drives into an obstacle in some of them: a dropped ray reads as "
            "nothing within `range_max`, as on a real LiDAR that gets no echo, and no filter "
            "can tell a sensor that sees nothing from an open field. The guarantee of `qp` "
            "holds only while the scans show the obstacles (the envelope's faults stop at "
            "the table's severities)."
        )
    else:
        verdict = "collisions in " + _and([x for x in f["filters"] if hit[x]]) + "."
    return [
        f"**A blind sensor** (dropout {b['dropout']:g}: every ray drops out, from the start), "
        f"on the same {worlds} worlds, collisions per filter: "
        + ", ".join(f"{x} {hit[x]} of {worlds}" for x in f["filters"])
        + f"; {verdict}",
        "",
    ]


def _fault_numbers(t: FaultTable, lidar: LidarParams, sim: SimParams) -> dict[str, Any]:
    """The fault table's numbers, with what its text quotes."""
    table = t.numbers()
    qp_cells = [cells["qp"] for by_sev in table.values() for cells in by_sev.values()]
    q = QPParams()
    return {
        "controller": t.controller,
        "filters": list(t.filters),
        "worlds": len(t.worlds),
        "seeds": [FAULT_SEEDS[0], FAULT_SEEDS[-1]],
        "runs_per_filter": len(t.worlds) * sum(len(v) for v in table.values()),
        "table": table,
        "collisions": {f: t.collisions(f) for f in t.filters},
        "spurious_range_m": FaultParams().spurious_range,
        "range_min_m": lidar.range_min,
        "max_scan_age_s": sim.max_scan_age,
        "stale_delay_periods": math.ceil(sim.max_scan_age * lidar.rate),
        "qp": {
            "held_scans": q.held_scans,
            "noise_margin": q.noise_margin,
            "min_clearance_m": min(c["min_clearance_m"] for c in qp_cells)
            if "qp" in t.filters
            else math.inf,
        },
    }


def _text(n: dict[str, Any], filters: list[str], controllers: list[str]) -> str:
    setup, runs, mc, win = n["setup"], n["scenarios"], n["monte_carlo"], n["winners"]
    by_design = setup["stall_check_skips_sm"]
    stall, var = n["stall_check"], n["variants"]
    zones = setup["zones"]
    avoiding = [f for f in filters if f != "none"]
    lines = [
        "# Obstacle avoidance: every controller beside every filter",
        "",
        "Generated by `arbiter report compare` (driver `analysis/compare.py`). Every number below",
        "is in `numbers.json`. Wall-clock times (the compute time per tick) depend on the machine",
        "and stand apart in [timing.md](timing.md), which `--check` does not compare.",
        "",
        f"**What was run.** The {len(controllers)} controllers ({_and(controllers)}, SPEC "
        f"default gains) with every filter of the registry ({_and(filters)}; SPEC §4 defaults: "
        f"r_det = {zones['r_det']:g} m, r_warn = {zones['r_warn']:g} m, r_crit = "
        f"{zones['r_crit']:g} m, emergency stop within ±{setup['stop_half_angle_deg']:g}°), "
        f"on the {len(setup['scenarios'])} shipped scenarios (`clutter` is its seed-0 world, "
        f"`clutter-0`), on one probe (`{PROBE}`: the "
        f"U-trap started at x = {setup['probe_start'][0]:g} m instead of 0, closer to the "
        f"mouth of the U, whose arms begin at x = {_fmt(setup['u_trap_arms_start_x_m'])} m) and on "
        f"{setup['mc_worlds']} seeded `clutter` worlds (seeds {setup['mc_seeds'][0]}–"
        f"{setup['mc_seeds'][1]}) per combination, each combination stepped as one batch. A run "
        "ends at the goal, in a collision, `stalled` (less than "
        f"{setup['stall_progress_m']:g} m, and less than {_pct(setup['stall_fraction'])} of the "
        f"distance left, closer to the goal over {setup['stall_window_s']:g} s) or at its time "
        "limit (`timeout`).",
        "",
        "**Pipeline.** controller → clamp → filter → clamp → RK4. SPEC §2 clamps every "
        "controller output and SPEC §7 clamps after the filter; the simulator does both "
        "(`SimParams.clamp_before_filter`). Without the first a filter scales the raw command: "
        "P asks for "
        f"{setup['p_kp_lin']:g} m/s per metre to the goal, {_fmt(setup['p_raw_command_6m'])} "
        f"m/s at 6 m, and a speed factor only slows the robot once it falls below "
        f"{_fmt(setup['p_factor_that_bites_6m'], 2)} (v_max over that command). The variant "
        "below shows what that costs.",
        "",
        "## Verdict",
        "",
    ]
    best_mc = max(
        ((mc[c][f]["rates"]["goal"], c, f) for c in controllers for f in filters),
        key=lambda t: t[0],
    )
    rate, bc, bf = best_mc
    ci = mc[bc][bf]["success_ci95"]
    # A combination is safe when none of its runs collided, in clutter and on every world.
    safe = [
        f"{c}/{f}"
        for c in controllers
        for f in avoiding
        if mc[c][f]["counts"]["collision"] == 0
        and all(runs[w][c][f]["outcome"] != "collision" for w in runs)
    ]
    # Safe *and* useful: never collides and reaches the goal in most clutter worlds.
    useful = [x for x in safe if mc[x.split("/")[0]][x.split("/")[1]]["rates"]["goal"] >= 0.95]
    seed_useful = [x for x in useful if x.split("/")[1] in SEED_FILTERS]
    lines += [
        (
            f"- **Never collide (in {setup['mc_worlds']} clutter worlds and on every "
            f"scenario):** {_and(safe)}."
            if safe
            else "- **No combination is safe.**"
        ),
        (
            f"- **Never collide and reach the goal in at least 95 % of the clutter worlds:** "
            f"{_and(useful)}"
            + (
                "; none with a filter of SPEC's own (pf, dwa, vfh): where they do not "
                "collide they stall."
                if not seed_useful
                else "."
            )
            if useful
            else "- No combination both avoids every collision and reaches the goal in 95 % of "
            "the clutter worlds."
        ),
        f"- In the {setup['mc_worlds']} "
        f"clutter worlds (always solvable) the best, {bc}/{bf}, reaches the goal in "
        f"{_pct(rate)} (95 % CI {_pct(ci[0])}–{_pct(ci[1])}) and collides in "
        f"{_pct(mc[bc][bf]['rates']['collision'])}. Without a filter the goal rates are "
        + ", ".join(f"{c} {_pct(mc[c]['none']['rates']['goal'])}" for c in controllers)
        + (
            ": the goal lies straight ahead, so every controller drives the same straight line "
            "and arrives only in the worlds where that line is free."
            if len({mc[c]["none"]["rates"]["goal"] for c in controllers}) == 1
            else "."
        ),
    ]

    def best_controllers(f: str) -> str:
        # The best by goal count, and every controller whose rate lies inside the best's
        # 95 % (Wilson) interval: the batch cannot tell those apart, so they are named
        # together, with their counts.
        goals = {c: int(mc[c][f]["counts"]["goal"]) for c in controllers}
        top = max(goals, key=lambda c: goals[c])
        low = float(mc[top][f]["success_ci95"][0])
        near = [c for c in controllers if float(mc[c][f]["rates"]["goal"]) >= low]
        worlds = int(mc[top][f]["n"])
        if len(near) == 1:
            return f"{top} ({_pct(mc[top][f]['rates']['goal'])}, {goals[top]} of {worlds})"
        if len({goals[c] for c in near}) == 1:
            rate = _pct(mc[top][f]["rates"]["goal"])
            return f"{_and(near)} tie ({rate}, {goals[top]} of {worlds} each)"
        counts = _and([str(goals[c]) for c in near])
        return f"{_and(near)}, not told apart ({counts} of {worlds})"

    lines.append(
        "- Best controller per filter in clutter (goal count; controllers inside the best's 95 % "
        "interval are named together): "
        + "; ".join(f"{f}: {best_controllers(f)}" for f in avoiding)
        + "."
    )
    lines.append("- Per scenario, the fastest combination that reaches the goal:")
    lines.append("")
    lines.append("| scenario | combinations at the goal | fastest | time [s] | min clearance [m] |")
    lines.append("|---|---|---|---|---|")
    for w, e in win.items():
        lines.append(
            f"| {w} | {e['goal_count']} of {e['combinations']} | {_fmt(e['fastest'])} | "
            f"{_fmt(e['fastest_time_s'], 4)} | {_fmt(e['fastest_clearance_m'], 2)} |"
        )
    quiet = [w for w, e in win.items() if e["filters_never_acted"]]
    blocked = [w for w, e in win.items() if not e["without_filter"]]
    unaided = [w for w, e in win.items() if e["without_filter"] and not e["with_filter"]]
    lines += [
        "",
        f"Where nothing is in the way ({_and(quiet)}) no filter ever changes a command, and "
        "every combination arrives exactly as its controller does alone. Where no controller "
        f"arrives without a filter ({_and(blocked)}), the combinations that do arrive are: "
        + "; ".join(f"{w}: {_and(win[w]['with_filter'])}" for w in blocked)
        + ".",
    ]
    if unaided:
        lines.append(
            f"In {_and(unaided)} only the unfiltered controllers arrive: the straight line "
            "threads the gap in the wall, while every filter sees the wall within r_det and turns "
            "away from it, or stops in the gap."
        )
    lines += [
        "",
        "## Why the filters fail",
        "",
        "### The emergency stop is too short and looks only ahead",
        "",
    ]
    lines += [
        f"The stop trips at r_crit = {zones['r_crit']:g} m from the sensor, which leaves "
        f"{_fmt(setup['stop_margin_m'])} m between the robot disc (radius "
        f"{setup['robot_radius_m']:g} m) and the obstacle. From v_max the actuator of SPEC (4) "
        f"rolls {_fmt(setup['braking_distance_m'])} m after the command drops to zero (the "
        f"model's own RK4 step), and the scan it acts on may be up to "
        f"{_fmt(setup['scan_latency_distance_m'])} m of travel old: the stop can prevent a "
        f"collision only below about {_fmt(setup['stop_safe_speed_m_s'])} m/s. And it looks "
        f"only within ±{setup['stop_half_angle_deg']:g}°: a disc of radius R driving straight "
        "sweeps a corridor of half-width R, and every point of that corridor nearer than "
        f"R / sin {setup['stop_half_angle_deg']:g}° = {_fmt(setup['corridor_outside_cone_m'])} m "
        "lies outside the cone. The collisions in clutter show both:",
        "",
        "| controller | filter | collisions | median impact speed [m/s] | obstacle outside the "
        "stop cone |",
        "|---|---|---|---|---|",
    ]
    for c in controllers:
        for f in avoiding:
            d = mc[c][f]["diagnostics"]
            if d["collisions"]:
                share = d["impact_outside_stop_cone_share"]
                lines.append(
                    f"| {c} | {f} | {d['collisions']} | {_fmt(d['impact_speed_median_m_s'])} | "
                    f"{_pct(share)} |"
                )
    lines += [
        "",
        f"Over these runs {_pct(n['collision_totals']['outside_share'])} of the "
        f"{n['collision_totals']['collisions']} collisions are with an obstacle outside the "
        "cone: flank contacts at speed. DWA scales the speed only by the front sector's range "
        f"and VFH only by the constant {setup['vfh_speed_factor']:g}, so a robot passing an "
        "obstacle off its bow keeps its speed while the controller cuts the corner back "
        "toward the goal.",
        "",
        "### Potential field: a local minimum where the robot cannot move",
        "",
    ]
    pf = "pf"
    if pf in filters:
        d_pf = {c: mc[c][pf]["diagnostics"] for c in controllers}
        lines += [
            "SPEC's field does not push the robot: the repulsion only steers "
            "(ω_safe = ω_cmd + k_steer angle(F_rep)) and the speed factor "
            "clip((r_min − r_crit)/(r_warn − r_crit), 0, 1) uses the nearest return in any "
            "direction. Once anything, even behind the robot, is within r_crit the robot cannot "
            "drive at all, and it comes to rest where the controller's turn toward the goal and "
            "the repulsive steering cancel: the field's local minimum.",
            "",
            f"- u_trap as shipped: {_outcomes_of(runs, 'u_trap', pf)}."
            + (
                f" The field sees the arms of the U from {zones['r_det']:g} m, before the "
                "robot enters; their symmetric push points straight back (angle(F_rep) = −π, "
                "our tie decision), turns the robot hard right, and it skirts the outside of "
                "the U instead of entering it."
                if any(runs["u_trap"][c][pf]["outcome"] == "goal" for c in controllers)
                else ""
            ),
            f"- {PROBE} (started with the U already within r_det): "
            f"{_outcomes_of(runs, PROBE, pf)}.",
        ]
        near_goal = [
            c for c in controllers if c != "sm" and runs["slalom"][c][pf]["outcome"] != "goal"
        ]
        if near_goal:
            lines.append(
                f"- slalom: {_outcomes_of(runs, 'slalom', pf)}. Its goal is "
                f"{_fmt(setup['goal_to_surface_m']['slalom'])} m from the last circle's surface, "
                "inside r_det, so near the goal the steering term k_steer angle(F_rep), up to "
                f"{_fmt(setup['pf_max_steer_rad_s'])} rad/s whatever the force's size, cancels "
                "the controller's turn toward the goal, which the clamp holds at "
                f"{setup['omega_max_rad_s']:g} rad/s: {_and(near_goal)} drive past the goal "
                "and away."
            )
        lines += [
            f"- clutter: stalled in {_rate_list(mc, pf, 'stalled')} of the worlds; of the "
            "stalled runs, the share that ended with the speed factor at 0 (inside r_crit): "
            + ", ".join(
                f"{c} {_pct(d['stalled_speed_factor_zero_share'])}"
                for c, d in d_pf.items()
                if d["stalled_speed_factor_zero_share"] is not None
            )
            + "; median |ω| applied on their last tick: "
            + ", ".join(
                f"{c} {_fmt(d['stalled_final_abs_omega_median_rad_s'])} rad/s"
                for c, d in d_pf.items()
                if d["stalled_final_abs_omega_median_rad_s"] is not None
            )
            + f". A gap narrower than 2 r_crit = {2 * zones['r_crit']:g} m is closed to it: in "
            f"these worlds {_pct(setup['mc_circles_with_closed_gap_share'])} of the circles "
            "have a neighbour that close (surface to surface).",
            "",
        ]
    if "dwa" in filters:
        d_dwa = {c: mc[c]["dwa"]["diagnostics"] for c in controllers}
        lines += [
            "### DWA: the dead end",
            "",
            "(14)-(15) turn toward the side sector with the larger minimum range while the front "
            f"is within r_det, with a turn rate of {setup['dwa_k_turn']:g} / r_front. Inside the "
            "U both sides are "
            "walls: the robot turns toward one, the front closes, the other side is now the "
            "freer one, and it turns back. It never turns round, because nothing in the rule "
            "points backwards.",
            "",
            f"- u_trap: {_outcomes_of(runs, 'u_trap', 'dwa')}; {PROBE}: "
            f"{_outcomes_of(runs, PROBE, 'dwa')}.",
            "- clutter: median left-right reversals of the turn term in the stalled runs: "
            + ", ".join(
                f"{c} {_fmt(d['stalled_side_reversals_median'])}"
                for c, d in d_dwa.items()
                if d["stalled_side_reversals_median"] is not None
            )
            + f"; stalled in {_rate_list(mc, 'dwa', 'stalled')} of the worlds.",
            "",
        ]
    if "vfh" in filters:
        d_vfh = {c: mc[c]["vfh"]["diagnostics"] for c in controllers}
        nearest = var["vfh_nearest"]["monte_carlo"]
        lines += [
            "### VFH: the widest gap is behind the robot",
            "",
            "With one obstacle ahead, the free bins run all the way round the back: the widest "
            "gap is centred near ±180°, and (17) turns the robot away from its goal at "
            f"{setup['vfh_k_gap']:g} θ_gap ≈ {_fmt(setup['vfh_turn_rate_behind_rad_s'], 2)} "
            f"rad/s (clamped to {setup['omega_max_rad_s']:g}). As soon as the front bins clear, "
            "the command passes again and the controller turns back; the robot zig-zags at "
            f"{setup['vfh_speed_factor']:g} v_cmd, with no slow-down near obstacles, into "
            "whatever is beside it.",
            "",
            "- Median share of VFH's active ticks whose chosen gap pointed more than "
            f"{setup['gap_away_threshold_deg']:g}° from "
            "the target, in clutter: "
            + ", ".join(
                f"{c} {_pct(d['gap_away_share_median'])}"
                for c, d in d_vfh.items()
                if d["gap_away_share_median"] is not None
            )
            + ".",
            f"- u_trap: {_outcomes_of(runs, 'u_trap', 'vfh')}; single_obstacle: "
            f"{_outcomes_of(runs, 'single_obstacle', 'vfh')}.",
            "- The VFH+-style rule SPEC offers as a parameter (`gap_rule = "
            '"nearest_to_target"`), goal rate in clutter with the widest gap → the nearest: '
            + "; ".join(
                f"{c} {_pct(mc[c]['vfh']['rates']['goal'])} → "
                f"{_pct(nearest[c]['vfh-nearest']['rates']['goal'])}"
                for c in controllers
            )
            + "; collision rate "
            + "; ".join(
                f"{c} {_pct(mc[c]['vfh']['rates']['collision'])} → "
                f"{_pct(nearest[c]['vfh-nearest']['rates']['collision'])}"
                for c in controllers
            )
            + ". Steering toward the goal's side of the obstacle fixes the turn-away, not the "
            "missing slow-down.",
            "",
        ]
    if "sm" in controllers:
        lines += [
            "### The state machine vetoes every detour",
            "",
            f"Its TURN mode sets v = 0 whenever |α| > {setup['sm_tol_rad']:g} rad, so a filter "
            f"that steers the robot more than {setup['sm_tol_deg']:.0f}° off the goal "
            "direction stops it, the machine turns it back, the filter steers it off again: in "
            "clutter sm is stalled in "
            + "; ".join(f"{f} {_pct(mc['sm'][f]['rates']['stalled'])}" for f in avoiding)
            + " of the worlds.",
            "",
        ]
    if "qp" in filters:
        lines += _qp_text(n, controllers)
    if "dwa_classic" in filters:
        lines += _dwa_classic_text(n, controllers)
    raw = var["raw_command"]["monte_carlo"]
    lines += [
        "## Variant: filters fed the raw controller output",
        "",
        "The ablation `SimParams(clamp_before_filter=False)` (the clamp only after the filter, "
        f"as SPEC §7's diagram alone would have it), in the same {setup['mc_worlds']} worlds; "
        "goal / collision / stalled with the first clamp → without it:",
        "",
        "| controller | filter | with the first clamp | raw command |",
        "|---|---|---|---|",
    ]
    for c in controllers:
        for f in raw[c]:
            a, b = mc[c][f]["counts"], raw[c][f]["counts"]
            lines.append(f"| {c} | {f} | {_triple(a)} | {_triple(b)} |")
    lines += [
        "",
        "Fed the raw command, the potential field collides in "
        + ", ".join(f"{c} {_pct(raw[c]['pf']['rates']['collision'])}" for c in controllers)
        + " of the worlds instead of "
        + ", ".join(f"{c} {_pct(mc[c]['pf']['rates']['collision'])}" for c in controllers)
        + ": its speed factor multiplies a command of several m/s and the robot stays at the "
        "clamp until it is almost within r_crit."
        if "pf" in avoiding
        else "",
        "",
        "## Stall detection",
        "",
        "Every stalled run was run again with stall detection off (the window longer than any "
        "time limit): what it would have become instead"
        + (
            f" (the state machine's with {_and(by_design)} excepted: it stalls there by "
            "design, above)"
            if by_design
            else ""
        )
        + ".",
        "",
        "| where | controller | filter | stalled | at (median) [s] | goal / collision / "
        "timeout without the rule | ended (median) [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for where, per in stall.items():
        for c, fs in per.items():
            for f, e in fs.items():
                if not e["stalled"]:
                    continue
                w = e["without_stall_detection"]
                lines.append(
                    f"| {where} | {c} | {f} | {e['stalled']} | "
                    f"{_fmt(e['stalled_at_median_s'])} | {w['goal']} / {w['collision']} / "
                    f"{w['timeout']} | {_fmt(e['ended_without_median_s'])} |"
                )
    totals = n["stall_totals"]
    lines += [
        "",
        f"Of {totals['stalled_runs']} stalled runs, {totals['timeout']} would have run into the "
        f"time limit, {totals['collision']} would have collided later and {totals['goal']} "
        "would have reached the goal late: the rule ends runs that are stuck, typically long "
        "before their time limit, and "
        + ("rarely" if totals["goal"] <= 0.05 * max(totals["stalled_runs"], 1) else "not always")
        + " one that would still have arrived.",
        "",
        *_fault_text(n["faults"], setup),
        "## Monte Carlo: clutter worlds",
        "",
        "Rates over the worlds; medians [interquartile range] over the runs that reached the "
        "goal (time, path / line) or over all runs (the rest). `filtered` is the share of "
        "ticks in which the filter changed the command.",
        "",
        *_mc_table(mc),
        "",
        "![outcome rates](fig_monte_carlo.png)",
        "",
        "## Filter internals",
        "",
        "VFH on single_obstacle (pid): the histogram over time, the chosen gap (red) and the "
        "target direction (blue); the potential field on the probe (pid): its force and "
        "where the speed factor is 0; DWA on u_trap (pid): the sector ranges and the side "
        "its turn term chose.",
        "",
        "![filter internals](fig_internals.png)",
        "",
        "## Scenario tables",
        "",
        "`time` is the end of the run (the goal, the collision, the stall or the time limit); "
        "`path / line` the path length over the straight line from start to goal; jerk and "
        f"dω/dt are finite differences of the logged v and ω at dt = {DT:g} s; effort is "
        "∫ (v_L² + v_R²)/2 dt of the applied wheel-speed commands; `filtered` the share of "
        "ticks in which the filter changed the command. Each figure: controllers as rows, "
        "filters as columns, with the zones drawn around the robot's final position.",
        "",
    ]
    for w, per in runs.items():
        lines += [f"### {w}", "", *_scenario_table(w, per), "", f"![{w}](fig_grid_{w}.png)", ""]
    lines += [
        "## Compute time",
        "",
        "Wall time per tick and robot of every combination, and the safety filter's solve "
        "times: [timing.md](timing.md).",
        "",
        "Regenerate with `arbiter report compare`; check with `arbiter report compare --check`; "
        "any subset from the command line with `arbiter compare --controllers pid,pp "
        "--filters vfh,dwa --scenario clutter --seeds 100`.",
        "",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ build


def _replays(
    worlds: list[Scenario],
    table: Comparison,
    controllers: list[str],
    filters: list[str],
    zones: ZoneParams,
) -> dict[str, Replay]:
    """Replays of the table's runs: per world, PID beside every filter, every controller on qp.

    The table's runs do not record their scans; these combinations run again with them (the
    same runs: the scans are only logged), and a run whose outcome differs from the table's
    is an error, not a replay.
    """
    sim = SimParams(record_scans=True)
    by_filter = compare(worlds, [REPLAY_CONTROLLER], filters, sim=sim)
    by_controller = compare(worlds, controllers, [REPLAY_FILTER], sim=sim)
    replays: dict[str, Replay] = {}
    for i, w in enumerate(table.scenarios):
        for kind, rerun, pairs in (
            ("filters", by_filter, [(REPLAY_CONTROLLER, f) for f in filters]),
            ("controllers", by_controller, [(c, REPLAY_FILTER) for c in controllers]),
        ):
            runs = [rerun.results[pair].robot(i) for pair in pairs]
            for (c, f), run in zip(pairs, runs, strict=True):
                if run.outcome[0] != table.metrics[(c, f)]["outcome"][i]:
                    raise RuntimeError(f"the replay of {c}/{f} on {w} is not the table's run")
            caption = (
                f"{w}: {REPLAY_CONTROLLER} under every filter"
                if kind == "filters"
                else f"{w}: every controller under {REPLAY_FILTER}"
            )
            replays[f"replay_{w}_{kind}.html"] = Replay(
                caption,
                replay_html(
                    runs,
                    path=worlds[i].path,
                    zones=zones,
                    labels=[f"{c}/{f}" for c, f in pairs],
                    title=caption,
                ),
            )
    return replays


def build(args: argparse.Namespace) -> Report:
    """Compute the comparison report."""
    robot, lidar, zones, sim = RobotParams(), LidarParams(), ZoneParams(), SimParams()
    controllers, filters = list(REPORT_CONTROLLERS), list(FILTERS)
    # The worlds of circles: SPEC §9's new worlds join the report after its rewrite.
    shipped = [load_scenario(name) for name in scenario_names(circles_only=True)]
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

    table = compare(worlds, controllers, filters, extra=_extra, progress=progress, workers=WORKERS)
    mc = monte_carlo(SEEDS, controllers, filters, extra=_extra, progress=progress, workers=WORKERS)
    nearest_table = compare(worlds, controllers, nearest, keep_results=False, progress=progress)
    nearest_mc = monte_carlo(SEEDS, controllers, nearest, progress=progress, workers=WORKERS)
    strict_table = compare(
        worlds, controllers, strict, keep_results=False, extra=_extra, progress=progress
    )
    strict_mc = monte_carlo(
        SEEDS, controllers, strict, extra=_extra, progress=progress, workers=WORKERS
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
    invariance = invariance_check(INVARIANCE_STATES, max_clearance=0.5)
    env, beyond = Envelope(), Envelope(k_act=BEYOND_K_ACT)
    envelope = _envelope_numbers(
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
    runs = _run_numbers(table)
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
            f"{c}/{f}": _diagnostics(table.extras[(c, f)]) for c in controllers for f in avoiding
        },
        "monte_carlo": _mc_numbers(mc),
        "variants": {
            "vfh_nearest": {
                "scenarios": {
                    w: {c: nearest_table.run(c, "vfh-nearest", w)["outcome"] for c in controllers}
                    for w in nearest_table.scenarios
                },
                "monte_carlo": _mc_numbers(nearest_mc),
            },
            "raw_command": {"monte_carlo": _mc_numbers(raw_mc)},
            "dwa_classic_textbook": {
                "scenarios": {
                    w: {f: textbook_table.run("pid", f, w)["outcome"] for f in textbook}
                    for w in textbook_table.scenarios
                },
                "monte_carlo": _mc_numbers(textbook_mc)["pid"],
            },
            "qp_strict": {
                "scenarios": _run_numbers(strict_table),
                "monte_carlo": _mc_numbers(strict_mc),
            },
        },
        "qp": {
            **_qp_numbers(QPParams(), invariance),
            "envelope": envelope,
            **_qp_stalls(mc, [c for c in controllers if c != "sm"]),
            "stalled_seeds": {
                c: [SEEDS[i] for i in np.flatnonzero(mc.metrics[(c, "qp")]["outcome"] == "stalled")]
                for c in controllers
            },
        },
        "collision_totals": collision_totals(mc, avoiding),
        "faults": {
            **_fault_numbers(faults, lidar, sim),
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
        "scenarios": _timing(table),
        "monte_carlo": _timing(mc),
        "qp_strict_monte_carlo": _timing(strict_mc),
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
        fan_run, fan_tick = _dwa_fan_run()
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
    replays = {} if args.check else _replays(worlds, table, controllers, filters, zones)
    return Report(
        name=NAME,
        text=_text(numbers, filters, controllers),
        numbers=numbers,
        figures=figures,
        replays=replays,
        timing=timing,
        timing_text=_timing_text(timing, filters, controllers),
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
