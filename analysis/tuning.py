"""Driver of ``reports/tuning/``: SPEC's gains against gains tuned on other worlds.

Per controller (p, pid, pp): the gains :func:`toolbox.tune.tune` finds on a few seeded clutter
worlds with the DWA filter, then SPEC's defaults and the tuned gains on held-out worlds (seeds
the tuning never saw), beside the frequency-domain design of
:func:`toolbox.tune.design_params` (p and pid), their linear margins, the tuned point on a
stability map, and the optimiser's convergence. Small on purpose: ``make test`` regenerates
every report, so the search is a few generations of a small population (stated in the
report).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from toolbox.harness import report_main
from toolbox.params import DT
from toolbox.plotting import plot_convergence, plot_tuned_point
from toolbox.reporting import Report, Tolerance, format_number, load_template
from toolbox.stability import law_map
from toolbox.tune import OBJECTIVES, held_out, tune

NAME = "tuning"
CONTROLLERS = ("p", "pid", "pp")
#: The controllers the frequency-domain design covers (channel gains that are fields).
DESIGNED = ("p", "pid")
FILTER = "dwa"
SCENARIO = "clutter"
OBJECTIVE = "time"
#: Tuning worlds, and held-out worlds the tuning never sees.
TUNING_SEEDS = range(0, 6)
HELD_OUT_SEEDS = range(1000, 1030)
#: SciPy's popsize (members per tuned gain) per controller, and the generations.
POPSIZE = {"p": 4, "pid": 2, "pp": 3}
GENERATIONS = 4
SEED = 0
GAIN_MARGIN_DB = 6.0
#: The frequency-domain design beside them: each channel at the fastest crossover with this
#: phase margin (and the gain margin above) that the gain box allows (toolbox.tune.design_params).
DESIGN_PM_DEG = 60.0
PHASE_MARGIN_DEG = 45.0
#: The two gains of each controller's stability map (the others at SPEC's defaults).
MAP_AXES = {"p": ("kp_lin", "kp_ang"), "pid": ("kp_lin", "kp_ang"), "pp": ("lookahead", "kp")}
#: The analysed law of each controller (pure pursuit with SPEC's seed steering).
MAP_LAW = {"p": "p", "pid": "pid", "pp": "pp_seed"}
MAP_POINTS = 41
#: Declared once: the search and the runs are deterministic on one platform; the tolerances
#: absorb last-digit differences between NumPy/CasADi/SciPy builds.
TOLERANCES = {"*": Tolerance(rtol=1e-6, atol=1e-9)}
TEMPLATES = Path(__file__).resolve().parent / "templates"
#: The gain sets of the tables, in order.
LABELS = {"spec": "SPEC defaults", "designed": "designed (PM 60°)", "tuned": "tuned"}


def _margins(m: Any) -> dict[str, float]:
    return {
        "gain_margin_db": m.gain_margin_db,
        "phase_margin_deg": m.phase_margin_deg,
        "crossover_rad_s": m.crossover_rad_s,
    }


def _controller(name: str) -> tuple[dict[str, Any], Any]:
    """One controller's numbers, and its tuning result (for the figures)."""
    from toolbox.tune import design_params, linear_margins

    designed = (
        design_params(name, phase_margin=DESIGN_PM_DEG, gain_margin_db=GAIN_MARGIN_DB)[0]
        if name in DESIGNED
        else None
    )
    r = tune(
        name,
        filter=FILTER,
        objective=OBJECTIVE,  # type: ignore[arg-type]
        scenario=SCENARIO,
        seeds=TUNING_SEEDS,
        popsize=POPSIZE[name],
        generations=GENERATIONS,
        seed=SEED,
        gain_margin_db=GAIN_MARGIN_DB,
        phase_margin_deg=PHASE_MARGIN_DEG,
    )
    h = held_out(
        {"spec": r.default, "tuned": r.params, **({"designed": designed} if designed else {})},
        name,
        seeds=HELD_OUT_SEEDS,
        filter=FILTER,
        objective=OBJECTIVE,  # type: ignore[arg-type]
        scenario=SCENARIO,
    )
    tuned_margins = {ch: _margins(m) for ch, m in r.margins.items()}
    default_margins = {ch: _margins(m) for ch, m in linear_margins(r.default).items()}

    numbers: dict[str, Any] = {
        "gains": {
            "spec": {n: float(getattr(r.default, n)) for n in r.names},
            "tuned": r.gains,
            "box": {n: list(b) for n, b in r.box.items()},
        },
        "tuning": {
            "cost_spec": r.default_cost,
            "cost_tuned": r.cost,
            "history": r.history.tolist(),
            "population": r.settings["population"],
            "evaluations": r.evaluations,
            "runs_simulated": r.simulated,
        },
        "margins": {"spec": default_margins, "tuned": tuned_margins},
        "margins_met": all(
            m["gain_margin_db"] >= GAIN_MARGIN_DB and m["phase_margin_deg"] >= PHASE_MARGIN_DEG
            for m in tuned_margins.values()
        ),
        "held_out": {
            "spec": h.summary("spec"),
            "tuned": h.summary("tuned"),
            "improvement": h.improvement("spec", "tuned"),
        },
    }
    if designed is not None:
        numbers["gains"]["designed"] = {n: float(getattr(designed, n)) for n in r.names}
        numbers["margins"]["designed"] = {
            ch: _margins(m) for ch, m in linear_margins(designed).items()
        }
        numbers["held_out"]["designed"] = h.summary("designed")
        numbers["held_out"]["improvement_designed"] = h.improvement("spec", "designed")
    return numbers, r


