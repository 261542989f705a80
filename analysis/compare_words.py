"""The words of ``reports/compare/``: values and phrase choices for ``templates/compare*.md``.

Every function here reads the report's numbers (as in ``numbers.json``) and nothing else: it
formats the values a template quotes and chooses, from the numbers, the variant of each
phrase that states a finding. The words are in the templates; the findings in the library.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from toolbox.compare import never_collide, rank_controllers
from toolbox.reporting import (
    format_number,
    format_share,
    format_shares,
    join_words,
    load_template,
)
from toolbox.robustness import format_fault_table, worst_fault

TEMPLATES = Path(__file__).resolve().parent / "templates"
#: The outcome columns of a table row (a diverged run, never seen in these batches, is counted
#: in the row's total).
OUTCOME_COLUMNS = ("goal", "collision", "stalled", "timeout")
#: SPEC §4's filters of the seed.
SEED_FILTERS = ("pf", "dwa", "vfh")
#: A robot inside its margin "came no nearer" its surface to this [m]: the recovery rule's
#: round-off (_NONLINEAR_TOL per tick, 75 ticks) with room to spare.
SINK_TOL = 1e-6
#: What each row of the envelope's table is.
FAMILY_TEXT = {
    "fast": "v_max 2 m/s, ω_max 4 rad/s",
    "slow_actuator": "k_act 2 1/s",
    "slowest_actuator": "k_act 1 1/s (the envelope's edge)",
    "thin_poles": "circles of radius 0.03–0.08 m",
    "dense": "36 circles (3× SPEC's clutter), gaps 0.42 m",
    "close_start": "an extra circle 5–20 mm from the start disc, 15–60° off the heading",
}

_pct = format_share


def _fill(name: str, values: dict[str, str], choices: dict[str, str | bool] | None = None) -> str:
    """``templates/compare<name>.md`` filled with ``values`` and ``choices``."""
    return load_template(TEMPLATES / f"compare{name}.md").fill(values, choices)


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, str) and value not in ("inf", "-inf"):
        return value
    return format_number(value, digits)


def _triple(counts: dict[str, int]) -> str:
    """``goal / collision / stalled`` of one batch, shares of one row."""
    r = format_shares(counts, OUTCOME_COLUMNS)
    return f"{r['goal']} / {r['collision']} / {r['stalled']}"


def _outcomes(runs: dict[str, Any], w: str, f: str) -> str:
    return ", ".join(f"{c} {per[f]['outcome']}" for c, per in runs[w].items())


def _rates(mc: dict[str, Any], f: str, outcome: str) -> str:
    return ", ".join(f"{c} {_pct(mc[c][f]['rates'][outcome])}" for c in mc)


def _median_cell(m: dict[str, Any], digits: int = 3) -> str:
    if m["median"] is None:
        return "—"
    return f"{_fmt(m['median'], digits)} [{_fmt(m['q25'], digits)}, {_fmt(m['q75'], digits)}]"


def _scenario_table(per: dict[str, Any]) -> list[str]:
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


def _mc_rows(mc: dict[str, Any]) -> str:
    lines = []
    for c, fs in mc.items():
        for f, s in fs.items():
            ci, med = s["success_ci95"], s["medians"]
            r = format_shares(s["counts"], OUTCOME_COLUMNS)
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
    return "\n".join(lines)


def _best_controllers(mc: dict[str, Any], f: str) -> str:
    r = rank_controllers(mc, f)
    top, near, goals, worlds = r["best"], r["near"], r["goals"], r["worlds"]
    if len(near) == 1:
        return f"{top} ({_pct(r['rate'])}, {goals[top]} of {worlds})"
    if len(set(goals.values())) == 1:
        return f"{join_words(near)} tie ({_pct(r['rate'])}, {goals[top]} of {worlds} each)"
    counts = join_words([str(goals[c]) for c in near])
    return f"{join_words(near)}, not told apart ({counts} of {worlds})"


# ---------------------------------------------------------------------------------- sections


def _pf(n: dict[str, Any], controllers: list[str], probe: str) -> str:
    setup, runs, mc = n["setup"], n["scenarios"], n["monte_carlo"]
    d = {c: mc[c]["pf"]["diagnostics"] for c in controllers}
    past = [c for c in controllers if c != "sm" and runs["slalom"][c]["pf"]["outcome"] != "goal"]
    values = {
        "u_trap": _outcomes(runs, "u_trap", "pf"),
        "r_det": f"{setup['zones']['r_det']:g}",
        "probe": probe,
        "probe_outcomes": _outcomes(runs, probe, "pf"),
        "slalom_outcomes": _outcomes(runs, "slalom", "pf"),
        "slalom_goal_m": _fmt(setup["goal_to_surface_m"]["slalom"]),
        "max_steer": _fmt(setup["pf_max_steer_rad_s"]),
        "omega_max": f"{setup['omega_max_rad_s']:g}",
        "past": join_words(past),
        "stalled": _rates(mc, "pf", "stalled"),
        "factor_zero": ", ".join(
            f"{c} {_pct(x['stalled_speed_factor_zero_share'])}"
            for c, x in d.items()
            if x["stalled_speed_factor_zero_share"] is not None
        ),
        "final_omega": ", ".join(
            f"{c} {_fmt(x['stalled_final_abs_omega_median_rad_s'])} rad/s"
            for c, x in d.items()
            if x["stalled_final_abs_omega_median_rad_s"] is not None
        ),
        "closed_gap": f"{2 * setup['zones']['r_crit']:g}",
        "closed_share": _pct(setup["mc_circles_with_closed_gap_share"]),
    }
    choices: dict[str, str | bool] = {
        "skirts": any(runs["u_trap"][c]["pf"]["outcome"] == "goal" for c in controllers),
        "slalom": "past" if past else "arrive",
    }
    return _fill("_pf", values, choices)


def _dwa(n: dict[str, Any], controllers: list[str], probe: str) -> str:
    runs, mc = n["scenarios"], n["monte_carlo"]
    d = {c: mc[c]["dwa"]["diagnostics"] for c in controllers}
    values = {
        "k_turn": f"{n['setup']['dwa_k_turn']:g}",
        "u_trap": _outcomes(runs, "u_trap", "dwa"),
        "probe": probe,
        "probe_outcomes": _outcomes(runs, probe, "dwa"),
        "reversals": ", ".join(
            f"{c} {_fmt(x['stalled_side_reversals_median'])}"
            for c, x in d.items()
            if x["stalled_side_reversals_median"] is not None
        ),
        "stalled": _rates(mc, "dwa", "stalled"),
    }
    return _fill("_dwa", values)


def _vfh(n: dict[str, Any], controllers: list[str]) -> str:
    setup, runs, mc = n["setup"], n["scenarios"], n["monte_carlo"]
    d = {c: mc[c]["vfh"]["diagnostics"] for c in controllers}
    nearest = n["variants"]["vfh_nearest"]["monte_carlo"]

    def change(outcome: str) -> str:
        return "; ".join(
            f"{c} {_pct(mc[c]['vfh']['rates'][outcome])} → "
            f"{_pct(nearest[c]['vfh-nearest']['rates'][outcome])}"
            for c in controllers
        )

    def moved(outcome: str) -> list[float]:
        return [
            nearest[c]["vfh-nearest"]["rates"][outcome] - mc[c]["vfh"]["rates"][outcome]
            for c in controllers
        ]

    values = {
        "k_gap": f"{setup['vfh_k_gap']:g}",
        "turn_behind": _fmt(setup["vfh_turn_rate_behind_rad_s"], 2),
        "omega_max": f"{setup['omega_max_rad_s']:g}",
        "speed_factor": f"{setup['vfh_speed_factor']:g}",
        "threshold": f"{setup['gap_away_threshold_deg']:g}",
        "gap_away": ", ".join(
            f"{c} {_pct(x['gap_away_share_median'])}"
            for c, x in d.items()
            if x["gap_away_share_median"] is not None
        ),
        "u_trap": _outcomes(runs, "u_trap", "vfh"),
        "single_obstacle": _outcomes(runs, "single_obstacle", "vfh"),
        "goal_rates": change("goal"),
        "collision_rates": change("collision"),
    }
    # The nearest gap fixes the turn-away where every controller's goal rate rises; the
    # slow-down is still missing where some controller's collision rate does not fall.
    fixed = all(x > 0 for x in moved("goal"))
    safer = all(x < 0 for x in moved("collision"))
    verdict = ("both" if safer else "turn_away") if fixed else "neither"
    return _fill("_vfh", values, {"verdict": verdict})


def _sm(n: dict[str, Any], avoiding: list[str]) -> str:
    setup, mc = n["setup"], n["monte_carlo"]
    values = {
        "tol_rad": f"{setup['sm_tol_rad']:g}",
        "tol_deg": f"{setup['sm_tol_deg']:.0f}",
        "stalled": "; ".join(f"{f} {_pct(mc['sm'][f]['rates']['stalled'])}" for f in avoiding),
    }
    return _fill("_sm", values)


def _envelope_values(e: dict[str, Any]) -> tuple[dict[str, str], dict[str, str | bool]]:
    c, loop, f = e["claim"], e["closed_loop"], e["falsification"]
    total = c["collisions"] + loop["collisions"] + int(f["worst_clearance_m"] < 0)
    r, g, b = f["worst_robot"], e["ranges"], e["beyond"]
    bc, bf = b["claim"], b["falsification"]
    b_total = bc["collisions"] + int(bf["worst_clearance_m"] < 0)
    fam, seeds = e["families"], e["families_seeds"]
    hits = sum(x["collisions"] for per in fam.values() for x in per.values())
    blind = [k for k, per in fam.items() if all(x["goal_rate"] == 0 for x in per.values())]

    def mm(x: float) -> str:
        return _fmt(x * 1000, 2)

    values = {
        "span": (
            f"v_max {g['v_max'][0]:g}–{g['v_max'][1]:g} m/s, ω_max {g['omega_max'][0]:g}–"
            f"{g['omega_max'][1]:g} rad/s, k_act {g['k_act'][0]:g}–{g['k_act'][1]:g} 1/s, β_lin "
            f"{g['beta_lin'][0]:g}–{g['beta_lin'][1]:g} and β_ang {g['beta_ang'][0]:g}–"
            f"{g['beta_ang'][1]:g} 1/s"
        ),
        "claim_states": f"{c['states']:,}",
        "claim_drawn": f"{c['drawn']:,}",
        "claim_draws": str(c["robot_draws"]),
        "claim_collisions": str(c["collisions"]),
        "claim_worst": mm(c["worst_clearance_m"]),
        "claim_within": str(c["within_1mm"]),
        "loop_robots": f"{loop['robots']:,}",
        "loop_states": f"{loop['states']:,}",
        "loop_negative": str(loop["start_h_negative"]),
        "loop_collisions": str(loop["collisions"]),
        "loop_families": ", ".join(
            f"{k} {v['collisions']} of {v['robots']}" for k, v in loop["by_command"].items()
        ),
        "loop_worst": mm(loop["worst_clearance_m"]),
        "loop_inside": str(loop["inside_margin"]),
        "sink_tol": f"{SINK_TOL * 1e6:g}",
        "sink_mm": _fmt(loop["inside_sink_m"] * 1000, 3),
        "f_restarts": str(f["restarts"]),
        "f_evaluations": f"{f['evaluations']:,}",
        "f_feasible": f"{f['feasible']:,}",
        "f_worst": mm(f["worst_clearance_m"]),
        "f_k_act": _fmt(r["k_act"], 2),
        "f_beta_lin": _fmt(r["beta_lin"], 2),
        "f_beta_ang": _fmt(r["beta_ang"], 2),
        "f_v_max": _fmt(r["v_max"], 2),
        "f_omega_max": _fmt(r["omega_max"], 2),
        "envelope_collisions": str(total),
        "b_k_low": f"{b['k_act'][0]:g}",
        "b_k_high": f"{b['k_act'][1]:g}",
        "b_states": f"{bc['states']:,}",
        "b_collisions": str(bc["collisions"]),
        "b_claim_worst": mm(bc["worst_clearance_m"]),
        "b_f_worst": mm(bf["worst_clearance_m"]),
        "b_f_k_act": _fmt(bf["worst_robot"]["k_act"], 2),
        "b_f_v_max": _fmt(bf["worst_robot"]["v_max"], 2),
        "k_low": f"{g['k_act'][0]:g}",
        "fam_worlds": str(e["families_worlds"]),
        "fam_seed_first": f"{seeds[0]:,}",
        "fam_seed_last": f"{seeds[1]:,}",
        "family_rows": "\n".join(
            f"| {k} | {FAMILY_TEXT.get(k, k.removeprefix('fault_') + ' at its severest')} | "
            f"{ctrl} | {x['collisions']} of {x['worlds']} | {_pct(x['goal_rate'])} | "
            f"{x['stalled']} | {x['timeout']} | {_fmt(x['min_clearance_m'], 3)} |"
            for k, per in fam.items()
            for ctrl, x in per.items()
        ),
        "fam_collisions": str(hits),
        "fam_blind_list": ", ".join(blind),
    }
    choices: dict[str, str | bool] = {
        "sink": "none" if loop["inside_sink_m"] <= SINK_TOL else "some",
        "envelope_holds": total == 0,
        "beyond": "collides" if b_total else "clear",
        "fam_blind": "some" if blind else "none",
    }
    return values, choices


def _qp(n: dict[str, Any], controllers: list[str]) -> str:
    q, mc, runs = n["qp"], n["monte_carlo"], n["scenarios"]
    strict = n["variants"]["qp_strict"]["monte_carlo"]
    strict_runs = n["variants"]["qp_strict"]["scenarios"]
    inv, rule = q["invariance"], q["rule"]
    collisions = sum(mc[c]["qp"]["counts"]["collision"] for c in controllers) + sum(
        runs[w][c]["qp"]["outcome"] == "collision" for w in runs for c in controllers
    )
    stalled = {c: mc[c]["qp"]["counts"]["stalled"] for c in controllers if c != "sm"}
    seeds = sorted({s for c in stalled for s in q["stalled_seeds"][c]})
    status_rows = []
    for c in controllers:
        e = mc[c]["qp"]
        d = e["diagnostics"]["filter"]
        st = d["status_counts"]
        r = format_shares(e["counts"], OUTCOME_COLUMNS)
        status_rows.append(
            f"| {c} | {r['goal']} | {r['collision']} | {r['stalled']} | {st['nominal']} / "
            f"{st['solved']} / {st['backtracked']} / {st['slack']} / {st['stop']} / "
            f"{st['invalid_input']} | {_pct(d['intervention_share'])} | "
            f"{_fmt(d['min_h_m'], 2)} |"
        )
    min_h, floor = inv["min_h_after_m"], q["relief_floor_m"]
    held = q["stalled_held_share"]
    values = {
        "w_omega": f"{q['w_omega']:g}",
        "gamma": f"{q['gamma']:g}",
        "capsule_min": f"{q['capsule_m'][0]:g}",
        "capsule_max": f"{q['capsule_m'][1]:g}",
        "capsule_time": f"{q['capsule_time_s']:g}",
        "d_safe": _fmt(q["d_safe_m"], 4),
        "margin": _fmt(q["margin_m"], 4),
        "margin_g": f"{q['margin_m']:g}",
        "relief": _fmt(q["relief_m"]),
        "eps": f"{q['eps']:g}",
        "check_tol": f"{q['check_tol']:g}",
        "slack_penalty": f"{q['slack_penalty']:g}",
        "collisions": str(collisions),
        "mc_worlds": str(n["setup"]["mc_worlds"]),
        "strict_goal": "; ".join(
            f"{c} {_pct(mc[c]['qp']['rates']['goal'])} → "
            f"{_pct(strict[c]['qp-strict']['rates']['goal'])}"
            for c in controllers
        ),
        "strict_collisions": ", ".join(
            f"{c} {strict[c]['qp-strict']['counts']['collision']}" for c in controllers
        ),
        "held_ratio": f"{rule['held_ratio']:g}",
        "turn_rate": f"{rule['turn_rate_rad_s']:g}",
        "side_memory": f"{rule['side_memory_s']:g}",
        "stuck_time": f"{rule['stuck_time_s']:g}",
        "back_off_speed": f"{rule['back_off_speed_m_s']:g}",
        "back_off_time": f"{rule['back_off_time_s']:g}",
        "rule_share": ", ".join(
            f"{c} {_pct(mc[c]['qp']['diagnostics']['filter']['rule_share'])}" for c in controllers
        ),
        "strict_single": ", ".join(
            f"{c} {strict_runs['single_obstacle'][c]['qp-strict']['outcome']}" for c in controllers
        ),
        "single": ", ".join(
            f"{c} {runs['single_obstacle'][c]['qp']['outcome']}" for c in controllers
        ),
        "u_trap_outcomes": ", ".join(
            f"{c} {runs['u_trap'][c]['qp']['outcome']}" for c in controllers
        ),
        "stalled": ", ".join(f"{c} {k}" for c, k in stalled.items()),
        "stalled_seeds": ", ".join(map(str, seeds)) or "none",
        "held_low": _pct(held[0]) if held else "—",
        "held_high": _pct(held[1]) if held else "—",
        "held_speed": _fmt(q["stalled_mean_speed_m_s"], 2),
        "status_rows": "\n".join(status_rows),
        "inv_states": f"{inv['states']:,}",
        "inv_max_clearance": f"{inv['max_clearance_m']:g}",
        "inv_drawn": f"{inv['drawn']:,}",
        "inv_violated": str(inv["violated"]),
        "inv_status_list": ", ".join(f"{k} {v}" for k, v in inv["violated_by_status"].items() if v),
        "inv_min_h": _fmt(min_h, 2),
        "relief_floor": _fmt(floor),
        "inv_margin_share": _fmt(-min_h / q["margin_m"], 2),
        "inv_collisions": str(inv["collisions"]),
        "inv_statuses": ", ".join(f"{k} {v}" for k, v in inv["status_counts"].items()),
    }
    choices: dict[str, str | bool] = {
        "sm": (
            "absent"
            if "sm" not in controllers
            else "stalls"
            if mc["sm"]["qp"]["counts"]["collision"] == 0
            else "collides"
        ),
        "u_trap": (
            "left"
            if any(runs["u_trap"][c]["qp"]["outcome"] == "goal" for c in controllers)
            else "stuck"
        ),
        "stalls": "held" if held else "none",
        "inv_by_status": "some" if inv["violated"] else "none",
        "inv_floor": "within" if floor <= min_h < 0 else "below" if min_h < floor else "kept",
    }
    if "sm" in controllers:
        values["sm_goal"] = _pct(mc["sm"]["qp"]["rates"]["goal"])
        values["sm_collision"] = _pct(mc["sm"]["qp"]["rates"]["collision"])
    env_values, env_choices = _envelope_values(q["envelope"])
    return _fill("_qp", {**values, **env_values}, {**choices, **env_choices})


def _dwa_classic(n: dict[str, Any], controllers: list[str]) -> str:
    d, mc, runs = n["dwa_classic"], n["monte_carlo"], n["scenarios"]
    fan = d["fan"]
    collided = sum(mc[c]["dwa_classic"]["counts"]["collision"] for c in controllers)
    shipped = sum(
        runs[w][c]["dwa_classic"]["outcome"] == "collision" for w in runs for c in controllers
    )
    t = n["variants"]["dwa_classic_textbook"]
    names = {
        "dwa_classic": "as shipped",
        "dwa_classic-no-detour": "the detour aim off",
        "dwa_classic-textbook": "the textbook core (the detour aim off and the controller's "
        "command ignored)",
    }
    rows = {"dwa_classic": mc["pid"]["dwa_classic"], **t["monte_carlo"]}

    def cell(e: dict[str, Any]) -> str:
        r = format_shares(e["counts"], OUTCOME_COLUMNS)
        return f"{r['goal']} / {r['collision']} / {r['stalled']} / {r['timeout']}"

    at_goal = {
        f: [w for w, per in t["scenarios"].items() if per[f] == "goal"] for f in t["monte_carlo"]
    }
    values = {
        "window_time": f"{d['window_time_s']:g}",
        "n_v": str(d["grid"][0]),
        "n_omega": str(d["grid"][1]),
        "horizon": f"{d['horizon_s']:g}",
        "tail_steps": str(d["tail_steps"]),
        "rollout_dt": f"{d['rollout_dt_s']:g}",
        "margin": f"{d['margin_m']:g}",
        "w_heading": f"{d['weights'][0]:g}",
        "w_clearance": f"{d['weights'][1]:g}",
        "w_speed": f"{d['weights'][2]:g}",
        "triples": "; ".join(f"{c} {_triple(mc[c]['dwa_classic']['counts'])}" for c in controllers),
        "collided": str(collided),
        "mc_worlds": str(n["setup"]["mc_worlds"]),
        "shipped": str(shipped),
        "changed": "; ".join(
            f"{c} {_pct(mc[c]['dwa_classic']['diagnostics']['filter']['intervention_share'])}"
            for c in controllers
        ),
        "textbook_rows": "; ".join(f"{names[f]} {cell(e)}" for f, e in rows.items()),
        "textbook_goals": "; ".join(
            f"{names[f].split(' (')[0]}: {join_words(ws) if ws else 'nowhere'}"
            for f, ws in at_goal.items()
        ),
        "fan_tick": str(fan["tick"]),
        "fan_admissible": str(fan["admissible"]),
        "fan_samples": str(fan["samples"]),
    }
    return _fill(
        "_dwa_classic", values, {"admissible": "holds" if collided + shipped == 0 else "fails"}
    )


def _faults(f: dict[str, Any]) -> str:
    filters, runs, table, hits = f["filters"], f["runs_per_filter"], f["table"], f["collisions"]
    others = [x for x in filters if x != "qp"]
    worst = {x: worst_fault(table, x) for x in others}
    b, worlds = f["blind"], f["worlds"]
    hit = {x: int(b["cells"][x]["collision"]) for x in filters}
    values = {
        "controller": f["controller"],
        "worlds": str(worlds),
        "seed_first": str(f["seeds"][0]),
        "seed_last": str(f["seeds"][1]),
        "spurious_range": _fmt(f["spurious_range_m"]),
        "range_min": _fmt(f["range_min_m"]),
        "max_scan_age": _fmt(f["max_scan_age_s"]),
        "stale_periods": str(f["stale_delay_periods"]),
        "held_scans": str(f["qp"]["held_scans"]),
        "noise_margin": _fmt(f["qp"]["noise_margin"]),
        "fault_table": format_fault_table(table, filters).rstrip("\n"),
        "runs": str(runs),
        "qp_hits": str(hits.get("qp", 0)),
        "qp_min_cm": _fmt(100 * f["qp"]["min_clearance_m"]),
        "others": "; ".join(
            f"{x} {hits[x]} (most under {worst[x][0]} {worst[x][1]}: "
            f"{table[worst[x][0]][worst[x][1]][x]['collision']} of {worlds})"
            if hits[x]
            else f"{x} 0"
            for x in others
        ),
        "dropout": f"{b['dropout']:g}",
        "blind_hits": ", ".join(f"{x} {hit[x]} of {worlds}" for x in filters),
        "blind_list": join_words([x for x in filters if hit[x]]),
    }
    # The cells where the sensor shows (almost) nothing: the most NaN rays, the earliest
    # freeze, every delay at or past the age limit.
    levels = {k: sorted(table[k], key=float) for k in ("nan", "frozen", "delay")}
    cells = [("nan", levels["nan"][-1]), ("frozen", levels["frozen"][0])]
    cells += [("delay", d) for d in levels["delay"] if float(d) >= f["stale_delay_periods"]]
    blind_hits = {x: sum(int(table[k][lv][x]["collision"]) for k, lv in cells) for x in filters}
    stoppers = [x for x in filters if blind_hits[x] == 0]
    colliders = [x for x in filters if blind_hits[x]]
    words = {
        "nan": lambda lv: f"{float(lv):.0%} of the rays NaN",
        "frozen": lambda lv: f"frozen at {lv} s",
        "delay": lambda lv: f"delayed {lv} scan periods",
    }
    values.update(
        {
            "blinding_cells": ", ".join(words[k](lv) for k, lv in cells),
            "blinding_stoppers": join_words(stoppers),
            "blinding_stop_verb": "stops" if len(stoppers) == 1 else "stop",
            "blinding_colliders": join_words(colliders),
            "blinding_collide_verb": "collides" if len(colliders) == 1 else "collide",
            "blinding_hits": ", ".join(f"{x} {blind_hits[x]}" for x in colliders),
            "blinding_runs": str(len(cells) * worlds),
        }
    )
    choices: dict[str, str | bool] = {
        "blinding": "every" if not colliders else "none" if not stoppers else "some",
        "qp_line": "none" if hits.get("qp", 0) == 0 else "some",
        "blind": ("none" if not any(hit.values()) else "every" if all(hit.values()) else "some"),
    }
    return _fill("_faults", values, choices)


# -------------------------------------------------------------------------------- the report


def _stall_share(stall: dict[str, Any]) -> float:
    """Median over the clutter combinations with stalls of stalled end / rerun end times."""
    shares = [
        cell["stalled_at_median_s"] / cell["ended_without_median_s"]
        for per in stall["monte_carlo"].values()
        for cell in per.values()
        if cell.get("stalled") and cell.get("ended_without_median_s")
    ]
    return float(np.median(shares)) if shares else 1.0


def report_text(n: dict[str, Any], filters: list[str], controllers: list[str], dt: float) -> str:
    """``report.md``: ``templates/compare.md`` and its sections, filled from ``n``."""
    setup, runs, mc, win = n["setup"], n["scenarios"], n["monte_carlo"], n["winners"]
    zones, probe = setup["zones"], setup["probe"]
    avoiding = [f for f in filters if f != "none"]
    best_rate, bc, bf = max(
        ((mc[c][f]["rates"]["goal"], c, f) for c in controllers for f in filters),
        key=lambda t: t[0],
    )
    ci = mc[bc][bf]["success_ci95"]
    # Safe: no run collided, in clutter and on every world; useful: also the goal in 95 %.
    shown = {c: mc[c] for c in controllers}
    safe = never_collide(shown, runs, avoiding)
    useful = [x for x in safe if mc[x.split("/")[0]][x.split("/")[1]]["rates"]["goal"] >= 0.95]
    seed_useful = [x for x in useful if x.split("/")[1] in SEED_FILTERS]
    # "Where they do not collide they stall": every safe combination of a seed filter
    # stalls in most of the clutter worlds.
    seed_stall = all(
        mc[x.split("/")[0]][x.split("/")[1]]["rates"]["stalled"] > 0.5
        for x in safe
        if x.split("/")[1] in SEED_FILTERS
    )
    quiet = [w for w, e in win.items() if e["filters_never_acted"]]
    blocked = [w for w, e in win.items() if not e["without_filter"]]
    unaided = [w for w, e in win.items() if e["without_filter"] and not e["with_filter"]]
    raw = n["variants"]["raw_command"]["monte_carlo"]
    stall, totals = n["stall_check"], n["stall_totals"]
    collision_rows = []
    for c in controllers:
        for f in avoiding:
            d = mc[c][f]["diagnostics"]
            if d["collisions"]:
                collision_rows.append(
                    f"| {c} | {f} | {d['collisions']} | {_fmt(d['impact_speed_median_m_s'])} | "
                    f"{_pct(d['impact_outside_stop_cone_share'])} |"
                )
    stall_rows = [
        f"| {where} | {c} | {f} | {e['stalled']} | {_fmt(e['stalled_at_median_s'])} | "
        f"{e['without_stall_detection']['goal']} / {e['without_stall_detection']['collision']} "
        f"/ {e['without_stall_detection']['timeout']} | {_fmt(e['ended_without_median_s'])} |"
        for where, per in stall.items()
        for c, fs in per.items()
        for f, e in fs.items()
        if e["stalled"]
    ]
    tables = []
    for w, per in runs.items():
        tables += [f"### {w}", "", *_scenario_table(per), "", f"![{w}](fig_grid_{w}.png)", ""]
    sections = []
    if "pf" in filters:
        sections.append(_pf(n, controllers, probe))
    if "dwa" in filters:
        sections.append(_dwa(n, controllers, probe))
    if "vfh" in filters:
        sections.append(_vfh(n, controllers))
    if "sm" in controllers:
        sections.append(_sm(n, avoiding))
    if "qp" in filters:
        sections.append(_qp(n, controllers))
    if "dwa_classic" in filters:
        sections.append(_dwa_classic(n, controllers))
    values = {
        "n_controllers": str(len(controllers)),
        "controllers": join_words(controllers),
        "filters": join_words(filters),
        "r_det": f"{zones['r_det']:g}",
        "r_warn": f"{zones['r_warn']:g}",
        "r_crit": f"{zones['r_crit']:g}",
        "stop_half_angle": f"{setup['stop_half_angle_deg']:g}",
        "n_scenarios": str(len(setup["scenarios"])),
        "probe": probe,
        "probe_x": f"{setup['probe_start'][0]:g}",
        "arms_x": _fmt(setup["u_trap_arms_start_x_m"]),
        "mc_worlds": str(setup["mc_worlds"]),
        "seed_first": str(setup["mc_seeds"][0]),
        "seed_last": str(setup["mc_seeds"][1]),
        "stall_progress": f"{setup['stall_progress_m']:g}",
        "stall_fraction": _pct(setup["stall_fraction"]),
        "stall_window": f"{setup['stall_window_s']:g}",
        "p_kp": f"{setup['p_kp_lin']:g}",
        "p_raw_6m": _fmt(setup["p_raw_command_6m"]),
        "p_factor_6m": _fmt(setup["p_factor_that_bites_6m"], 2),
        "safe_list": join_words(safe),
        "useful_list": join_words(useful),
        "best": f"{bc}/{bf}",
        "best_rate": _pct(best_rate),
        "best_ci_low": _pct(ci[0]),
        "best_ci_high": _pct(ci[1]),
        "best_collision": _pct(mc[bc][bf]["rates"]["collision"]),
        "unfiltered_rates": ", ".join(
            f"{c} {_pct(mc[c]['none']['rates']['goal'])}" for c in controllers
        ),
        "best_per_filter": "; ".join(f"{f}: {_best_controllers(shown, f)}" for f in avoiding),
        "winner_rows": "\n".join(
            f"| {w} | {e['goal_count']} of {e['combinations']} | {_fmt(e['fastest'])} | "
            f"{_fmt(e['fastest_time_s'], 4)} | {_fmt(e['fastest_clearance_m'], 2)} |"
            for w, e in win.items()
        ),
        "quiet": join_words(quiet),
        "blocked": join_words(blocked),
        "blocked_arrivals": "; ".join(f"{w}: {join_words(win[w]['with_filter'])}" for w in blocked),
        "unaided_list": join_words(unaided),
        "stop_margin": _fmt(setup["stop_margin_m"]),
        "robot_radius": f"{setup['robot_radius_m']:g}",
        "braking": _fmt(setup["braking_distance_m"]),
        "latency": _fmt(setup["scan_latency_distance_m"]),
        "stop_safe": _fmt(setup["stop_safe_speed_m_s"]),
        "corridor": _fmt(setup["corridor_outside_cone_m"]),
        "collision_rows": "\n".join(collision_rows),
        "outside_share": _pct(n["collision_totals"]["outside_share"]),
        "collisions": str(n["collision_totals"]["collisions"]),
        "vfh_speed_factor": f"{setup['vfh_speed_factor']:g}",
        "sections": "".join(s + "\n" for s in sections),
        "raw_rows": "\n".join(
            f"| {c} | {f} | {_triple(mc[c][f]['counts'])} | {_triple(raw[c][f]['counts'])} |"
            for c in controllers
            for f in raw[c]
        ),
        "by_design_list": join_words(setup["stall_check_skips_sm"]),
        "stall_rows": "\n".join(stall_rows),
        "stalled_runs": str(totals["stalled_runs"]),
        "stall_timeout": str(totals["timeout"]),
        "stall_collision": str(totals["collision"]),
        "stall_goal": str(totals["goal"]),
        "faults": _faults(n["faults"]) + "\n",
        "mc_rows": _mc_rows(mc),
        "dt": f"{dt:g}",
        "scenario_tables": "\n".join(tables),
    }
    choices: dict[str, str | bool] = {
        "safe": "some" if safe else "none",
        "useful": (
            ("seed_some" if seed_useful else "seed_none" if seed_stall else "seed_other")
            if useful
            else "none"
        ),
        # Both: some collision faster than the stop can handle, some outside its cone.
        "show": (
            "both"
            if n["collision_totals"]["outside_share"] > 0
            and any(
                mc[c][f]["diagnostics"]["collisions"]
                and mc[c][f]["diagnostics"]["impact_speed_median_m_s"]
                > setup["stop_safe_speed_m_s"]
                for c in controllers
                for f in avoiding
            )
            else "some"
        ),
        "unfiltered_same": len({mc[c]["none"]["rates"]["goal"] for c in controllers}) == 1,
        "arrivals": "unaided" if unaided else "all_aided",
        # From v_max the stop falls short when the roll and the scan's age exceed the margin.
        "stop_speed": (
            "below"
            if setup["braking_distance_m"] + setup["scan_latency_distance_m"]
            > setup["stop_margin_m"]
            else "always"
        ),
        "flank": "most" if n["collision_totals"]["outside_share"] > 0.5 else "few",
        "by_design": "some" if setup["stall_check_skips_sm"] else "none",
        # "early": in the typical combination, the stalled runs ended before half the time
        # their reruns without the rule took (most of which ran into the time limit).
        "stall_early": "early" if _stall_share(stall) < 0.5 else "late",
        # "rarely": at most one stalled run in twenty would still have arrived.
        "stall_rarely": (
            "rarely" if totals["goal"] <= 0.05 * max(totals["stalled_runs"], 1) else "not_always"
        ),
    }
    if "pf" in avoiding:
        raw_hits = sum(raw[c]["pf"]["counts"]["collision"] for c in controllers)
        hits = sum(mc[c]["pf"]["counts"]["collision"] for c in controllers)
        values["raw_pf_collisions"] = _rates({c: raw[c] for c in controllers}, "pf", "collision")
        values["pf_collisions"] = _rates({c: mc[c] for c in controllers}, "pf", "collision")
        choices["raw_pf"] = "more" if raw_hits > hits else "not_more"
    else:
        choices["raw_pf"] = "absent"
    return _fill("", values, choices)


def timing_text(
    timing: dict[str, Any], filters: list[str], controllers: list[str], worlds: int
) -> str:
    """``timing.md``: the wall times per tick of the Monte-Carlo batches, as tables."""
    mc = timing["monte_carlo"]

    def ms(value: float | None) -> str:
        return _fmt(value, 2)

    values = {
        "mc_worlds": str(worlds),
        "controllers": " | ".join(controllers),
        "rule": "|---|" + "---|" * len(controllers),
        "rows": "\n".join(
            f"| {f} | "
            + " | ".join(
                f"{ms(mc['tick_ms_per_robot'][c][f])} ({ms(mc['tick_median_ms'][c][f])} / "
                f"{ms(mc['tick_p99_ms'][c][f])})"
                for c in controllers
            )
            + " |"
            for f in filters
        ),
        "solve_rows": "\n".join(
            f"| {c} | {ms(mc['solve_median_ms'][c]['qp'])} | {ms(mc['solve_p99_ms'][c]['qp'])} |"
            for c in controllers
        )
        if "qp" in filters
        else "",
    }
    return _fill("_timing", values, {"table": "qp" if "qp" in filters else "no_qp"})
