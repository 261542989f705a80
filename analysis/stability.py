"""Driver of ``reports/stability/``: where in SPEC's gain boxes each controller is stable.

Stability maps of the decoupled channels (continuous and as implemented at dt = 0.02 s), the
coupled approach phase in ``s = v/d``, robustness to the guessed plant, and the validation of
all of it against the nonlinear closed loop.
"""

from __future__ import annotations

import argparse
import os
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from toolbox.harness import report_main
from toolbox.linear import CHANNELS, approach_gains, channel_plant, loop_tf
from toolbox.params import (
    DT,
    PIDParams,
    PParams,
    PurePursuitParams,
    RobotParams,
    StateMachineParams,
    gain_box,
)
from toolbox.plotting import plot_slice, plot_stability_map, plot_validation
from toolbox.reporting import Report, Tolerance, format_number
from toolbox.stability import (
    COUNTERFACTUAL,
    EXPLANATIONS,
    HEADINGS,
    VALIDATED,
    FractionEstimate,
    agreement,
    approach_equilibrium,
    approach_indicator,
    approach_limit,
    approach_map,
    box_fraction,
    classifier_crosscheck,
    critical_distance,
    integral_gain_limit,
    margins_sweep,
    nonlinear_map,
    pid_map,
    pid_slices,
    pid_unstable_indicator,
    robustness_map,
    static_unstable_indicator,
    tick_map_crosscheck,
    validate,
    validation_summary,
)
from toolbox.sweep import execute

NAME = "stability"
#: Random gain points per map on which the classifiers are checked against eigenvalues.
CROSSCHECK_POINTS = 20000
#: Random gain points per loop of the one-tick-map cross-check, and their seed.
TICK_MAP_POINTS = 200
TICK_MAP_SEED = 20261216
#: Nonlinear gain maps: grid points per axis, and the maps (law, two gains). Each cell is
#: run from every heading of toolbox.stability.nonlinear.HEADINGS.
NONLINEAR_N = 100
NONLINEAR_MAPS = (
    ("p", "kp_lin", "kp_ang"),
    ("pp_seed", "lookahead", "kp"),
    ("pid", "kp_lin", "ki_lin"),
    ("pid", "kp_ang", "kd_ang"),
)
#: Processes of the nonlinear maps' sweep (each map is one sweep of 30,000 runs).
WORKERS = min(2, os.cpu_count() or 1)
#: Declared once. Every number is deterministic floating point on one machine: the fractions
#: come from bisection to 2^-40 of a line and sums over fixed grids, the eigenvalues from
#: LAPACK, the validation from the seeded batch simulation; the tolerances only absorb
#: last-digit differences between NumPy/LAPACK/CasADi builds. Counts and classes are exact.
TOLERANCES = {
    "validation.*": Tolerance(),
    # Shares of 10,000 cells. A run that reaches the goal tolerance at the time limit may
    # flip between CasADi's C and VM evaluations (equal to 1e-12, not to the bit): 10 cells.
    "nonlinear_maps.*": Tolerance(atol=1e-3),
    "crosscheck.*": Tolerance(),
    # Eigenvalues of nearly double poles near z = 1 carry round-off of order 1e-12.
    "tick_map.*.max_pole_distance": Tolerance(atol=1e-9),
    "*": Tolerance(rtol=1e-7, atol=1e-12),
}


def _fr(est: FractionEstimate) -> dict[str, Any]:
    return est.as_dict()


def _eig(values: Any) -> dict[str, list[float]]:
    v = np.sort_complex(np.asarray(values).reshape(-1))
    return {"real": [float(x) for x in v.real], "imag": [float(x) for x in v.imag]}