def build(args: argparse.Namespace) -> Report:
    """Compute the tuning report."""
    per: dict[str, dict[str, Any]] = {}
    results = {}
    for name in CONTROLLERS:
        per[name], results[name] = _controller(name)
    settings: dict[str, Any] = {
        "controllers": list(CONTROLLERS),
        "filter": FILTER,
        "scenario": SCENARIO,
        "objective": OBJECTIVE,
        "tuning_seeds": [TUNING_SEEDS.start, TUNING_SEEDS.stop - 1],
        "held_out_seeds": [HELD_OUT_SEEDS.start, HELD_OUT_SEEDS.stop - 1],
        "popsize": dict(POPSIZE),
        "generations": GENERATIONS,
        "seed": SEED,
        "gain_margin_db": GAIN_MARGIN_DB,
        "phase_margin_deg": PHASE_MARGIN_DEG,
        "design_phase_margin_deg": DESIGN_PM_DEG,
        "dt": DT,
    }
    numbers = {"settings": settings, "controllers": per}
    unit = OBJECTIVES[OBJECTIVE][0]
    figures: dict[str, Any] = {
        "convergence": plot_convergence(
            {n: results[n].history for n in CONTROLLERS},
            f"mean run cost on the tuning worlds [{unit}]",
            baselines={n: results[n].default_cost for n in CONTROLLERS},
        )
    }
    figures["convergence"].axes[0].set_title(
        f"Differential evolution, {FILTER} filter, {len(TUNING_SEEDS)} {SCENARIO} worlds",
        fontsize="medium",
    )
    for n in CONTROLLERS:
        x, y = MAP_AXES[n]
        m = law_map(MAP_LAW[n], x, y, dt=DT, n=MAP_POINTS)
        tuned = results[n].gains
        figures[f"map_{n}"] = plot_tuned_point(m, (tuned[x], tuned[y]))
    return Report(
        name=NAME,
        text=_text(numbers),
        numbers=numbers,
        figures=figures,
        parameters=settings,
    )


def _ci(summary: dict[str, Any], digits: int = 3) -> str:
    """``mean [low, high]`` of a :func:`toolbox.tune.mean_interval`, or a dash."""
    if summary["mean"] is None:
        return "–"
    f = format_number
    return (
        f"{f(summary['mean'], digits)} [{f(summary['low'], digits)}, {f(summary['high'], digits)}]"
    )


def _held_out_rows(per: dict[str, dict[str, Any]]) -> str:
    rows = []
    for name, c in per.items():
        for label in (k for k in LABELS if k in c["held_out"]):
            s = c["held_out"][label]
            lo, hi = s["goal_rate_ci95"]
            rows.append(
                f"| {name} | {LABELS[label]} | "
                f"{format_number(s['goal_rate'])} [{format_number(lo)}, {format_number(hi)}] | "
                f"{format_number(s['collision_rate'])} | {_ci(s['time_to_goal_s'])} | "
                f"{_ci(s['min_clearance_m'])} | {_ci(s['cross_track_rms_m'])} | {_ci(s['cost'])} |"
            )
    return "\n".join(rows)


def _gain_rows(per: dict[str, dict[str, Any]]) -> str:
    f = format_number
    rows = []
    for name, c in per.items():
        # Sorted, as numbers.json sorts them: the text is the same from either.
        for g in sorted(c["gains"]["box"]):
            lo, hi = c["gains"]["box"][g]
            rows.append(
                f"| {name} | {g} | {f(lo)}–{f(hi)} | {f(c['gains']['spec'][g])} | "
                f"{f(c['gains']['designed'][g]) if 'designed' in c['gains'] else '–'} | "
                f"{f(c['gains']['tuned'][g])} |"
            )
    return "\n".join(rows)


def _margin_rows(per: dict[str, dict[str, Any]]) -> str:
    f = format_number
    rows = []
    for name, c in per.items():
        for label in (k for k in LABELS if k in c["margins"]):
            for ch in ("linear", "angular"):
                m = c["margins"][label][ch]
                rows.append(
                    f"| {name} | {LABELS[label]} | {ch} | "
                    f"{f(m['gain_margin_db'])} | {f(m['phase_margin_deg'])} | "
                    f"{f(m['crossover_rad_s'])} |"
                )
    return "\n".join(rows)


