"""Driver of ``reports/stability/``: where in SPEC's gain boxes each controller is stable.

Stability maps of the decoupled channels (continuous and as implemented at dt = 0.02 s), the
coupled approach phase in ``s = v/d``, robustness to the guessed plant, and the validation of
all of it against the nonlinear closed loop.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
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
from toolbox.plotting import plot_slices, plot_stability_grid, plot_validation_grid
from toolbox.reporting import Report, Tolerance, format_number, load_template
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


def _validate(job: tuple[str, RobotParams]) -> Any:
    """The nonlinear validation of one controller (a module-level job for the executor)."""
    controller, robot = job
    return validate(controller, seed=11, robot=robot)


def build(args: argparse.Namespace) -> Report:
    """Compute the stability report: for SPEC's robot, or ``args.robot`` (``--robot FILE``)."""
    rng = np.random.default_rng(20240604)
    numbers: dict[str, Any] = {}
    figures: dict[str, Figure] = {}
    robot: RobotParams = getattr(args, "robot", None) or RobotParams()

    # ---- the plant, derived ---------------------------------------------------------------
    plants = {}
    for ch in ("linear", "angular"):
        pc = channel_plant(ch, robot)
        pd = channel_plant(ch, robot, dt=DT)
        plants[ch] = {
            "continuous": {"num": list(pc.num[0][0]), "den": list(pc.den[0][0])},
            "discrete": {"num": list(pd.num[0][0]), "den": list(pd.den[0][0])},
        }
    numbers["plant"] = plants
    sm_params = StateMachineParams()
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
            est = box_fraction(pid_unstable_indicator(ch, dt, robot), box, line=f"kp_{suffix}")
            entry["unstable_fraction"][domain] = est.value
            entry["fraction_estimate"][domain] = _fr(est)
        numbers[ch] = {"pid": entry}
    # Where the linear channel's integral gain becomes too large, at Kd = 0 and the lowest Kp:
    # the bound Ki/Kp read off the classifier (Routh gives k + β).
    kp0 = pid_box["kp_lin"][0]
    ki_crit = integral_gain_limit("linear", kp0, robot=robot)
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
            est = box_fraction(static_unstable_indicator(ctrl, dt, robot), box, line=line)
            decoupled[ctrl][domain] = _fr(est)
    numbers["decoupled"] = decoupled

    maps = {}
    for ch, suffix in (("linear", "lin"), ("angular", "ang")):
        panel = []
        for dt in (None, DT):
            for x, y in (("kp", "ki"), ("kp", "kd"), ("ki", "kd")):
                m = pid_map(ch, f"{x}_{suffix}", f"{y}_{suffix}", dt=dt, robot=robot)  # type: ignore[arg-type]
                panel.append((f"{x}{y}", m))
                maps[(ch, dt, x, y)] = m
        figures[f"maps_{ch}_pid"] = plot_stability_grid(
            [m for _, m in panel],
            3,
            f"PID {ch} channel: top continuous, bottom discrete (dt = {DT:g} s)",
        )
    slices = pid_slices("linear", dt=DT, robot=robot) + pid_slices("angular", dt=DT, robot=robot)
    figures["slices"] = plot_slices(
        slices, 3, "Slices through the SPEC defaults: slowest closed-loop mode along each gain"
    )
    numbers["slices"] = {}
    for s in slices:
        cont, disc = s.at_default()
        numbers["slices"][f"{s.channel}.{s.name}"] = {
            "default_continuous": cont,
            "default_discrete": disc,
        }
    numbers["crosscheck"] = classifier_crosscheck(rng, CROSSCHECK_POINTS, dt=DT, robot=robot)
    # Its own generator: the draws of everything after it stay as they were.
    numbers["tick_map"] = tick_map_crosscheck(
        np.random.default_rng(TICK_MAP_SEED), TICK_MAP_POINTS, dt=DT, robot=robot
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
        none = box_fraction(approach_indicator(law, "no_equilibrium", robot), box, line=speed)
        uns = box_fraction(approach_indicator(law, "unstable", robot), box, line=speed)
        _, gains = approach_gains(params)
        res = approach_equilibrium(law, dict(zip(names, gains, strict=True)), robot=robot)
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
        amaps.append((law, approach_map(law, robot=robot)))
    curvature = PurePursuitParams(steering="curvature")
    coupled["pp_curvature"]["default"]["critical_distance_m"] = critical_distance(curvature, robot)
    # The largest speed gain with an approach equilibrium (the distance loop not underdamped).
    coupled["p"]["kp_lin_limit"] = approach_limit(
        "p", "kp_lin", {"kp_ang": 4.0}, 0.1, 5.0, robot=robot
    )
    coupled["pp_seed"]["kp_limit"] = approach_limit(
        "pp_seed", "kp", {"lookahead": 0.5}, 0.1, 3.0, robot=robot
    )
    sm = StateMachineParams()
    law, gains = approach_gains(sm)
    res = approach_equilibrium(law, {"k_drive_lin": gains[0], "k_drive_ang": gains[1]}, robot=robot)
    eig = _eig(res.eigenvalues)
    slow = max(eig["real"])
    # Another robot's DRIVE may have no approach equilibrium (s* = 0, no eigenvalues): then
    # it has no time constants either.
    coupled["sm_drive"] = {
        "exists": bool(res.exists),
        "stable": bool(res.stable),
        "s": float(res.s),
        "eigenvalues": eig,
        "slow_time_constant_s": -1.0 / slow if res.exists else None,
        "distance_time_constant_s": 1.0 / float(res.s) if res.exists else None,
    }
    numbers["coupled"] = coupled
    figures["coupled"] = plot_stability_grid(
        [m for _, m in amaps], 3, "Approach phase in s = v/d (at the goal)"
    )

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
        m = robustness_map(loop, dt=dt, robot=robot)
        key = loop if dt is None else f"{loop}_discrete"
        robust[key] = {"grid": list(m.stable.shape), "unstable_share": m.unstable_share}
        if m.exists is not None:
            robust[key]["no_equilibrium_share"] = m.no_equilibrium_share
        rmaps.append((key, m))
    numbers["robustness"] = robust
    figures["robustness"] = plot_stability_grid(
        [m for _, m in rmaps],
        3,
        "Default gains over the guessed plant: k_act in [1, 20] 1/s, drag in [0, 1] 1/s",
    )

    # ---- nonlinear validation -------------------------------------------------------------
    # One job of the sweep executor per controller (each a batch and its re-runs).
    jobs = [(c, robot) for c in VALIDATED]
    vals = dict(zip(VALIDATED, execute(_validate, jobs, workers=WORKERS), strict=True))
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
    figures["validation"] = plot_validation_grid(
        [
            (vals["p"], amaps[0][1], None, None),
            (vals["pp_seed"], amaps[1][1], None, None),
            (vals["pp_curvature"], amaps[2][1], None, None),
            (vals["pid"], maps[("linear", DT, "kp", "ki")], None, None),
            (vals["pid"], maps[("angular", DT, "kp", "ki")], "kp_ang", "ki_ang"),
            (vals["sm"], None, "tol", "tol"),
        ],
        3,
        "Nonlinear runs over the linear maps (standard start: goal 3 m away, 60° off)",
    )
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
        nm = nonlinear_map(law, x_name, y_name, n=NONLINEAR_N, workers=WORKERS, robot=robot)
        if law == "pid":
            channel = "linear" if x_name.endswith("_lin") else "angular"
            lm = pid_map(channel, x_name, y_name, dt=DT, n=NONLINEAR_N, robot=robot)  # type: ignore[arg-type]
        else:
            lm = approach_map(law, n=NONLINEAR_N, robot=robot)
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
    figures["nonlinear_maps"] = plot_stability_grid(
        [m for _, m in panels + linear_panels],
        len(NONLINEAR_MAPS),
        f"Top: the nonlinear loop ({NONLINEAR_N} x {NONLINEAR_N} gains, goal reached from "
        f"{len(HEADINGS)} headings); bottom: the linear verdict on the same grid",
    )

    # Margins at the defaults are in the Bode report; the headline ones are repeated here.
    for ch in CHANNELS:
        numbers[ch]["pid"]["default"] = {}
        for dt in (None, DT):
            domain = "continuous" if dt is None else "discrete"
            mg = margins_sweep(loop_tf(PIDParams(), ch, robot, dt=dt))
            numbers[ch]["pid"]["default"][domain] = {
                k: v
                for k, v in mg.as_dict().items()
                if k in ("gain_margin_db", "phase_margin_deg", "crossover_rad_s", "delay_margin_s")
            }

    text = _text(numbers)
    return Report(
        name=NAME,
        text=text,
        numbers=numbers,
        figures=figures,
        files=files,
        parameters={
            "dt": DT,
            "robot": "SPEC defaults" if robot == RobotParams() else dataclasses.asdict(robot),
            "validation": {
                "start": "goal 3 m away, 60 deg off the initial heading, at rest",
                "t_max_s": 90.0,
                "simulator_goal_tolerance_m": 1e-6,
                "class_tolerance_m": robot.goal_tolerance,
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


TEMPLATES = Path(__file__).resolve().parent / "templates"
#: The laws of the approach tables, with their labels.
APPROACH_LAWS = (
    ("p", "P"),
    ("pp_seed", "pure pursuit, seed"),
    ("pp_curvature", "pure pursuit, curvature"),
)


def _damped_pair(eig: dict[str, list[float]], zeta: float = 0.5) -> bool:
    """Whether the eigenvalues hold a complex pair with a damping ratio above ``zeta``."""
    return any(
        im != 0 and -re / abs(complex(re, im)) > zeta
        for re, im in zip(eig["real"], eig["imag"], strict=True)
    )


def _map_line(key: str, m: dict[str, Any]) -> str:
    """One line of the nonlinear maps' disagreements, from its template."""
    f = format_number
    heading, share = min(m["reached_share_by_heading"].items(), key=lambda kv: kv[1])
    return (
        load_template(TEMPLATES / "stability_map.md")
        .fill(
            {
                "map": key,
                "linear_only": f(m["linear_only"]),
                "nonlinear_only": f(m["nonlinear_only"]),
                "heading": heading,
                "share": f(share),
            },
            {
                "side": "optimistic" if m["linear_only"] >= m["nonlinear_only"] else "pessimistic",
                "why": "approach" if m["linear_verdict"] == "approach equilibrium" else "jury",
            },
        )
        .rstrip("\n")
    )


def _text(n: dict[str, Any]) -> str:
    """``report.md``: the template's words, the values and phrases chosen from ``n``."""
    f = format_number
    prm = n["parameters"]
    lp, ap = n["linear"]["pid"], n["angular"]["pid"]
    lfe = lp["fraction_estimate"]
    c = n["coupled"]
    v = n["validation"]
    vs = v["settings"]
    sm = c["sm_drive"]
    pc = n["plant"]["linear"]["continuous"]
    rob = n["robustness"]
    nl = n["nonlinear_maps"]
    st = nl["settings"]
    dec = {k: n["decoupled"][k]["discrete"]["value"] for k in ("p", "pp_seed", "pp_curvature")}
    pid = v["per_controller"]["pid"]
    counts: Counter[str] = Counter()
    for vc in v["per_controller"].values():
        counts.update(vc["explanations"])
    best = max(nl["maps"].items(), key=lambda kv: kv[1]["agree"])
    corner = lp["unstable_fraction"]["discrete"] / lp["unstable_fraction"]["continuous"]
    values = {
        "dt": f(prm["dt"]),
        "k_act": f(prm["k_act"]),
        "beta_lin": f(prm["beta_lin"]),
        "den_s": f(pc["den"][1], 4),
        "num": f(pc["num"][-1], 4),
        "lin_unstable_c": f(lp["unstable_fraction"]["continuous"]),
        "lin_unstable_d": f(lp["unstable_fraction"]["discrete"]),
        "ang_unstable_c": f(ap["unstable_fraction"]["continuous"]),
        "ang_unstable_d": f(ap["unstable_fraction"]["discrete"]),
        "lines": str(lfe["continuous"]["outer_midpoints_per_axis"]),
        "error_c": f(lfe["continuous"]["error_estimate"], 2),
        "error_d": f(lfe["discrete"]["error_estimate"], 2),
        "crosscheck_points": str(vs["crosscheck_points"]),
        "crosscheck_disagreements": str(sum(x["disagreements"] for x in n["crosscheck"].values())),
        "tick_map_points": str(TICK_MAP_POINTS),
        "tick_map_loops": str(len(n["tick_map"])),
        "tick_map_distance": f(max(x["max_pole_distance"] for x in n["tick_map"].values()), 2),
        "ki_over_kp": f(lp["critical_ki_over_kp_at_kd0"]),
        "corner_ratio": f(corner),
        "static_p": f(dec["p"]),
        "static_pp_seed": f(dec["pp_seed"]),
        "static_pp_curvature": f(dec["pp_curvature"]),
        "slowest_linear": f(-n["slices"]["linear.kp_lin"]["default_discrete"]),
        "coupled_rows": "\n".join(
            f"| {label} | {f(c[law]['no_equilibrium_fraction'])} | "
            f"{f(c[law]['unstable_fraction'])} |"
            for law, label in APPROACH_LAWS
        ),
        "p_no_equilibrium": f(c["p"]["no_equilibrium_fraction"]),
        "kp_lin_limit": f(c["p"]["kp_lin_limit"]),
        "kp_limit": f(c["pp_seed"]["kp_limit"]),
        "pp_seed_no_equilibrium": f(c["pp_seed"]["no_equilibrium_fraction"]),
        "pp_curvature_unstable": f(c["pp_curvature"]["unstable_fraction"]),
        "critical_distance": f(c["pp_curvature"]["default"]["critical_distance_m"]),
        "eigenvalue_rows": "\n".join(
            [
                f"| {label} | {f(c[law]['default']['s'])} | "
                f"{_cplx(c[law]['default']['eigenvalues'])} |"
                for law, label in APPROACH_LAWS
            ]
            + [f"| state machine, DRIVE | {f(sm['s'])} | {_cplx(sm['eigenvalues'])} |"]
        ),
        "k_drive_ang": f(prm["sm_k_drive_ang"]),
        "sm_s": f(sm["s"]),
        "sm_slow": f(max(sm["eigenvalues"]["real"])),
        "sm_slow_tc": "-" if sm["slow_time_constant_s"] is None else f(sm["slow_time_constant_s"]),
        "sm_distance_tc": (
            "-" if sm["distance_time_constant_s"] is None else f(sm["distance_time_constant_s"])
        ),
        "sm_tol": f(prm["sm_tol_rad"]),
        "robustness_rows": "\n".join(
            f"| {key} | {f(r['unstable_share'])} | {f(r.get('no_equilibrium_share', 0.0))} |"
            for key, r in rob.items()
        ),
        "grid_x": str(rob["p"]["grid"][0]),
        "grid_y": str(rob["p"]["grid"][1]),
        "pid_lin_robust": f(rob["pid_linear_discrete"]["unstable_share"]),
        "pid_ang_robust": f(rob["pid_angular_discrete"]["unstable_share"]),
        "sm_drive_robust": f(rob["sm_drive"]["unstable_share"]),
        "points": str(v["points"]),
        "points_per_controller": " / ".join(
            str(vc["points"]) for vc in v["per_controller"].values()
        ),
        "controllers": ", ".join(v["per_controller"]),
        "boundary_share": f(100 * vs["boundary_neighbourhood_share"]),
        "goal_distance": f(vs["goal_distance_m"]),
        "heading_error": f(vs["initial_heading_error_deg"]),
        "simulator_tolerance": f(vs["simulator_goal_tolerance_m"]),
        "t_max": f(vs["t_max_s"]),
        "final_window": f(vs["final_window_s"]),
        "goal_tolerance": f(prm["goal_tolerance_m"]),
        "agreement": f(v["agreement"]),
        "disagreements": str(v["disagreements"]),
        "unexplained": str(v["unexplained"]),
        "confirmed": str(v["predicted_converged_confirmed"]),
        "predicted_converged": str(v["predicted_converged"]),
        "validation_rows": "\n".join(
            f"| {name} | {vc['points']} | {f(vc['agreement'])} | "
            f"{f(vc['reached_goal_tolerance'])} | "
            + ", ".join(f"{k}: {m}" for k, m in vc["predicted_vs_observed"].items())
            + " |"
            for name, vc in v["per_controller"].items()
        ),
        "explanation_rows": "\n".join(
            f"| {key} | {'re-run' if key in COUNTERFACTUAL else 'diagnostics'} | "
            f"{counts[key]} | {text} |"
            for key, text in EXPLANATIONS.items()
            if counts.get(key)
        ),
        "turning_radius": f(prm["turning_radius_at_clamps_m"]),
        "pid_reached": f(pid["reached_goal_tolerance"]),
        "grid": str(st["grid"]),
        "nl_goal_distance": f(st["goal_distance_m"]),
        "headings": ", ".join(f"{f(h)}°" for h in st["headings_deg"]),
        "runs": f"{st['runs']:,}",
        "nl_t_max": f(st["t_max_s"]),
        "nonlinear_rows": "\n".join(
            f"| {key} | {m['linear_verdict']} | {f(m['stable_linear'])} | "
            f"{f(m['stable_nonlinear'])} | {f(m['agree'])} | {f(m['linear_only'])} | "
            f"{f(m['nonlinear_only'])} | "
            + ", ".join(f"{h}°: {f(x)}" for h, x in m["reached_share_by_heading"].items())
            + " |"
            for key, m in nl["maps"].items()
        ),
        "best_map": best[0],
        "best_agree": f(best[1]["agree"]),
        "map_disagreements": "\n".join(
            _map_line(key, m) for key, m in nl["maps"].items() if m["agree"] != 1.0
        ),
    }
    pp_curv = c["pp_curvature"]
    choices: dict[str, str | bool] = {
        "sampling": "larger" if corner > 1 else "not_larger",
        "angular": (
            "stable"
            if ap["unstable_fraction"]["continuous"] == 0
            and ap["unstable_fraction"]["discrete"] == 0
            else "unstable"
        ),
        "static": "stable" if all(x == 0 for x in dec.values()) else "unstable",
        "coupling": (
            "trouble"
            if any(
                c[law]["no_equilibrium_fraction"] + c[law]["unstable_fraction"] > 0
                for law, _ in APPROACH_LAWS
            )
            else "none"
        ),
        "pp_seed_limit": (
            "top"
            if c["pp_seed"]["no_equilibrium_fraction"] < c["p"]["no_equilibrium_fraction"]
            else "more"
        ),
        "curvature": (
            "all"
            if abs(pp_curv["unstable_fraction"] + pp_curv["no_equilibrium_fraction"] - 1.0) < 1e-9
            else "part"
        ),
        "heading_pair": (
            "damped"
            if all(_damped_pair(c[law]["default"]["eigenvalues"]) for law in ("p", "pp_seed"))
            else "other"
        ),
        # "Only just beats": stable, but the heading decays ten times slower than the distance.
        "sm_drive": (
            "none"
            if not sm["exists"]
            else "loses"
            if not sm["stable"]
            else "slow"
            if sm["slow_time_constant_s"] > 10 * sm["distance_time_constant_s"]
            else "fast"
        ),
        "pp_curvature_pole": (
            "at_s"
            if any(
                abs(re - pp_curv["default"]["s"]) < 1e-6 * pp_curv["default"]["s"]
                for re in pp_curv["default"]["eigenvalues"]["real"]
            )
            else "other"
        ),
        "pid_robust": (
            "stable"
            if rob["pid_linear_discrete"]["unstable_share"] == 0
            and rob["pid_angular_discrete"]["unstable_share"] == 0
            else "unstable"
        ),
        "sm_robust": "loses" if rob["sm_drive"]["unstable_share"] > 0 else "keeps",
        "pid_worst": pid["agreement"]
        == min(vc["agreement"] for vc in v["per_controller"].values()),
        "pid_reaches": "most" if pid["reached_goal_tolerance"] > 0.5 else "few",
    }
    return load_template(TEMPLATES / "stability.md").fill(values, choices)


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``reports/stability/`` or check it."""
    return report_main(
        NAME,
        build,
        TOLERANCES,
        argv,
        takes_robot=True,
        description="Stability maps of every controller over SPEC's gain boxes (continuous "
        f"and at dt = {DT:g} s as implemented), the coupled approach phase in s = v/d, "
        "robustness to k_act and drag, and validation against the nonlinear closed loop.",
    )