def _grid(maps: list[tuple[str, Any]], cols: int, title: str) -> Figure:
    rows = -(-len(maps) // cols)
    fig = Figure(figsize=(5.2 * cols, 4.2 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, (_, m) in zip(axes.flat, maps, strict=False):
        plot_stability_map(m, ax=ax)
    for ax in list(axes.flat)[len(maps) :]:
        ax.set_visible(False)
    fig.suptitle(title)
    return fig


def _validate(controller: str) -> Any:
    """The nonlinear validation of one controller (a module-level job for the executor)."""
    return validate(controller, seed=11)


def build(args: argparse.Namespace) -> Report:
    """Compute the stability report."""
    rng = np.random.default_rng(20240604)
    numbers: dict[str, Any] = {}
    figures: dict[str, Figure] = {}

    # ---- the plant, derived ---------------------------------------------------------------
    plants = {}
    for ch in ("linear", "angular"):
        pc = channel_plant(ch)
        pd = channel_plant(ch, dt=DT)
        plants[ch] = {
            "continuous": {"num": list(pc.num[0][0]), "den": list(pc.den[0][0])},
            "discrete": {"num": list(pd.num[0][0]), "den": list(pd.den[0][0])},
        }
    numbers["plant"] = plants
    robot, sm_params = RobotParams(), StateMachineParams()
    numbers["parameters"] = {
        "k_act": robot.k_act,
        "beta_lin": robot.beta_lin,
        "beta_ang": robot.beta_ang,
        "v_max": robot.v_max,
        "omega_max": robot.omega_max,
        "turning_radius_at_clamps_m": robot.v_max / robot.omega_max,
        "goal_tolerance_m": robot.goal_tolerance,
        "dt": DT,
        "sm_tol_rad": sm_params.tol,
        "sm_k_drive_ang": sm_params.k_drive_ang,
    }

    # ---- decoupled maps over the gain boxes -----------------------------------------------
    pid_box = gain_box(PIDParams)
    for ch in CHANNELS:
        suffix = "lin" if ch == "linear" else "ang"
        box = {k: pid_box[k] for k in (f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}")}
        entry: dict[str, Any] = {"unstable_fraction": {}, "fraction_estimate": {}}
        for dt in (None, DT):
            domain = "continuous" if dt is None else "discrete"
            est = box_fraction(pid_unstable_indicator(ch, dt), box, line=f"kp_{suffix}")
            entry["unstable_fraction"][domain] = est.value
            entry["fraction_estimate"][domain] = _fr(est)
        numbers[ch] = {"pid": entry}
    # Where the linear channel's integral gain becomes too large, at Kd = 0 and the lowest Kp:
    # the bound Ki/Kp read off the classifier (Routh gives k + β).
    kp0 = pid_box["kp_lin"][0]
    ki_crit = integral_gain_limit("linear", kp0)
    numbers["linear"]["pid"]["critical_ki_over_kp_at_kd0"] = ki_crit / kp0
    decoupled: dict[str, Any] = {}
    for ctrl, params_type, line in (
        ("p", PParams, "kp_ang"),
        ("pp_seed", PurePursuitParams, "lookahead"),
        ("pp_curvature", PurePursuitParams, "lookahead"),
    ):
        box = gain_box(params_type)
        decoupled[ctrl] = {}
        for dt in (None, DT):
            domain = "continuous" if dt is None else "discrete"
            est = box_fraction(static_unstable_indicator(ctrl, dt), box, line=line)
            decoupled[ctrl][domain] = _fr(est)
    numbers["decoupled"] = decoupled

    maps = {}
    for ch, suffix in (("linear", "lin"), ("angular", "ang")):
        panel = []
        for dt in (None, DT):
            for x, y in (("kp", "ki"), ("kp", "kd"), ("ki", "kd")):
                m = pid_map(ch, f"{x}_{suffix}", f"{y}_{suffix}", dt=dt)  # type: ignore[arg-type]
                panel.append((f"{x}{y}", m))
                maps[(ch, dt, x, y)] = m
        figures[f"maps_{ch}_pid"] = _grid(
            panel, 3, f"PID {ch} channel: top continuous, bottom discrete (dt = {DT:g} s)"
        )
    slices = pid_slices("linear", dt=DT) + pid_slices("angular", dt=DT)
    fig = Figure(figsize=(14.0, 7.0), layout="constrained")
    for ax, s in zip(fig.subplots(2, 3).flat, slices, strict=True):
        plot_slice(s, ax=ax)
    fig.suptitle("Slices through the SPEC defaults: slowest closed-loop mode along each gain")
    figures["slices"] = fig
    numbers["slices"] = {}
    for s in slices:
        cont, disc = s.at_default()
        numbers["slices"][f"{s.channel}.{s.name}"] = {
            "default_continuous": cont,
            "default_discrete": disc,
        }
    numbers["crosscheck"] = classifier_crosscheck(rng, CROSSCHECK_POINTS, dt=DT)
    # Its own generator: the draws of everything after it stay as they were.
    numbers["tick_map"] = tick_map_crosscheck(
        np.random.default_rng(TICK_MAP_SEED), TICK_MAP_POINTS, dt=DT
    )

    # ---- coupled approach phase -----------------------------------------------------------
    coupled: dict[str, Any] = {}
    amaps = []
    for law, params in (
        ("p", PParams()),
        ("pp_seed", PurePursuitParams()),
        ("pp_curvature", PurePursuitParams(steering="curvature")),
    ):
        params_type = PParams if law == "p" else PurePursuitParams
        box = gain_box(params_type)
        names = list(box)
        # Lines along the speed gain cross both boundaries: the existence of the equilibrium
        # (a limit on the speed gain) and the heading condition.
        speed = "kp_lin" if law == "p" else "kp"
        none = box_fraction(approach_indicator(law, "no_equilibrium"), box, line=speed)
        uns = box_fraction(approach_indicator(law, "unstable"), box, line=speed)
        _, gains = approach_gains(params)
        res = approach_equilibrium(law, dict(zip(names, gains, strict=True)))
        coupled[law] = {
            "no_equilibrium_fraction": none.value,
            "unstable_fraction": uns.value,
            "fraction_estimate": {"no_equilibrium": _fr(none), "unstable": _fr(uns)},
            "default": {
                "exists": bool(res.exists),
                "stable": bool(res.stable),
                "s": float(res.s),
                "eigenvalues": _eig(res.eigenvalues),
            },
        }
        amaps.append((law, approach_map(law)))
    curvature = PurePursuitParams(steering="curvature")
    coupled["pp_curvature"]["default"]["critical_distance_m"] = critical_distance(curvature)
    # The largest speed gain with an approach equilibrium (the distance loop not underdamped).
    coupled["p"]["kp_lin_limit"] = approach_limit("p", "kp_lin", {"kp_ang": 4.0}, 0.1, 5.0)
    coupled["pp_seed"]["kp_limit"] = approach_limit("pp_seed", "kp", {"lookahead": 0.5}, 0.1, 3.0)
    sm = StateMachineParams()
    law, gains = approach_gains(sm)
    res = approach_equilibrium(law, {"k_drive_lin": gains[0], "k_drive_ang": gains[1]})
    eig = _eig(res.eigenvalues)
    slow = max(eig["real"])
    coupled["sm_drive"] = {
        "exists": bool(res.exists),
        "stable": bool(res.stable),
        "s": float(res.s),
        "eigenvalues": eig,
        "slow_time_constant_s": -1.0 / slow,
        "distance_time_constant_s": 1.0 / float(res.s),
    }
    numbers["coupled"] = coupled
    figures["coupled"] = _grid(amaps, 3, "Approach phase in s = v/d (at the goal)")

    # ---- robustness to the guessed plant --------------------------------------------------
    robust: dict[str, Any] = {}
    rmaps = []
    for loop, dt in (
        ("pid_linear", DT),
        ("pid_angular", DT),
        ("p", None),
        ("pp_seed", None),
        ("sm_drive", None),
    ):
        m = robustness_map(loop, dt=dt)
        key = loop if dt is None else f"{loop}_discrete"
        robust[key] = {"grid": list(m.stable.shape), "unstable_share": m.unstable_share}
        if m.exists is not None:
            robust[key]["no_equilibrium_share"] = m.no_equilibrium_share
        rmaps.append((key, m))
    numbers["robustness"] = robust
    figures["robustness"] = _grid(
        rmaps, 3, "Default gains over the guessed plant: k_act in [1, 20] 1/s, drag in [0, 1] 1/s"
    )

    # ---- nonlinear validation -------------------------------------------------------------
    # One job of the sweep executor per controller (each a batch and its re-runs).
    vals = dict(zip(VALIDATED, execute(_validate, list(VALIDATED), workers=WORKERS), strict=True))
    numbers["validation"] = {
        **validation_summary(vals),
        "settings": {
            "goal_distance_m": 3.0,
            "initial_heading_error_deg": 60.0,
            "t_max_s": 90.0,
            "final_window_s": 10.0,
            "simulator_goal_tolerance_m": 1e-6,
            "boundary_neighbourhood_share": 0.025,
            "crosscheck_points": CROSSCHECK_POINTS,
        },
    }
    fig = Figure(figsize=(17.0, 9.5), layout="constrained")
    axes = fig.subplots(2, 3)
    plot_validation(vals["p"], amaps[0][1], ax=axes[0, 0])
    plot_validation(vals["pp_seed"], amaps[1][1], ax=axes[0, 1])
    plot_validation(vals["pp_curvature"], amaps[2][1], ax=axes[0, 2])
    plot_validation(vals["pid"], maps[("linear", DT, "kp", "ki")], ax=axes[1, 0])
    plot_validation(
        vals["pid"], maps[("angular", DT, "kp", "ki")], ax=axes[1, 1], x="kp_ang", y="ki_ang"
    )
    plot_validation(vals["sm"], None, ax=axes[1, 2], x="tol", y="tol")
    fig.suptitle("Nonlinear runs over the linear maps (standard start: goal 3 m away, 60° off)")
    figures["validation"] = fig
    table = [
        "# Every disagreement of the nonlinear validation, with its explanation",
        "",
        "Generated with `reports/stability/report.md`. Columns: the gain point, the linear "
        "prediction, the nonlinear class, the explanation (see the report), and the evidence: "
        "how far the linear distance loop passes the goal [m], how far the robot passed it "
        "[m], its distance at the end [m], the shares of ticks with the speed and turn-rate "
        "commands clamped, |α| when it first came within 0.5 m and its largest value between "
        "1 mm and 0.1 m from the goal [rad].",
        "",
        "| controller | gains | predicted | observed | explanation | linear pass | passed | "
        "final d | v clamped | ω clamped | α at 0.5 m | α near goal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c, v in vals.items():
        r, p = v.runs, v.prediction
        for i in np.flatnonzero(~v.agree):
            g = ", ".join(f"{k} = {v.points[k][i]:.3g}" for k in v.points)
            table.append(
                f"| {c} | {g} | {p.cls[i]} | {r.cls[i]} | {v.explanation[i]} | "
                f"{p.linear_overshoot_m[i]:.3g} | {r.passed_m[i]:.3g} | "
                f"{r.final_distance_m[i]:.3g} | {r.saturated_v[i]:.2f} | "
                f"{r.saturated_omega[i]:.2f} | {r.arrival_heading_rad[i]:.2f} | "
                f"{r.near_goal_heading_rad[i]:.2f} |"
            )
    files = {"disagreements.md": "\n".join(table) + "\n"}

    # ---- nonlinear gain maps --------------------------------------------------------------
    nonlinear: dict[str, Any] = {}
    panels: list[tuple[str, Any]] = []
    linear_panels: list[tuple[str, Any]] = []
    for law, x_name, y_name in NONLINEAR_MAPS:
        nm = nonlinear_map(law, x_name, y_name, n=NONLINEAR_N, workers=WORKERS)
        if law == "pid":
            channel = "linear" if x_name.endswith("_lin") else "angular"
            lm = pid_map(channel, x_name, y_name, dt=DT, n=NONLINEAR_N)  # type: ignore[arg-type]
        else:
            lm = approach_map(law, n=NONLINEAR_N)
        key = f"{law}.{x_name}.{y_name}"
        nonlinear[key] = {
            **agreement(nm, lm),
            "linear_verdict": "discrete channel (Jury)" if law == "pid" else "approach equilibrium",
            "reached_share_by_heading": {
                f"{h:g}": float(nm.reached[..., j].mean()) for j, h in enumerate(nm.headings)
            },
        }
        panels.append((key, nm.as_map()))
        linear_panels.append((key, lm))
    numbers["nonlinear_maps"] = {
        "maps": nonlinear,
        "settings": {
            "grid": NONLINEAR_N,
            "headings_deg": list(HEADINGS),
            "goal_distance_m": 3.0,
            "t_max_s": 30.0,
            "runs": NONLINEAR_N * NONLINEAR_N * len(HEADINGS) * len(NONLINEAR_MAPS),
        },
    }
    figures["nonlinear_maps"] = _grid(
        panels + linear_panels,
        len(NONLINEAR_MAPS),
        f"Top: the nonlinear loop ({NONLINEAR_N} x {NONLINEAR_N} gains, goal reached from "
        f"{len(HEADINGS)} headings); bottom: the linear verdict on the same grid",
    )

    # Margins at the defaults are in the Bode report; the headline ones are repeated here.
    for ch in CHANNELS:
        numbers[ch]["pid"]["default"] = {}
        for dt in (None, DT):
            domain = "continuous" if dt is None else "discrete"
            mg = margins_sweep(loop_tf(PIDParams(), ch, dt=dt))
            numbers[ch]["pid"]["default"][domain] = {
                k: v
                for k, v in mg.as_dict().items()
                if k in ("gain_margin_db", "phase_margin_deg", "crossover_rad_s", "delay_margin_s")
            }

    text = _text(numbers, vals)
    return Report(
        name=NAME,
        text=text,
        numbers=numbers,
        figures=figures,
        files=files,
        parameters={
            "dt": DT,
            "robot": "SPEC defaults",
            "validation": {
                "start": "goal 3 m away, 60 deg off the initial heading, at rest",
                "t_max_s": 90.0,
                "simulator_goal_tolerance_m": 1e-6,
                "class_tolerance_m": RobotParams().goal_tolerance,
                "points_per_controller": 256,
                "seed": 11,
            },
            "crosscheck_seed": 20240604,
        },
    )


def _cplx(eig: dict[str, list[float]]) -> str:
    f = format_number
    out = []
    for re, im in zip(eig["real"], eig["imag"], strict=True):
        if im > 0:
            continue
        out.append(f(re) if im == 0 else f"{f(re)} ± {f(-im)}j")
    return ", ".join(out)


def _text(n: dict[str, Any], vals: dict[str, Any]) -> str:
    f = format_number
    prm = n["parameters"]
    lp, ap = n["linear"]["pid"], n["angular"]["pid"]
    lfe = lp["fraction_estimate"]
    c = n["coupled"]
    v = n["validation"]
    vs = v["settings"]
    sm = c["sm_drive"]
    pc = n["plant"]["linear"]["continuous"]
    lines = [
        "# Stability over SPEC's gain ranges, and what the nonlinear loop makes of it",
        "",
        "Generated by `arbiter report stability` (driver `analysis/stability.py`). Every "
        "number quoted is in `numbers.json`; every loop is derived from the CasADi model and "
        "the controllers' CasADi laws (`toolbox/linear/`): the plants from the Jacobian of the "
        "very RK4 step the simulator takes, the controllers' gains from the Jacobians of the "
        f"laws their code runs, at dt = {f(prm['dt'])} s.",
        "",
        "## The plant",
        "",
        "Both channels, linearised at rest with the goal straight ahead and far from obstacles, "
        f"have the plant k_act/(s(s + k_act + β)): for SPEC's k_act = {f(prm['k_act'])} 1/s "
        f"and β = {f(prm['beta_lin'])} 1/s the derived denominator is s² + {f(pc['den'][1], 4)} s "
        f"and the numerator {f(pc['num'][-1], 4)}, an integrator (position from speed) in "
        "series with the first-order actuator. The LiDAR's 10 Hz hold is left out of every "
        "loop analysed here, and this is why: far from obstacles every avoidance filter "
        "passes the command through, so the loop closes through the pose, sampled every tick, "
        "and never through the scan. Near obstacles a filter's obstacle terms see a "
        "sample-and-hold of five ticks; that loop would be analysed lifted to the scan "
        "period, which is beyond these maps.",
        "",
        "## PID: where the decoupled channels are unstable",
        "",
        "| channel | unstable share, continuous | unstable share, discrete (as implemented) |",
        "|---|---|---|",
        f"| linear (v → d) | {f(lp['unstable_fraction']['continuous'])} | "
        f"{f(lp['unstable_fraction']['discrete'])} |",
        f"| angular (ω → α) | {f(ap['unstable_fraction']['continuous'])} | "
        f"{f(ap['unstable_fraction']['discrete'])} |",
        "",
        "Each share is the volume of the Kp × Ki × Kd box where the loop is unstable. It is "
        "integrated line by line along Kp: on each line the Routh-Hurwitz (continuous) or "
        "Schur-Cohn-Jury (discrete) verdict is located by bisection to 2⁻⁴⁰ of the line, and "
        "the lines sit on a midpoint grid over (Ki, Kd), doubled until two grids agree to half "
        "a unit of the third significant digit. For the linear channel the final grid has "
        f"{lfe['continuous']['outer_midpoints_per_axis']}² lines, with an error estimate of "
        f"{f(lfe['continuous']['error_estimate'], 2)} (continuous) and "
        f"{f(lfe['discrete']['error_estimate'], 2)} (discrete). Ki = 0 is the reduced loop "
        "without the integrator, not a pole at the origin. On "
        f"{vs['crosscheck_points']} random points per map, the closed-form verdicts and the "
        "eigenvalues of stacked companion matrices disagree on "
        f"{sum(x['disagreements'] for x in n['crosscheck'].values())} points in all. The "
        "closed loops as implemented are also the Jacobian of the simulator's one-tick map "
        "(law, clamp and RK4 in one CasADi Function): on "
        f"{TICK_MAP_POINTS} random gain points for each of {len(n['tick_map'])} loops, its "
        "eigenvalues and the roots of 1 + C(z) P(z) lie within "
        f"{f(max(x['max_pole_distance'] for x in n['tick_map'].values()), 2)} of each other.",
        "",
        "The unstable corner of the linear channel is small Kp with large Ki: the continuous "
        "cubic s³ + (k + β + k Kd) s² + k Kp s + k Ki is stable iff Ki < Kp (k + β + k Kd). "
        "Without derivative action the integral gain may be at most "
        f"{f(lp['critical_ki_over_kp_at_kd0'])} times the proportional one (read off the "
        "classifier), and only the lowest Kp of the range come near that. Sampling as "
        "implemented makes the corner "
        f"{f(lp['unstable_fraction']['discrete'] / lp['unstable_fraction']['continuous'])} "
        "times larger: the hold's half-sample delay costs phase. The angular channel's Kp "
        "range starts at 0.5 1/s, which "
        + (
            "keeps every Ki of its box below that bound: no point is unstable, continuous or "
            "discrete."
            if ap["unstable_fraction"]["continuous"] == 0
            and ap["unstable_fraction"]["discrete"] == 0
            else "does not keep every Ki of its box below that bound: a share "
            f"{f(ap['unstable_fraction']['continuous'])} (continuous) and "
            f"{f(ap['unstable_fraction']['discrete'])} (discrete) is unstable."
        )
        + " P, pure pursuit and the state machine put static gains on these second-order "
        "loops: "
        + (
            "none of their decoupled loops is unstable anywhere in their boxes"
            if all(
                n["decoupled"][c]["discrete"]["value"] == 0
                for c in ("p", "pp_seed", "pp_curvature")
            )
            else "their decoupled loops are unstable on part of their boxes"
        )
        + " (shares "
        f"{f(n['decoupled']['p']['discrete']['value'])}, "
        f"{f(n['decoupled']['pp_seed']['discrete']['value'])} and "
        f"{f(n['decoupled']['pp_curvature']['discrete']['value'])} as implemented, for P and "
        "pure pursuit with seed and curvature steering). Their trouble lies in the coupling "
        "near the goal, below.",
        "",
        "![linear PID maps](fig_maps_linear_pid.png)",
        "",
        "![angular PID maps](fig_maps_angular_pid.png)",
        "",
        "![slices](fig_slices.png)",
        "",
        "In the maps the colour is the slowest closed-loop mode. Any Ki > 0 adds a slow pole "
        "near -Ki/Kp, which is why the maps turn pale just above Ki = 0: at the defaults the "
        f"slowest linear-channel mode decays at only "
        f"{f(-n['slices']['linear.kp_lin']['default_discrete'])} 1/s, the integrator "
        "slowly removing what the proportional part left.",
        "",
        "## The approach phase: the heading loop must beat the closing rate",
        "",
        "Near the goal the heading error obeys α̇ = -ω + v sin(α)/d: the distance loop "
        "drives the term v/d, so the two loops interact. In s = v/d the closed loop near the "
        "goal is autonomous in (s, α, ω) (derived by the chain rule from the CasADi model). "
        "With α = 0, ṡ = s² - (k + β) s + k Kp_lin for P control: an approach rate exists only "
        "when (k + β)² >= 4 k Kp_lin, i.e. when the distance loop is not underdamped; "
        "otherwise the robot overshoots the goal. At the equilibrium the heading sub-loop "
        "is stable iff k Kp_ang > s* (k + β): the heading must turn faster than the distance "
        "closes.",
        "",
        "| controller | no approach equilibrium (share of box) | equilibrium unstable (share) |",
        "|---|---|---|",
    ]
    for law, label in (
        ("p", "P"),
        ("pp_seed", "pure pursuit, seed"),
        ("pp_curvature", "pure pursuit, curvature"),
    ):
        lines.append(
            f"| {label} | {f(c[law]['no_equilibrium_fraction'])} | "
            f"{f(c[law]['unstable_fraction'])} |"
        )
    lines += [
        "",
        "![approach maps](fig_coupled.png)",
        "",
        f"{f(c['p']['no_equilibrium_fraction'])} of P's box has no approach equilibrium: "
        f"every Kp_lin above {f(c['p']['kp_lin_limit'])} 1/s makes the distance loop "
        "underdamped. Pure pursuit halves its speed gain inside L_d, which moves that limit "
        f"to Kp = {f(c['pp_seed']['kp_limit'])} 1/s and leaves only the top of its range "
        "without one. With seed steering (ω = 2 sin α / L_d) the heading gain 2/L_d is fixed, "
        "so long look-ahead distances with fast approaches lose the race to the closing rate. "
        "With curvature steering (ω = v κ) the heading gain is proportional to v, hence to d, "
        "and vanishes at the goal: "
        + (
            "wherever an equilibrium exists it is unstable at the goal. "
            if abs(
                c["pp_curvature"]["unstable_fraction"]
                + c["pp_curvature"]["no_equilibrium_fraction"]
                - 1.0
            )
            < 1e-9
            else "its equilibrium is unstable at the goal on "
            f"{f(c['pp_curvature']['unstable_fraction'])} of the box. "
        )
        + "At the default gains its heading loop is lost inside "
        f"{f(c['pp_curvature']['default']['critical_distance_m'])} m of the goal.",
        "",
        "Eigenvalues of the approach phase at the defaults [1/s]:",
        "",
        "| controller | s* = v/d [1/s] | eigenvalues [1/s] |",
        "|---|---|---|",
        f"| P | {f(c['p']['default']['s'])} | {_cplx(c['p']['default']['eigenvalues'])} |",
        f"| pure pursuit, seed | {f(c['pp_seed']['default']['s'])} | "
        f"{_cplx(c['pp_seed']['default']['eigenvalues'])} |",
        f"| pure pursuit, curvature | {f(c['pp_curvature']['default']['s'])} | "
        f"{_cplx(c['pp_curvature']['default']['eigenvalues'])} |",
        f"| state machine, DRIVE | {f(sm['s'])} | {_cplx(sm['eigenvalues'])} |",
        "",
        "In each row one real eigenvalue, -√((k + β)² - 4 k K_v) with K_v the speed gain near "
        "the goal (Kp/2 for pure pursuit), is the distance mode; the other two are the "
        "heading loop. At the P and pure-pursuit (seed) defaults the "
        "heading pair is complex and well damped. The state machine's DRIVE mode is the "
        "telling one: its heading gain of "
        f"{f(prm['sm_k_drive_ang'])} 1/s only just beats the closing rate s* = {f(sm['s'])} "
        "1/s (k · k_drive_ang against s* (k + β)), so its slow heading eigenvalue is "
        f"{f(max(sm['eigenvalues']['real']))} 1/s, a time constant of "
        f"{f(sm['slow_time_constant_s'])} s against {f(sm['distance_time_constant_s'])} s for "
        "the distance. For a user: a heading error present when DRIVE starts hardly decays "
        "before the robot arrives, so the robot curves into the goal with the heading error "
        f"it had (up to tol = {f(prm['sm_tol_rad'])} rad) rather than straightening up. Pure "
        "pursuit with curvature steering has a positive eigenvalue equal to s*: at the goal "
        "its steering does nothing, a lateral offset is never removed, and the robot passes "
        "the goal beside it.",
        "",
        "## Robustness to the guessed plant",
        "",
        "k_act and the drag are SPEC choices, not measurements. Over k_act in [1, 20] 1/s and "
        "drag in [0, 1] 1/s (both drags equal), at the default gains:",
        "",
        "| loop | share with an unstable equilibrium / loop | share without approach equilibrium |",
        "|---|---|---|",
    ]
    for key, r in n["robustness"].items():
        lines.append(
            f"| {key} | {f(r['unstable_share'])} | {f(r.get('no_equilibrium_share', 0.0))} |"
        )
    rob = n["robustness"]
    lines += [
        "",
        "![robustness](fig_robustness.png)",
        "",
        f"(Shares of the {rob['p']['grid'][0]} × {rob['p']['grid'][1]} grid over the "
        "rectangle.) "
        + (
            "The decoupled PID loops stay stable over the whole rectangle."
            if rob["pid_linear_discrete"]["unstable_share"] == 0
            and rob["pid_angular_discrete"]["unstable_share"] == 0
            else "The decoupled PID loops lose stability on "
            f"{f(rob['pid_linear_discrete']['unstable_share'])} (linear) and "
            f"{f(rob['pid_angular_discrete']['unstable_share'])} (angular) of the rectangle."
        )
        + " The approach phase is where the guess matters: a slower actuator (small k_act) "
        "makes the distance loop underdamped at the default Kp_lin, and the state machine's "
        "DRIVE mode, whose heading loop barely wins at SPEC's plant, loses it on "
        f"{f(rob['sm_drive']['unstable_share'])} of the rectangle, right next to SPEC's "
        f"values: if the real actuator is slower than about {f(prm['k_act'])} 1/s, DRIVE's "
        "heading error grows near the goal.",
        "",
        "## Validation against the nonlinear closed loop",
        "",
        f"{v['points']} gain points ("
        + " / ".join(str(vc["points"]) for vc in v["per_controller"].values())
        + " for "
        + ", ".join(v["per_controller"])
        + "), half of each box spread by a scrambled Sobol sequence and half where the "
        "predicted class changes within "
        f"{f(100 * vs['boundary_neighbourhood_share'])} % of the box, were simulated with the "
        "full nonlinear loop (clamps, anti-windup, the controllers' own code), one batch per "
        f"controller, from the standard start: at rest, goal {f(vs['goal_distance_m'])} m "
        f"away, {f(vs['initial_heading_error_deg'])}° off the heading. The state machine has no "
        "SPEC gain range; all its points spread over its switching threshold tol. Nothing "
        f"ends a run early (simulator goal tolerance {f(vs['simulator_goal_tolerance_m'])} m, "
        f"no stall detection, {f(vs['t_max_s'])} s), so that an overshoot or an orbit is seen "
        "rather than cut off when the robot first nears the goal. Over the final "
        f"{f(vs['final_window_s'])} s a run is converged when it stays within "
        f"{f(prm['goal_tolerance_m'])} m (SPEC's goal tolerance) and never passed the goal by "
        "more, overshooting when it passed it and then stayed, oscillating when it never "
        "stays, diverged when it ends farther than it started. The prediction: diverged when a "
        "decoupled loop is unstable as implemented, overshooting when the linear distance loop "
        "(the code's controller on the RK4 plant, no clamps, from rest) passes the goal by "
        "more than the tolerance, oscillating when the approach equilibrium exists but is "
        "unstable, converged otherwise.",
        "",
        f"Agreement: {f(v['agreement'])} of all points ({v['disagreements']} disagreements, "
        f"{v['unexplained']} unexplained). Where the linear analysis predicts convergence the "
        f"nonlinear loop converges in {v['predicted_converged_confirmed']} of "
        f"{v['predicted_converged']} points.",
        "",
        "| controller | points | agreement | reached the tolerance at some time | "
        "predicted → observed |",
        "|---|---|---|---|---|",
    ]
    for c_, vc in v["per_controller"].items():
        pairs = ", ".join(f"{k}: {m}" for k, m in vc["predicted_vs_observed"].items())
        lines.append(
            f"| {c_} | {vc['points']} | {f(vc['agreement'])} | "
            f"{f(vc['reached_goal_tolerance'])} | {pairs} |"
        )
    lines += [
        "",
        "(The fourth column is the share of runs that came within the goal tolerance at some "
        "time: there a run with SPEC's settings would have stopped and reported the goal.)",
        "",
        "![validation](fig_validation.png)",
        "",
        "Every disagreement carries an explanation, listed point by point with its evidence "
        "in `disagreements.md`. Those marked re-run are established by re-running the "
        "disagreeing points (one batch each) with that nonlinearity removed (no clamps, or "
        "started facing the goal, or both, or no anti-windup) and seeing the predicted class "
        "appear; the others by the diagnostics their text names:",
        "",
        "| explanation | established by | count | meaning |",
        "|---|---|---|---|",
    ]
    counts: Counter[str] = Counter()
    for vc in v["per_controller"].values():
        counts.update(vc["explanations"])
    for key, text in EXPLANATIONS.items():
        if counts.get(key):
            how = "re-run" if key in COUNTERFACTUAL else "diagnostics"
            lines.append(f"| {key} | {how} | {counts[key]} | {text} |")
    lines += [
        "",
        "What this means for a user. Where the linear analysis predicts a clean approach, "
        "the robot gets one, except where the clamps or the initial heading error carry it "
        "elsewhere. The predicted overshoot is real, but the robot cannot drive through the "
        "goal and back as the signed linear channel does: it only drives forward "
        "(v = Kp d >= 0), so an overshoot becomes a U-turn, and with the clamps the U-turn "
        "ends in an orbit of the goal near the turning radius v_max/ω_max = "
        f"{f(prm['turning_radius_at_clamps_m'])} m. The PID fares worst: it integrates the "
        "distance d, which is never negative, so its integral only winds up and leaves a "
        "residual speed Ki ∫d dt at the goal; it stops only by passing within the goal "
        "tolerance, which it does on the first pass in most runs (fourth column). A heading "
        "loop predicted to lose at the goal mostly still gets there: the heading error grows "
        "but settles at a finite offset and the robot spirals in (or grows too slowly to "
        "matter); with curvature steering it does not, and the robot passes the goal. "
        f"Keep Kp_lin below {f(c['p']['kp_lin_limit'])} "
        f"1/s (P and the state machine) or Kp below {f(c['pp_seed']['kp_limit'])} 1/s (pure "
        "pursuit) and the approach is overdamped; keep k Kp_ang above s* (k + β) and the "
        "heading converges.",
        "",
    ]
    lines += _nonlinear_text(n["nonlinear_maps"])
    return "\n".join(lines)


def _nonlinear_text(nl: dict[str, Any]) -> list[str]:
    f = format_number
    st = nl["settings"]
    lines = [
        "## Nonlinear gain maps",
        "",
        f"The question the linear maps stand for, asked of the simulator over the same boxes: "
        f"{st['grid']} x {st['grid']} gain points per map, each run from rest with the goal "
        f"{f(st['goal_distance_m'])} m away at "
        + ", ".join(f"{f(h)}°" for h in st["headings_deg"])
        + f" from the initial heading ({st['runs']:,} runs in all, through `toolbox.sweep` with "
        f"metrics only). A cell reaches when every run came within SPEC's goal tolerance "
        f"within {f(st['t_max_s'])} s. The linear verdict beside it is the one the maps above "
        "draw: the discrete PID channel (Jury) and, for P and pure pursuit, a stable approach "
        "equilibrium in s = v/d.",
        "",
        "| map | linear verdict | stable (linear) | reaches (nonlinear) | agree | linear only "
        "| nonlinear only | reached by heading |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, m in nl["maps"].items():
        by = ", ".join(f"{h}°: {f(v)}" for h, v in m["reached_share_by_heading"].items())
        lines.append(
            f"| {key} | {m['linear_verdict']} | {f(m['stable_linear'])} | "
            f"{f(m['stable_nonlinear'])} | {f(m['agree'])} | {f(m['linear_only'])} | "
            f"{f(m['nonlinear_only'])} | {by} |"
        )
    best = max(nl["maps"].items(), key=lambda kv: kv[1]["agree"])
    lines += [
        "",
        f"The maps agree best for {best[0]} ({f(best[1]['agree'])} of the cells). Where they "
        "disagree:",
        "",
    ]
    for key, m in nl["maps"].items():
        if m["agree"] == 1.0:
            continue
        heading, share = min(m["reached_share_by_heading"].items(), key=lambda kv: kv[1])
        if m["linear_only"] >= m["nonlinear_only"]:
            lines.append(
                f"- {key}: the linear verdict is the optimistic one, {f(m['linear_only'])} of "
                f"the cells stable that fail in the nonlinear loop; the runs fail most with the "
                f"goal {heading}° off the heading (reached in {f(share)} of the cells), a start "
                "the linearisation about the approach does not describe."
            )
        else:
            why = (
                "without a stable approach equilibrium in s = v/d the robot still arrives, "
                "overshooting into the tolerance"
                if m["linear_verdict"] == "approach equilibrium"
                else "the clamps and the anti-windup bound the linearly unstable mode, and the "
                "run reaches the tolerance before it grows"
            )
            lines.append(
                f"- {key}: the linear verdict is the pessimistic one, {f(m['nonlinear_only'])} "
                f"of the cells unstable that reach the goal: {why}."
            )
    lines += [
        "",
        "![nonlinear maps](fig_nonlinear_maps.png)",
        "",
    ]
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``reports/stability/`` or check it."""
    return report_main(
        NAME,
        build,
        TOLERANCES,
        argv,
        description="Stability maps of every controller over SPEC's gain boxes (continuous "
        f"and at dt = {DT:g} s as implemented), the coupled approach phase in s = v/d, "
        "robustness to k_act and drag, and validation against the nonlinear closed loop.",
    )