def _verdict(imp: dict[str, Any]) -> str:
    """Whether a paired improvement's 95 % interval lies above 0, below it, or holds it."""
    if imp["low"] is not None and imp["low"] > 0:
        return "excludes_zero"
    if imp["high"] is not None and imp["high"] < 0:
        return "worse"
    return "unclear"


def _text(n: dict[str, Any]) -> str:
    """``report.md``: the template's words, the values and phrases chosen from ``n``."""
    f = format_number
    s, per = n["settings"], n["controllers"]
    values = {
        "filter": s["filter"],
        "scenario": s["scenario"],
        "objective_text": OBJECTIVES[s["objective"]][1],
        "unit": OBJECTIVES[s["objective"]][0],
        "n_tuning": str(s["tuning_seeds"][1] - s["tuning_seeds"][0] + 1),
        "tuning_first": str(s["tuning_seeds"][0]),
        "tuning_last": str(s["tuning_seeds"][1]),
        "n_held": str(s["held_out_seeds"][1] - s["held_out_seeds"][0] + 1),
        "held_first": str(s["held_out_seeds"][0]),
        "held_last": str(s["held_out_seeds"][1]),
        "generations": str(s["generations"]),
        "populations": ", ".join(
            f"{c} {per[c]['tuning']['population']} members" for c in s["controllers"]
        ),
        "seed": str(s["seed"]),
        "gm": f(s["gain_margin_db"]),
        "pm": f(s["phase_margin_deg"]),
        "design_pm": f(s["design_phase_margin_deg"]),
        "gain_rows": _gain_rows(per),
        "held_rows": _held_out_rows(per),
        "margin_rows": _margin_rows(per),
    }
    choices: dict[str, str | bool] = {}
    for c in CONTROLLERS:
        imp = per[c]["held_out"]["improvement"]
        ho = per[c]["held_out"]
        values[f"{c}_gain"] = f(imp["mean"])
        values[f"{c}_gain_lo"] = f(imp["low"])
        values[f"{c}_gain_hi"] = f(imp["high"])
        values[f"{c}_gain_rise"] = f(-imp["mean"])
        values[f"{c}_goal_spec"] = f(ho["spec"]["goal_rate"])
        values[f"{c}_goal_tuned"] = f(ho["tuned"]["goal_rate"])
        values[f"{c}_coll_spec"] = f(ho["spec"]["collision_rate"])
        values[f"{c}_coll_tuned"] = f(ho["tuned"]["collision_rate"])
        values[f"{c}_cost_spec"] = f(per[c]["tuning"]["cost_spec"])
        values[f"{c}_cost_tuned"] = f(per[c]["tuning"]["cost_tuned"])
        choices[f"{c}_improves"] = _verdict(imp)
        choices[f"{c}_margins"] = bool(per[c]["margins_met"])
        choices[f"{c}_goal"] = ho["tuned"]["goal_rate"] > ho["spec"]["goal_rate"]
        if c not in DESIGNED:
            continue
        values[f"{c}_kp_ang_spec"] = f(per[c]["gains"]["spec"]["kp_ang"])
        values[f"{c}_kp_ang_tuned"] = f(per[c]["gains"]["tuned"]["kp_ang"])
        des = per[c]["held_out"]["improvement_designed"]
        values[f"{c}_dgain"] = f(des["mean"])
        values[f"{c}_dgain_lo"] = f(des["low"])
        values[f"{c}_dgain_hi"] = f(des["high"])
        values[f"{c}_dgain_rise"] = f(-des["mean"])
        values[f"{c}_goal_designed"] = f(ho["designed"]["goal_rate"])
        choices[f"{c}_designed"] = _verdict(des)
    choices["designed_margins"] = all(
        abs(m["phase_margin_deg"] - s["design_phase_margin_deg"]) <= 1.0
        for c in DESIGNED
        for m in per[c]["margins"]["designed"].values()
    )
    lower = {
        c: per[c]["gains"]["tuned"]["kp_ang"] < per[c]["gains"]["spec"]["kp_ang"]
        for c in ("p", "pid")  # the two with a heading gain kp_ang
    }
    choices["kp_ang"] = {
        (True, True): "both",
        (True, False): "p_only",
        (False, True): "pid_only",
        (False, False): "neither",
    }[(lower["p"], lower["pid"])]
    return load_template(TEMPLATES / "tuning.md").fill(values, choices)


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``reports/tuning/`` or check it."""
    return report_main(
        NAME,
        build,
        TOLERANCES,
        argv,
        description="Gains tuned by differential evolution through the nonlinear closed loop "
        "(p, pid and pp, DWA filter, clutter worlds), against SPEC's defaults on held-out worlds, "
        "with their margins, stability maps and the optimiser's convergence.",
    )
