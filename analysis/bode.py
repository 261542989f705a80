"""Driver of ``reports/bode/``: margins, Bode, Nyquist and root loci at the default gains.

Every loop of every controller, continuous and as implemented at dt = 0.02 s, its margins
computed two ways (python-control's ``stability_margins`` and a dense frequency sweep), the
discrete margins' approach to the continuous ones as dt shrinks, and root loci against
``Kp_ang``, ``L_d`` and the actuator gain ``k_act``.
"""

from __future__ import annotations

import argparse
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from toolbox.harness import report_main
from toolbox.linear import CHANNELS, loop_tf
from toolbox.params import DT, PIDParams, PParams, PurePursuitParams, StateMachineParams
from toolbox.plotting import (
    plot_bode_channels,
    plot_dt_convergence,
    plot_loci,
    plot_nyquist_channels,
)
from toolbox.reporting import Report, Tolerance, format_number, load_template
from toolbox.stability import (
    MarginCheck,
    check_margins,
    dt_convergence,
    frequency_data,
    margins_control_default,
    parameter_loci,
    python_control_drift,
    sensitivity_peak,
    spurious_crossovers,
    weakest_delay_margin,
    worst_difference,
)

NAME = "bode"
#: dt values of the convergence study [s].
DTS = (0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001)
#: Declared once. The sweep refines every crossing with Brent's method to ~1e-14 and is
#: deterministic; python-control's polynomial method finds crossings as roots of polynomials
#: whose multiple roots at z = 1 it perturbs, and its discrete crossovers move in the sixth
#: digit between LAPACK builds, hence the looser bound on its numbers and on the differences.
TOLERANCES = {
    "*.python_control.*": Tolerance(rtol=1e-5, atol=1e-9),
    "*.relative_difference.*": Tolerance(atol=1e-5),
    "*.python_control_default.*": Tolerance(rtol=1e-5, atol=1e-9),
    "*python_control_excluded_crossovers*": Tolerance(rtol=1e-3),  # scattered roots at z = 1
    "python_control_spurious.*": Tolerance(rtol=1e-3),  # the same scattered roots
    "max_relative_difference*": Tolerance(atol=1e-5),
    # python-control at small dt: roots of an ill-conditioned polynomial (a multiple root at
    # z = 1), shown precisely because they are fragile; a LAPACK build may move them a little.
    "dt_convergence.*.python_control_phase_margin_deg": Tolerance(rtol=1e-3),
    "*": Tolerance(rtol=1e-8, atol=1e-12),
}

#: (key, parameters, mode, distance, channels) of every loop at the defaults.
LOOPS: tuple[tuple[str, Any, str | None, tuple[str, ...]], ...] = (
    ("pid", PIDParams(), None, ("linear", "angular")),
    ("p", PParams(), None, ("linear", "angular")),
    ("pp_seed", PurePursuitParams(), None, ("linear", "angular")),
    ("pp_curvature", PurePursuitParams(steering="curvature"), None, ("linear", "angular")),
    ("sm_drive", StateMachineParams(), "drive", ("linear", "angular")),
    ("sm_turn", StateMachineParams(), "turn", ("angular",)),
)


def _loop(params: Any, channel: str, mode: str | None, dt: float | None) -> Any:
    return loop_tf(params, channel, dt=dt, mode=mode)  # type: ignore[arg-type]


