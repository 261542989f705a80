"""Driver of ``reports/simulation/``: integrator accuracy and the four controllers' closed loops."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.controllers import SEED_CONTROLLERS, make_controller
from toolbox.harness import report_main
from toolbox.integration import integrator_errors
from toolbox.metrics import path_length
from toolbox.params import DT
from toolbox.plotting import plot_runs_grid, plot_tracking_errors
from toolbox.replay import replay_html
from toolbox.reporting import Replay, Report, Tolerance, format_number, load_template
from toolbox.simulate import RunResult, simulate
from toolbox.world import load_scenario

NAME = "simulation"
SCENARIOS = ("open_field", "goal_behind")
#: The seed's four controllers; the MPC tracks the figure-eight in reports/figure_eight.
CONTROLLERS = SEED_CONTROLLERS
#: Declared once: everything here is deterministic floating point on one platform; the
#: tolerances only absorb last-digit differences between NumPy/CasADi builds. The Euler
#: and RK4 errors at very small steps are near rounding level, hence the loose relative bound.
TOLERANCES = {
    "integrator.*": Tolerance(rtol=1e-3, atol=1e-13),
    "runs.*.time_s": Tolerance(atol=0.021),  # one tick
    "runs.*": Tolerance(rtol=1e-6, atol=1e-9),
}


#: The animated run shown in the README: PID through the slalom under the qp safety filter.
ANIMATION = "anim_slalom_pid_qp.gif"


#: The same run as a replay in the browser (index.html links it).
REPLAY = "replay_slalom_pid_qp.html"


def _animation() -> tuple[bytes, Replay]:
    """The README's animation as GIF bytes, and the same run's replay.

    Neither is made under ``--check``: they hold no number.
    """
    import tempfile
    from pathlib import Path

    from toolbox.avoidance import make_filter
    from toolbox.plotting.animation import save_animation

    run = simulate(load_scenario("slalom"), make_controller("pid"), make_filter("qp"))
    replay = Replay(
        "PID through the slalom under the qp safety filter",
        replay_html(run, title="slalom: PID under the qp safety filter"),
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / ANIMATION
        save_animation(run, path, stride=5, panel_size=6.0, dpi=64.0)
        return path.read_bytes(), replay


def build(args: argparse.Namespace) -> Report:
    """Compute the simulation report."""
    errors = integrator_errors()
    runs: dict[str, dict[str, dict[str, float | str]]] = {}
    results: dict[tuple[str, str], RunResult] = {}
    for scen in SCENARIOS:
        scenario = load_scenario(scen)
        runs[scen] = {}
        for ctrl in CONTROLLERS:
            res = simulate(scenario, make_controller(ctrl))
            results[(scen, ctrl)] = res
            runs[scen][ctrl] = {
                "outcome": str(res.outcome[0]),
                "time_s": float(res.end_time[0]),
                "path_length_m": float(path_length(res)[0]),
                "peak_speed_m_s": float(np.abs(res.states[:, 0, 3]).max()),
            }
    numbers = {"integrator": errors, "runs": runs}
    figures = {
        "runs": plot_runs_grid(
            results,
            list(SCENARIOS),
            list(CONTROLLERS),
            "Closed loop, default gains, no obstacle avoidance",
        ),
        "errors": plot_tracking_errors(
            {c: results[("open_field", c)] for c in CONTROLLERS},
            "open_field: tracking errors of the four controllers (default gains)",
        ),
    }
    blobs: dict[str, bytes] = {}
    replays: dict[str, Replay] = {}
    if not args.check:
        blobs[ANIMATION], replays[REPLAY] = _animation()
    return Report(
        name=NAME,
        text=_text(numbers),
        numbers=numbers,
        figures=figures,
        blobs=blobs,
        replays=replays,
        parameters={
            "scenarios": list(SCENARIOS),
            "controllers": list(CONTROLLERS),
            "gains": "SPEC defaults",
            "dt": DT,
        },
    )


TEMPLATES = Path(__file__).resolve().parent / "templates"


def _text(n: dict[str, Any]) -> str:
    """``report.md``: the template's words, the values and phrases chosen from ``n``."""
    f = format_number
    errors, runs = n["integrator"], n["runs"]
    rk, eu = errors["rk4"], errors["euler"]
    arc, transient = errors["euler_over_rk4_arc"], errors["euler_over_rk4_transient"]
    values = {
        "arc_v": str(errors["arc"]["v"]),
        "arc_omega": str(errors["arc"]["omega"]),
        "arc_duration": str(errors["arc"]["duration_s"]),
        "dt": f"{DT:g}",
        "rk4_arc": f(rk["arc_error_m"]),
        "rk4_order": f(rk["order"]),
        "euler_arc": f(eu["arc_error_m"]),
        "euler_order": f(eu["order"]),
        "ratio_arc": f(arc),
        "ratio_transient": f(transient),
        "transient_duration": str(errors["transient"]["duration_s"]),
        "rk4_transient": f(rk["transient_error_m"]),
        "euler_transient": f(eu["transient_error_m"]),
        "run_rows": "\n".join(
            f"| {scen} | {ctrl} | {r['outcome']} | {f(r['time_s'], 4)} | "
            f"{f(r['path_length_m'], 4)} | {f(r['peak_speed_m_s'])} |"
            for scen, per in runs.items()
            for ctrl, r in per.items()
        ),
        "animation": ANIMATION,
    }
    choices = {
        # "About 10⁸" in order of magnitude: within half a decade; "a few times 10⁵": 1e5-1e6.
        "seed_claim": (
            "arc_only" if abs(math.log10(arc) - 8) < 0.5 and 1e5 <= transient < 1e6 else "other"
        ),
        "pp_slowest": all(
            per["pp"]["time_s"] == max(r["time_s"] for r in per.values()) for per in runs.values()
        ),
        # Turning in place first drives the shortest path to a goal behind the robot.
        "sm_turns": runs["goal_behind"]["sm"]["path_length_m"]
        == min(r["path_length_m"] for r in runs["goal_behind"].values()),
    }
    return load_template(TEMPLATES / "simulation.md").fill(values, choices)


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``reports/simulation/`` or check it."""
    return report_main(
        NAME,
        build,
        TOLERANCES,
        argv,
        description="Integrator accuracy (RK4 against Euler, exact arc and a reference ODE "
        "solver) and the four controllers' closed loops on open_field and goal_behind.",
    )
