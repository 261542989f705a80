"""Driver of ``reports/bode/``: margins, Bode, Nyquist and root loci at the default gains.

Every loop of every controller, continuous and as implemented at dt = 0.02 s, its margins
computed two ways (python-control's ``stability_margins`` and a dense frequency sweep), the
discrete margins' approach to the continuous ones as dt shrinks, and root loci against
``Kp_ang``, ``L_d`` and the actuator gain ``k_act``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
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
from toolbox.reporting import Report, Tolerance, format_number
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


def _pc_small_dt_text(conv: dict[str, Any]) -> str:
    """One paragraph on where python-control's phase margin leaves the sweep's as dt shrinks."""
    gap, ch, dt = python_control_drift(conv)
    if gap < 0.01:
        return (
            "python-control's polynomial method agrees with the sweep's phase margin to "
            f"within {format_number(gap)}° at every dt here."
        )
    return (
        "python-control's polynomial method drifts from the sweep as dt shrinks: at "
        f"dt = {dt} s its phase margin of the {ch} loop is off by {format_number(gap)}°. Its "
        "crossovers are the unit-circle roots of a polynomial with a multiple root at z = 1, "
        "which the root finder resolves ever worse as the poles crowd toward z = 1; the "
        "sweep, which evaluates L on the unit circle directly, does not degrade. Use the "
        "sweep (`toolbox.stability.margins_sweep`) for fast-sampled loops."
    )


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


def _text(n: dict[str, Any], notes: list[str]) -> str:
    f = format_number

    def row(ch: str, key: str, domain: str) -> str:
        d = n[ch][key]["default"][domain]
        gm = d["gain_margin_db"]
        return (
            f"| {key} | {ch} | {domain} | {f(gm)} | {f(d['phase_margin_deg'])} | "
            f"{f(d['crossover_rad_s'])} | {f(d['phase_crossover_rad_s'])} | "
            f"{f(d['delay_margin_s'])} | {f(d['stability_margin'])} |"
        )

    lp = n["linear"]["pid"]["default"]
    ap = n["angular"]["pid"]["default"]
    lines = [
        "# Margins and frequency responses at the default gains",
        "",
        "Generated by `arbiter report bode` (driver `analysis/bode.py`); every number quoted is "
        "in `numbers.json`. Loops come from the CasADi model's linearisation "
        "(`toolbox/linear.py`): continuous L(s) = C(s) P(s), and the discrete L(z) of the RK4 "
        f"step at dt = {DT:g} s with the controller as its code runs. Unity negative feedback; "
        "the linear channel is v_cmd → d, the angular one ω_cmd → α, both far from obstacles "
        "(no avoidance filter, hence no LiDAR, in the loop). Pure pursuit is taken inside the "
        "look-ahead distance (v halved); with curvature steering its heading gain Kp d/L_d is "
        "taken at d = L_d, its largest value.",
        "",
        "| controller | channel | time | GM [dB] | PM [deg] | ω_c [rad/s] | ω_180 [rad/s] | "
        "delay margin [s] | min abs(1 + L) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, _, _, channels in LOOPS:
        for ch in channels:
            for domain in ("continuous", "discrete"):
                lines.append(row(ch, key, domain))
    lines += [
        "",
        "GM is the factor by which the loop gain may grow, from the phase crossovers where "
        "|L| < 1; ∞ when the phase never reaches -180° there. Every continuous loop here is "
        "a second- or third-order loop of relative degree one or two, so its phase never "
        "crosses -180° and its gain margin is infinite: only delay, not gain, can destabilise "
        "it. Sampling changes that: the zero-order hold and the RK4 step add phase lag, and "
        "every discrete loop has a finite gain margin from a phase crossover below the Nyquist "
        f"frequency π/dt = {f(n['nyquist_rad_s'])} rad/s (the PID linear loop "
        f"{f(lp['discrete']['gain_margin_db'])} dB at "
        f"{f(lp['discrete']['phase_crossover_rad_s'])} rad/s). The derivative term's "
        "backward difference is what puts the PID's phase crossover so high; the static-gain "
        f"loops cross at {f(n['linear']['p']['default']['discrete']['phase_crossover_rad_s'])} "
        "rad/s, where the hold's lag meets the plant's -180° asymptote. "
        "Phase margins drop by about ω_c dt/2 (the hold's half-sample delay): for the PID linear "
        f"loop from {f(lp['continuous']['phase_margin_deg'])}° to "
        f"{f(lp['discrete']['phase_margin_deg'])}°, for the angular one from "
        f"{f(ap['continuous']['phase_margin_deg'])}° to {f(ap['discrete']['phase_margin_deg'])}°.",
        "",
        "For a user: at the defaults every loop tolerates a large gain error and, as "
        f"implemented, a pure delay of at least {f(n['min_delay_margin']['delay_margin_s'])} s "
        f"(the weakest loop is {n['min_delay_margin']['loop']}). A sensor or communication "
        "delay well below that is harmless; one approaching it makes the loop ring.",
        "",
        "## Two computations of the margins",
        "",
        "Each margin is computed by python-control's `stability_margins` (polynomial method, "
        "every crossing) and by a dense sweep (20001 log-spaced frequencies, each crossing "
        "refined with Brent's method). The largest relative difference over all loops and "
        f"quantities is {f(n['max_relative_difference'], 2)}, on a discrete loop: "
        "python-control's discrete crossovers are roots of polynomials with multiple roots at "
        "z = 1, which costs it digits; on the continuous loops the largest difference is "
        f"{f(n['max_relative_difference_continuous'], 2)}.",
        "",
        "python-control's known trouble with discrete loops near zero frequency shows here. "
        "The loops have poles at z = 1 (the plant's integrator, and the PID's): the polynomial "
        "whose unit-circle roots are the phase crossovers then has a multiple root at z = 1, "
        "which the root finder returns as a cluster of nearby roots, and some are accepted as "
        f"crossovers: {n['python_control_spurious']['count']} of them here, between "
        f"{f(n['python_control_spurious']['lowest_omega_rad_s'])} and "
        f"{f(n['python_control_spurious']['highest_omega_rad_s'])} rad/s, where |L| is at "
        f"least {f(n['python_control_spurious']['smallest_abs_L'])} (meaningless gain margins "
        "far below 1); evaluating L at z = 1 itself divides by zero. The default "
        "`method='best'` detects the risk and silently changes method with a warning (it "
        "then interpolates a coarse frequency response). The toolbox calls the polynomial "
        "method, records the warnings, and keeps only phase crossovers with |L| < 1 for the "
        "gain margin, the same rule the sweep uses:",
        "",
    ]
    lines += [f"- {note}" for note in notes] or ["- none"]
    dflt = n["linear"]["pid"]["default"]["discrete"]["python_control_default"]
    lines += [
        "",
        "Called as a user would (`stability_margins(L)`), python-control warns "
        f"{dflt['warnings']} time(s) on the discrete PID linear loop and returns "
        f"GM = {f(dflt['gain_margin_db'])} dB and PM = {f(dflt['phase_margin_deg'])}°, which "
        "here happen to agree with the sweep: the fallback saved it.",
        "",
        "## Bode and Nyquist",
        "",
        "![PID](fig_bode_pid.png)",
        "",
        "The sensitivity S is small at low frequency (integral action and the plant's "
        "integrator) and peaks just above the crossover; its largest peak over all loops is "
        f"{f(n['max_sensitivity_peak']['db'])} dB ({n['max_sensitivity_peak']['loop']}), the "
        "inverse of the smallest min |1 + L| in the table: the loops are well damped. T "
        "rolls off above about ω_c, the closed loop's bandwidth. The discrete curves leave "
        "the continuous ones only toward the Nyquist frequency.",
        "",
        "![P](fig_bode_p.png)",
        "",
        "![pure pursuit, seed](fig_bode_pp_seed.png)",
        "",
        "![pure pursuit, curvature](fig_bode_pp_curvature.png)",
        "",
        "![state machine, DRIVE](fig_bode_sm_drive.png)",
        "",
        "![state machine, TURN](fig_bode_sm_turn.png)",
        "",
        "![Nyquist](fig_nyquist.png)",
        "",
        "Every Nyquist curve starts at infinity (the integrators) and passes well to the "
        "right of -1; none encircles it, consistent with the closed loops' stability.",
        "",
        "## Discrete margins in the limit dt → 0",
        "",
        "The sweep's margins, with python-control's phase margin beside them:",
        "",
        "| channel | dt [s] | GM [dB] | PM [deg] | PM, python-control [deg] | ω_c [rad/s] "
        "| delay margin [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for ch in ("linear", "angular"):
        c = n["dt_convergence"][ch]
        for dt, r in c["discrete"].items():
            lines.append(
                f"| {ch} | {dt} | {f(r['gain_margin_db'])} | {f(r['phase_margin_deg'], 5)} | "
                f"{f(r['python_control_phase_margin_deg'], 5)} | "
                f"{f(r['crossover_rad_s'], 5)} | {f(r['delay_margin_s'], 5)} |"
            )
        cc = c["continuous"]
        lines.append(
            f"| {ch} | continuous | {f(cc['gain_margin_db'])} | "
            f"{f(cc['phase_margin_deg'], 5)} | — | {f(cc['crossover_rad_s'], 5)} | "
            f"{f(cc['delay_margin_s'], 5)} |"
        )
    lines += [
        "",
        "![dt convergence](fig_dt_convergence.png)",
        "",
        "Phase margin, crossover and delay margin converge to the continuous values linearly "
        "in dt (the half-sample delay of the hold); the gain margin grows without bound, as "
        "the phase crossover moves out with the Nyquist frequency.",
        "",
        _pc_small_dt_text(n["dt_convergence"]),
        "",
        "## Root loci against parameters",
        "",
        "![root loci](fig_root_loci.png)",
        "",
    ]
    rl = n["root_loci"]
    for name, r in rl.items():
        where = "crosses into the right half-plane" if r["max_real_part"] > 0 else "stays stable"
        lines.append(
            f"- {name}: {where}; the rightmost pole reaches Re λ = {f(r['max_real_part'])} 1/s "
            f"at {f(r['parameter_at_max'])}."
        )
    lines += [
        "",
        "In the angular PID loop the three closed-loop poles sum to -(k + β + k Kd), "
        "whatever Kp_ang: raising Kp_ang moves the complex pair parallel to the imaginary "
        "axis (same decay rate, more oscillatory), while the integrator's pole stays near "
        "the origin. In the approach phase Kp_ang is the heading loop's gain against the "
        "closing rate s*: the locus shows where the heading eigenvalue leaves the left "
        "half-plane when Kp_ang is too small. Against L_d the pure-pursuit (seed) heading "
        "gain 2/L_d falls; at the default speed gain the heading eigenvalues approach the "
        "origin as L_d grows. A slower actuator (small k_act) pulls the poles of both PID "
        "loops toward the origin and, at the small end, turns real poles into complex pairs: "
        "the loops slow down and ring more, "
        + (
            "but stay stable over the whole range."
            if all(r["max_real_part"] < 0 for k, r in rl.items() if k.endswith("k_act"))
            else "and some lose stability within the range."
        ),
        "",
    ]
    return "\n".join(lines)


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