def build(args: argparse.Namespace) -> Report:
    """Compute the Bode report."""
    numbers: dict[str, Any] = {"linear": {}, "angular": {}}
    figures: dict[str, Figure] = {}
    notes: list[str] = []
    freq: dict[tuple[str, str], list[Any]] = {}
    # checks["<controller> <channel>"][domain]: the margins of every loop, two ways.
    checks: dict[str, dict[str, MarginCheck]] = {}
    for key, params, mode, channels in LOOPS:
        for ch in channels:
            entry: dict[str, Any] = {}
            for dt in (None, DT):
                domain = "continuous" if dt is None else "discrete"
                loop = _loop(params, ch, mode, dt)
                check = check_margins(loop)
                checks.setdefault(f"{key} {ch}", {})[domain] = check
                entry[domain] = check.as_dict()
                if dt is not None:
                    entry[domain]["python_control_default"] = margins_control_default(loop)
                notes += [f"{key} {ch} {domain}: {n}" for n in check.exclusions + check.warnings]
                freq.setdefault((key, ch), []).append(frequency_data(loop, f"{key}, {ch}"))
            numbers[ch][key] = {"default": entry}
    numbers["max_relative_difference"] = worst_difference(
        c for per in checks.values() for c in per.values()
    )
    for domain in ("continuous", "discrete"):
        numbers[f"max_relative_difference_{domain}"] = worst_difference(
            per[domain] for per in checks.values()
        )
    top, peak = sensitivity_peak(
        {f"{label} {d}": c.sweep for label, per in checks.items() for d, c in per.items()}
    )
    numbers["max_sensitivity_peak"] = {"loop": top, "db": peak}
    numbers["nyquist_rad_s"] = math.pi / DT
    # The delay margin and the spurious crossovers of the loops as implemented (discrete).
    weakest, delay = weakest_delay_margin(
        {label: per["discrete"].sweep for label, per in checks.items()}
    )
    numbers["min_delay_margin"] = {"loop": weakest, "delay_margin_s": delay}
    numbers["python_control_spurious"] = spurious_crossovers(
        per["discrete"].python_control for per in checks.values()
    )

    conv: dict[str, Any] = {}
    studies: dict[str, Any] = {ch: dt_convergence(PIDParams(), ch, DTS) for ch in CHANNELS}
    for ch, study in studies.items():
        conv[ch] = {
            "continuous": study["continuous"],
            "discrete": {f"{dt:g}": row for dt, row in study["discrete"].items()},
        }
    numbers["dt_convergence"] = conv

    loci = parameter_loci()
    numbers["root_loci"] = {
        f"{lc.name} vs {lc.parameter}": {
            "max_real_part": lc.max_real_part,
            "parameter_at_max": lc.parameter_at_max,
        }
        for lc in loci
    }
    for key, _, _, channels in LOOPS:
        figures[f"bode_{key}"] = plot_bode_channels(
            {ch: freq[(key, ch)] for ch in channels},
            f"{key}: loop L, sensitivity S and complementary sensitivity T",
        )
    figures["nyquist"] = plot_nyquist_channels(
        {ch: [fd for (_, c), v in freq.items() if c == ch for fd in v] for ch in CHANNELS},
        "Nyquist plots at the default gains (dotted: negative frequencies)",
    )
    figures["root_loci"] = plot_loci(loci, "Root loci against parameters other than a loop gain")
    figures["dt_convergence"] = plot_dt_convergence(
        studies, "PID at the defaults: discrete margins approach the continuous ones"
    )
    return Report(
        name=NAME,
        text=_text(numbers, notes),
        numbers=numbers,
        figures=figures,
        parameters={
            "dt": DT,
            "dt_convergence": list(DTS),
            "gains": "SPEC defaults",
            "sweep": "20001 log-spaced frequencies from 1e-3 rad/s to 1e3 rad/s or pi/dt",
        },
    )


TEMPLATES = Path(__file__).resolve().parent / "templates"


def _loops() -> list[tuple[str, str]]:
    """(controller, channel) of every loop of the report, in the table's order."""
    return [(key, ch) for key, _, _, channels in LOOPS for ch in channels]


def _converges_linearly(study: dict[str, Any]) -> bool:
    """Whether a study's margins approach the continuous ones linearly in dt, and GM grows.

    Each error to the continuous value, divided by dt, changes by less than 25 % from one dt
    of the study to the next; the gain margin grows at every step as dt shrinks.
    """
    rows = sorted(study["discrete"].items(), key=lambda kv: -float(kv[0]))
    dts = [float(dt) for dt, _ in rows]
    for key in ("phase_margin_deg", "crossover_rad_s", "delay_margin_s"):
        cont = study["continuous"][key]
        slope = [abs(r[key] - cont) / dt for dt, (_, r) in zip(dts, rows, strict=True)]
        if not all(0.8 < b / a < 1.25 for a, b in itertools.pairwise(slope) if a > 0):
            return False
    gm = [float(r["gain_margin_db"]) for _, r in rows]
    return all(b > a for a, b in itertools.pairwise(gm))


def _text(n: dict[str, Any], notes: list[str]) -> str:
    """``report.md``: the template's words, the values and phrases chosen from ``n``."""
    f = format_number

    def row(ch: str, key: str, domain: str) -> str:
        d = n[ch][key]["default"][domain]
        gm = d["gain_margin_db"]
        return (
            f"| {key} | {ch} | {domain} | {f(gm)} | {f(d['phase_margin_deg'])} | "
            f"{f(d['crossover_rad_s'])} | {f(d['phase_crossover_rad_s'])} | "
            f"{f(d['delay_margin_s'])} | {f(d['stability_margin'])} |"
        )

    def convergence_rows(ch: str) -> list[str]:
        c = n["dt_convergence"][ch]
        out = [
            f"| {ch} | {dt} | {f(r['gain_margin_db'])} | {f(r['phase_margin_deg'], 5)} | "
            f"{f(r['python_control_phase_margin_deg'], 5)} | "
            f"{f(r['crossover_rad_s'], 5)} | {f(r['delay_margin_s'], 5)} |"
            for dt, r in c["discrete"].items()
        ]
        cc = c["continuous"]
        out.append(
            f"| {ch} | continuous | {f(cc['gain_margin_db'])} | "
            f"{f(cc['phase_margin_deg'], 5)} | — | {f(cc['crossover_rad_s'], 5)} | "
            f"{f(cc['delay_margin_s'], 5)} |"
        )
        return out

    loops = _loops()
    entry = {(k, ch): n[ch][k]["default"] for k, ch in loops}
    lp, ap = entry[("pid", "linear")], entry[("pid", "angular")]
    discrete = [e["discrete"] for e in entry.values()]
    min_gm = min(float(d["gain_margin_db"]) for d in discrete)
    spur = n["python_control_spurious"]
    dflt = lp["discrete"]["python_control_default"]
    gap, pc_ch, pc_dt = python_control_drift(n["dt_convergence"])
    rl = n["root_loci"]
    locus = load_template(TEMPLATES / "bode_locus.md")
    values = {
        "dt": f"{DT:g}",
        "margin_rows": "\n".join(
            row(ch, key, domain) for key, ch in loops for domain in ("continuous", "discrete")
        ),
        "nyquist_rad_s": f(n["nyquist_rad_s"]),
        "pid_gm": f(lp["discrete"]["gain_margin_db"]),
        "pid_phase_crossover": f(lp["discrete"]["phase_crossover_rad_s"]),
        "p_phase_crossover": f(n["linear"]["p"]["default"]["discrete"]["phase_crossover_rad_s"]),
        "pid_pm_lin_c": f(lp["continuous"]["phase_margin_deg"]),
        "pid_pm_lin_d": f(lp["discrete"]["phase_margin_deg"]),
        "pid_pm_ang_c": f(ap["continuous"]["phase_margin_deg"]),
        "pid_pm_ang_d": f(ap["discrete"]["phase_margin_deg"]),
        "min_gm": f(min_gm),
        "min_delay": f(n["min_delay_margin"]["delay_margin_s"]),
        "weakest_loop": n["min_delay_margin"]["loop"],
        "max_difference": f(n["max_relative_difference"], 2),
        "max_difference_continuous": f(n["max_relative_difference_continuous"], 2),
        "max_difference_discrete": f(n["max_relative_difference_discrete"], 2),
        "notes": "\n".join([f"- {note}" for note in notes] or ["- none"]),
        "default_warnings": str(dflt["warnings"]),
        "default_gm": f(dflt["gain_margin_db"]),
        "default_pm": f(dflt["phase_margin_deg"]),
        "peak_db": f(n["max_sensitivity_peak"]["db"]),
        "peak_loop": n["max_sensitivity_peak"]["loop"],
        "min_stability_margin": f(min(e[d]["stability_margin"] for e in entry.values() for d in e)),
        "convergence_rows": "\n".join(r for ch in CHANNELS for r in convergence_rows(ch)),
        "pc_gap": f(gap),
        "pc_channel": str(pc_ch),
        "pc_dt": str(pc_dt),
        "loci": "\n".join(
            locus.fill(
                {
                    "locus": name,
                    "max_real_part": f(r["max_real_part"]),
                    "parameter_at_max": f(r["parameter_at_max"]),
                },
                {"where": "crosses" if r["max_real_part"] > 0 else "stable"},
            ).rstrip("\n")
            for name, r in rl.items()
        ),
    }
    if spur["count"]:
        values |= {
            "spurious_count": str(spur["count"]),
            "spurious_low": f(spur["lowest_omega_rad_s"]),
            "spurious_high": f(spur["highest_omega_rad_s"]),
            "spurious_abs_L": f(spur["smallest_abs_L"]),
        }

    def half_sample(e: dict[str, Any]) -> bool:
        """The PM lost to sampling is within a factor 2 of the hold's ω_c dt/2."""
        drop = e["continuous"]["phase_margin_deg"] - e["discrete"]["phase_margin_deg"]
        expected = math.degrees(e["discrete"]["crossover_rad_s"] * DT / 2)
        return 0.5 < drop / expected < 2.0

    sweep = lp["discrete"]
    choices: dict[str, str | bool] = {
        "continuous_gm": (
            "infinite"
            if all(math.isinf(float(e["continuous"]["gain_margin_db"])) for e in entry.values())
            else "finite"
        ),
        "discrete_gm": (
            "finite"
            if all(
                math.isfinite(float(d["gain_margin_db"]))
                and float(d["phase_crossover_rad_s"]) < n["nyquist_rad_s"]
                for d in discrete
            )
            else "mixed"
        ),
        "pid_crossover": (
            "higher"
            if float(lp["discrete"]["phase_crossover_rad_s"])
            > float(n["linear"]["p"]["default"]["discrete"]["phase_crossover_rad_s"])
            else "lower"
        ),
        "pm_drop": "half_sample" if half_sample(lp) and half_sample(ap) else "other",
        # A gain error of a factor 4 (12 dB) or more tolerated by every loop is a large one.
        "user_gain": "large"
        if min(float(d["gain_margin_db"]) for d in discrete) >= 12
        else "small",
        "worst_difference": (
            "discrete"
            if n["max_relative_difference_discrete"] >= n["max_relative_difference_continuous"]
            else "continuous"
        ),
        "spurious": spur["count"] > 0,
        "fallback": (
            "agrees"
            if all(
                math.isclose(float(dflt[k]), float(sweep[k]), rel_tol=1e-6)
                for k in ("gain_margin_db", "phase_margin_deg")
            )
            else "differs"
        ),
        # A sensitivity peak below 6 dB (|S| < 2) is the usual bound of a well-damped loop.
        "damping": "well" if n["max_sensitivity_peak"]["db"] < 6.0 else "poorly",
        "nyquist": (
            "clear"
            if min(e[d]["stability_margin"] for e in entry.values() for d in e) > 0.5
            else "close"
        ),
        "convergence": (
            "linear"
            if all(_converges_linearly(n["dt_convergence"][ch]) for ch in CHANNELS)
            else "other"
        ),
        "pc_drift": "agrees" if gap < 0.01 else "drifts",
        "k_act": (
            "stable"
            if all(r["max_real_part"] < 0 for k, r in rl.items() if k.endswith("k_act"))
            else "unstable"
        ),
    }
    return load_template(TEMPLATES / "bode.md").fill(values, choices)


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``reports/bode/`` or check it."""
    return report_main(
        NAME,
        build,
        TOLERANCES,
        argv,
        description="Gain, phase and delay margins of every controller's loops at the default "
        f"gains, continuous and at dt = {DT:g} s (python-control and a dense sweep), Bode of L, "
        "S and T, Nyquist, convergence as dt shrinks, and root loci against Kp_ang, L_d and "
        "k_act.",
    )
