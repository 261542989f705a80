"""Driver of ``reports/figure_eight/``: every controller tracking SPEC §6's figure-eight.

Two laps of the lemniscate of Gerono, for P, PID, pure pursuit (both steerings), the state
machine and the MPC: without obstacles, and with three obstacles on the path under each
filter. Cross-track error is measured to the continuous curve
(:func:`toolbox.trajectories.nearest_on_curve`), not to the nearest waypoint.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from toolbox.avoidance import make_filter
from toolbox.controllers import (
    MPC_STATUSES,
    MPCController,
    PurePursuit,
    make_controller,
)
from toolbox.harness import Progress, report_main
from toolbox.params import DT, PurePursuitParams, SimParams
from toolbox.plotting import plot_curvature_profile, plot_tracking_along, plot_tracking_grid
from toolbox.replay import replay_html
from toolbox.reporting import Replay, Report, Tolerance, format_number
from toolbox.simulate import RunResult, simulate
from toolbox.trajectories import curvature, figure_eight, nearest_on_curve, speed_profile
from toolbox.world import Scenario

NAME = "figure_eight"
LAPS = 2
A, B = 2.0, 1.0
WAYPOINTS = 200  # a lap (SPEC §6)
#: Curvature above which a stretch of the lap counts as a bend [1/m].
KAPPA_HIGH = 1.5
#: Obstacles on the path: circles of this radius centred on the curve at these parameters.
OBSTACLE_T = (1.0, 2.6, 4.4)
OBSTACLE_RADIUS = 0.15
#: The filters of the obstacle runs.
FILTERS = ("pf", "dwa", "vfh", "qp", "dwa_classic")
T_MAX = 150.0
#: The runs without obstacles: every ray reads "no return", which a replay need not carry.
SIM = SimParams(record_scans=False)
#: The scenario's look-ahead distance, for the controllers without one of their own [m].
LOOKAHEAD = 0.4
#: The MPC's solve times are wall time: Report.timing and timing.md, not numbers.json.
TOLERANCES = {
    "*": Tolerance(rtol=1e-6, atol=1e-9),
}


def _path() -> np.ndarray:
    points, _ = figure_eight(A, B, WAYPOINTS)
    return np.concatenate([np.tile(points, (LAPS, 1)), points[:1]])


def _controllers(path: np.ndarray) -> dict[str, Callable[[], Any]]:
    return {
        "p": lambda: make_controller("p"),
        "pid": lambda: make_controller("pid"),
        "pp_seed": lambda: PurePursuit(),
        "pp_curvature": lambda: PurePursuit(PurePursuitParams(steering="curvature")),
        "sm": lambda: make_controller("sm"),
        "mpc": lambda: MPCController(path=path),
    }


def _world(obstacles: bool) -> Scenario:
    path = _path()
    obs = np.zeros((0, 3))
    if obstacles:
        t = np.array(OBSTACLE_T)
        obs = np.stack(
            [A * np.sin(t), B * np.sin(t) * np.cos(t), np.full(t.size, OBSTACLE_RADIUS)], axis=1
        )
    start = np.array([0.0, 0.0, math.atan2(B, A)])  # on the curve, along its tangent
    return Scenario(
        name="figure_eight" + ("_obstacles" if obstacles else ""),
        start=start,
        path=path,
        obstacles=obs,
        t_max=T_MAX,
        lookahead=LOOKAHEAD,
    )


def _arc_length(path: np.ndarray) -> np.ndarray:
    """Arc length of the path at each waypoint [m]."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])


def _progress(r: RunResult, path: np.ndarray) -> float:
    """How far along the path a run got: the arc length of its end's foot on the path [m].

    The foot is searched on the stretch of the path that ends at the run's last look-ahead
    waypoint and starts a tenth of a lap before it, so that near the crossover it is the
    branch the robot was on, not the other.
    """
    end = int(r.end_tick[0])
    if end == 0:
        return 0.0
    xy = r.states[end, 0, :2]
    index = int(r.target_index[end - 1, 0])
    lo = max(index - WAYPOINTS // 10, 0)
    a, b = path[lo:index], path[lo + 1 : index + 1]
    if a.shape[0] == 0:
        return 0.0
    ab = b - a
    u = np.clip(np.sum((xy - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0.0, 1.0)
    j = int(np.argmin(np.hypot(*(a + u[:, None] * ab - xy).T)))
    s = _arc_length(path)
    return float(s[lo + j] + u[j] * (s[lo + j + 1] - s[lo + j]))


def _metrics(r: RunResult, path: np.ndarray) -> dict[str, Any]:
    end = int(r.end_tick[0])
    xy = r.states[: end + 1, 0, :2]
    error, t = nearest_on_curve(xy, A, B)
    v = r.states[: end + 1, 0, 3]
    kappa = curvature(t, A, B)
    v_ref = speed_profile(kappa)
    bend = kappa > KAPPA_HIGH
    completed = bool(r.outcome[0] == "goal")
    out: dict[str, Any] = {
        "outcome": str(r.outcome[0]),
        # Both laps driven to the end. Only then is the cross-track error a tracker's: a run
        # that stops early has its error over the stretch it drove, however short.
        "completed": completed,
        "progress_m": float(_arc_length(path)[-1]) if completed else _progress(r, path),
        "time_s": float(r.end_time[0]),
        "lap_time_s": float(r.end_time[0]) / LAPS if r.outcome[0] == "goal" else math.inf,
        "cross_track_rms_m": float(np.sqrt(np.mean(error**2))),
        "cross_track_p95_m": float(np.percentile(error, 95)),
        "cross_track_max_m": float(np.max(error)),
        "speed_rms_error_m_s": float(np.sqrt(np.mean((v - v_ref) ** 2))),
        "bend_share_above_reference": float(np.mean(v[bend] > v_ref[bend])) if bend.any() else 0.0,
        "mean_speed_m_s": float(np.mean(v)),
        # Where the error is largest: |x| of the robot there, against the lobe tips at ±a.
        "cross_track_max_abs_x_m": float(abs(xy[int(np.argmax(error)), 0])),
    }
    if r.controller == "sm":
        from toolbox.controllers import Mode

        mode = r.controller_memory["mode"][:end, 0]
        out["turn_share"] = float(np.mean(mode == int(Mode.TURN)))
        out["min_speed_in_bends_m_s"] = float(v[bend].min()) if bend.any() else math.inf
    if r.controller == "mpc":
        status = r.controller_memory["status"][:end, 0]
        out["status"] = {s: int(np.sum(status == i)) for i, s in enumerate(MPC_STATUSES)}
    return out


def rank_runs(tracking: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Rank runs by cross-track error, the completed laps first.

    A run that stops early (stalled, a collision, the time limit) has its cross-track error
    over the stretch it drove, which can be smaller than any completed lap's; it is no
    tracker's result, so it ranks after every completed lap.

    Parameters
    ----------
    tracking : dict
        Per controller, its numbers (``completed``, ``cross_track_rms_m``, ``progress_m``),
        as ``numbers.json`` holds them under ``tracking``.

    Returns
    -------
    dict
        ``completed_by_rms``: the completed runs, by RMS cross-track error;
        ``unfinished_by_progress``: the others, farthest along the path first;
        ``best_tracker``: the first completed run, or None when none completed.
    """
    done = sorted(
        (k for k, m in tracking.items() if m["completed"]),
        key=lambda k: tracking[k]["cross_track_rms_m"],
    )
    short = sorted(
        (k for k, m in tracking.items() if not m["completed"]),
        key=lambda k: -tracking[k]["progress_m"],
    )
    return {
        "completed_by_rms": done,
        "unfinished_by_progress": short,
        "best_tracker": done[0] if done else None,
    }


def _lap_label(m: dict[str, Any], total: float) -> str:
    """``completed``, or where the run ended: ``stalled at 3.1 m of 24.4 m``."""
    f = format_number
    return (
        "completed"
        if m["completed"]
        else f"{m['outcome']} at {f(m['progress_m'])} m of {f(total)} m"
    )


def _solve_times(r: RunResult) -> dict[str, float]:
    """The MPC's OSQP update and solve time per tick of a run [s]: wall time."""
    solve = r.controller_memory["solve_time"][: int(r.end_tick[0]), 0]
    return {"median_s": float(np.median(solve)), "p99_s": float(np.percentile(solve, 99))}


def build(args: argparse.Namespace) -> Report:
    """Compute the figure-eight report."""
    path = _path()
    makers = _controllers(path)
    # The obstacle runs log their scans for the replays (the runs are the same); without
    # obstacles every ray reads "no return", which a replay need not carry.
    sim = SIM
    sim_scans = SimParams(record_scans=True)
    numbers: dict[str, Any] = {}
    # The curve itself: where it bends and where it crosses.
    t = np.linspace(0.0, 2.0 * np.pi, 200001)
    kappa = curvature(t, A, B)
    peak = float(kappa.max())
    inner = (kappa[1:-1] >= kappa[:-2]) & (kappa[1:-1] > kappa[2:]) & (kappa[1:-1] > 0.9 * peak)
    peaks = t[1:-1][inner]  # the local maxima: one near each lobe tip
    numbers["curve"] = {
        # 0 exactly; the formula leaves rounding (1e-16), which is not a finding.
        "kappa_at_crossover_per_m": round(float(curvature(np.array([0.0, np.pi]), A, B).max()), 12),
        "kappa_at_lobe_tip_per_m": float(curvature(np.array([np.pi / 2]), A, B)[0]),
        "peak_kappa_per_m": peak,
        "peak_t_rad": peaks.tolist(),
        "peak_x_m": [float(A * np.sin(p)) for p in peaks],
        "v_ref_min_m_s": float(speed_profile(peak)),
        "v_ref_at_crossover_m_s": float(speed_profile(0.0)),
        "kappa_high_per_m": KAPPA_HIGH,
    }
    free: dict[str, RunResult] = {}
    progress = Progress(len(makers) * (1 + len(FILTERS)), label="figure-eight")
    for name, make in makers.items():
        free[name] = simulate(_world(False), make(), sim=sim)
        progress()
    numbers["tracking"] = {name: _metrics(r, path) for name, r in free.items()}
    blocked: dict[str, dict[str, RunResult]] = {}
    for filt in FILTERS:
        blocked[filt] = {}
        for name, make in makers.items():
            blocked[filt][name] = simulate(
                _world(True), make(), make_filter(filt), sim=sim_scans if filt == "qp" else sim
            )
            progress()
    numbers["obstacles"] = {
        filt: {name: _metrics(r, path) for name, r in runs.items()}
        for filt, runs in blocked.items()
    }
    numbers["path_length_m"] = float(_arc_length(path)[-1])
    # The settings the text's definitions quote.
    numbers["settings"] = {
        "lookahead_m": LOOKAHEAD,
        "pp_lookahead_m": PurePursuitParams().lookahead,
        "stall_progress_m": SIM.stall_progress,
        "stall_window_s": SIM.stall_window,
    }
    tr = numbers["tracking"]
    numbers["ranking"] = rank_runs(tr)
    f = format_number
    c = numbers["curve"]
    rk = numbers["ranking"]
    st = numbers["settings"]
    ranking = rk["completed_by_rms"] + rk["unfinished_by_progress"]
    lines = [
        "# Tracking the figure-eight",
        "",
        "Generated by `arbiter report figure-eight` (driver `analysis/figure_eight.py`); every "
        "number quoted is in `numbers.json`. Two laps of SPEC §6's lemniscate of Gerono "
        f"(a = {f(A)} m, b = {f(B)} m, 200 waypoints a lap) from its crossover, along its "
        f"tangent, at dt = {DT:g} s. The cross-track error is the distance to the continuous "
        "curve (the foot of the perpendicular, by Newton's method), not to the nearest "
        "waypoint.",
        "",
        "Terms. *SPEC* is the toolbox's mathematical specification, `shared/spec/SPEC.md` "
        "beside the repository; the documentation includes it on its SPEC page "
        "([docs/spec.rst](../../docs/spec.rst), `spec.html` in the built site). *SPEC §6* is "
        "its section 6, *(10)* its equation (10). *The seed* is the document SPEC restates "
        "(`shared/spec/000_fa7d1a3582350016.txt`, keeping its equation numbers (1)–(19)); its "
        "controllers are P, PID, pure pursuit and the state machine (SPEC §3); the MPC is not "
        "the seed's. The "
        "controllers: `p`, `pid` and `sm` (the state machine) are SPEC §3's with its default "
        "gains; `pp_seed` is pure pursuit with the seed's steering (10) as written, "
        "ω = 2 sin α / L_d, and `pp_curvature` pure pursuit steering on the arc (10) is "
        f"derived from, ω = v κ with κ = 2 sin α / L_d (L_d = {f(st['pp_lookahead_m'])} m, the "
        "look-ahead distance; "
        "α the heading error to the look-ahead point); `mpc` is SPEC §6's model-predictive "
        "tracker with the path and its speed profile v_ref = v_nom / (1 + κ). The others aim "
        f"at the look-ahead point, the first waypoint at least {f(st['lookahead_m'])} m ahead "
        "(pure pursuit's own L_d for `pp_seed` and `pp_curvature`). A run *completes* when it "
        "reaches the end of both laps; it *stalls* when it gets less than "
        f"{f(st['stall_progress_m'])} m closer to the end over {f(st['stall_window_s'])} s "
        "(`SimParams.stall_progress`, `stall_window`).",
        "",
        "## Where the curve bends",
        "",
        "![curvature](fig_curvature.png)",
        "",
        'The seed says the robot slows "at high-curvature crossover points". That is wrong: '
        f"at the crossover (t = 0, π) the curvature is {f(c['kappa_at_crossover_per_m'])} 1/m "
        "(an inflection point: the curve changes the side it bends to), and the reference "
        f"speed there is the full {f(c['v_ref_at_crossover_m_s'])} m/s. The curvature peaks "
        f"at κ = {f(c['peak_kappa_per_m'])} 1/m at t = "
        + ", ".join(f(p) for p in c["peak_t_rad"])
        + " rad (x = "
        + ", ".join(f(x) for x in c["peak_x_m"])
        + f" m), near the lobe tips (κ = {f(c['kappa_at_lobe_tip_per_m'])} 1/m at the tip "
        f"itself); that is where v_ref = v_nom / (1 + κ) falls to {f(c['v_ref_min_m_s'])} m/s "
        "and where a tracker really has to slow down.",
        "",
        "## Without obstacles",
        "",
        "Completed laps first, by RMS cross-track error; a run that ends early comes after "
        "every completed one, and its error, over the stretch it drove only, is not shown.",
        "",
        "| rank | controller | laps | lap [s] | cross-track RMS / p95 / max [m] | speed error "
        f"RMS [m/s] | share of the bends (κ > {f(KAPPA_HIGH)} 1/m) above v_ref |",
        "|---|---|---|---|---|---|---|",
    ]
    total = numbers["path_length_m"]
    for i, name in enumerate(ranking, start=1):
        m = tr[name]
        error = (
            f"{f(m['cross_track_rms_m'])} / {f(m['cross_track_p95_m'])} / "
            f"{f(m['cross_track_max_m'])}"
            if m["completed"]
            else f"— ({m['outcome']})"
        )
        lap = f(m["lap_time_s"]) if m["completed"] else "—"
        lines.append(
            f"| {i} | {name} | {_lap_label(m, total)} | {lap} | {error} | "
            f"{f(m['speed_rms_error_m_s'])} | {f(100 * m['bend_share_above_reference'])} % |"
        )
    mpc = tr["mpc"]
    done = rk["completed_by_rms"]
    best = rk["best_tracker"]
    second = done[1] if len(done) > 1 else None
    laps = [tr[n]["lap_time_s"] for n in done[1:]]
    if best is None:
        headline = "No controller completes both laps, so none is ranked as a tracker. "
    else:
        headline = (
            f"Ranked by RMS cross-track error over the completed laps: {', '.join(done)}"
            + (
                f"; {', '.join(rk['unfinished_by_progress'])} did not complete both laps and "
                "rank after them, farthest first"
                if rk["unfinished_by_progress"]
                else ""
            )
            + f". {best} tracks the curve closest"
            + (
                f", {f(tr[second]['cross_track_rms_m'] / tr[best]['cross_track_rms_m'])} times "
                f"closer than {second}, the next best, at a lap of "
                f"{f(tr[best]['lap_time_s'])} s against {f(min(laps))}–{f(max(laps))} s for the "
                "others that completed. "
                if second is not None
                else f", at a lap of {f(tr[best]['lap_time_s'])} s. "
            )
        )
    lines += [
        "",
        "![paths](fig_paths.png)",
        "",
        "![speed and error along the laps](fig_along.png)",
        "",
        headline
        + (
            "The MPC's preview is why: it plans 0.4 s of the curve ahead, through the model, "
            "so it starts each bend on time and follows the speed profile (speed error RMS "
            f"{f(mpc['speed_rms_error_m_s'])} m/s), where the others react to the error they "
            "already have and drive at the speed their own law gives."
            if best == "mpc"
            else "The MPC is not the closest here."
        )
        + " Pure pursuit aims at a point L_d ahead on the path and so cuts the bends: "
        + (
            "its error is largest in the lobes"
            if min(tr[k]["cross_track_max_abs_x_m"] for k in ("pp_seed", "pp_curvature")) > 1.2
            else "its largest error"
        )
        + f" ({f(tr['pp_seed']['cross_track_max_m'])} m with seed steering at |x| = "
        f"{f(tr['pp_seed']['cross_track_max_abs_x_m'])} m, "
        f"{f(tr['pp_curvature']['cross_track_max_m'])} m with curvature steering). "
        + (
            "The state machine stops to turn whenever the heading error to its target exceeds "
            f"tol: it spends {f(100 * tr['sm']['turn_share'])} % of the run in TURN, which "
            "commands v = 0, in short bursts in the bends (the actuator's lag keeps the speed "
            f"above {f(tr['sm']['min_speed_in_bends_m_s'])} m/s there). "
            if tr["sm"]["turn_share"] > 0
            else "The state machine never needs to stop and turn on this curve. "
        )
        + "None of the seed's "
        "controllers knows the speed profile, so in the bends they drive above v_ref on "
        + ", ".join(
            f"{name} {f(100 * tr[name]['bend_share_above_reference'])} %"
            for name in ranking
            if name != "mpc"
        )
        + " of the time.",
        "",
        f"The MPC's QP: {mpc['status']['solved']} ticks solved, {mpc['status']['fallback']} on "
        f"the fallback plan, {mpc['status']['stop']} stopped. Its OSQP update and solve times "
        "are wall time on the machine that ran the report, so they stand apart in "
        "[timing.md](timing.md), which `--check` does not compare.",
        "",
        "## With obstacles on the path",
        "",
        f"Three circles of radius {f(OBSTACLE_RADIUS)} m sit on the curve (at t = "
        + ", ".join(f(x) for x in OBSTACLE_T)
        + " rad); each controller runs both laps under each filter. A completed run shows its "
        "cross-track RMS [m]; a run that ends early shows where it ended along the "
        f"{f(numbers['path_length_m'])} m of the two laps, and no error: its error covers only "
        "the stretch it drove (it stays in `numbers.json`), and a stall just past the start "
        "would otherwise read as the closest tracking of the table.",
        "",
        "| filter | " + " | ".join(makers) + " |",
        "|---|" + "---|" * len(makers),
    ]
    ob = numbers["obstacles"]
    for filt in FILTERS:
        lines.append(
            f"| {filt} | "
            + " | ".join(
                (
                    f"completed, {f(ob[filt][n]['cross_track_rms_m'])}"
                    if ob[filt][n]["completed"]
                    else f"{ob[filt][n]['outcome']} at {f(ob[filt][n]['progress_m'])} m"
                )
                for n in makers
            )
            + " |"
        )
    collisions = sum(ob[filt][n]["outcome"] == "collision" for filt in FILTERS for n in makers)
    goals = sum(ob[filt][n]["outcome"] == "goal" for filt in FILTERS for n in makers)
    numbers["obstacle_summary"] = {
        "runs": len(FILTERS) * len(makers),
        "collisions": collisions,
        "goals": goals,
    }
    lines += [
        "",
        "![paths with obstacles under qp](fig_obstacles_qp.png)",
        "",
        f"Of the {len(FILTERS) * len(makers)} runs, {goals} complete both laps and {collisions} "
        "collide. Completed: "
        + (
            ", ".join(
                f"{n} under {', '.join(x for x in FILTERS if ob[x][n]['outcome'] == 'goal')}"
                for n in makers
                if any(ob[x][n]["outcome"] == "goal" for x in FILTERS)
            )
            or "none"
        )
        + ". "
        + (
            "The MPC and the state machine complete no run with obstacles: each of their runs "
            "stalls. The MPC knows the path, not the world: its reference runs through the "
            "obstacles and its plan pulls back toward them while the filter holds it off "
            "(obstacle-aware references are not part of this MPC). The state machine's TURN "
            "stops the robot whenever a filter's detour swings its heading error past tol, as "
            "in the comparison report."
            if all(ob[x][n]["outcome"] != "goal" for x in FILTERS for n in ("mpc", "sm"))
            else ""
        ),
        "",
        "Regenerate with `arbiter report figure-eight`; check with "
        "`arbiter report figure-eight --check`.",
        "",
    ]
    figures = {
        "curvature": plot_curvature_profile(A, B, numbers["curve"]["peak_t_rad"]),
        "paths": plot_tracking_grid(free, path, "Two laps of the figure-eight, no obstacles"),
        "along": plot_tracking_along(free, A, B, LAPS, WAYPOINTS),
        "obstacles_qp": plot_tracking_grid(
            blocked["qp"], path, "Two laps with three obstacles on the path, under qp"
        ),
    }
    solve: dict[str, Any] = {
        "free": _solve_times(free["mpc"]),
        "obstacles": {filt: _solve_times(blocked[filt]["mpc"]) for filt in FILTERS},
    }
    timing = {"mpc_solve": solve}
    timing_text = "\n".join(
        [
            "# Wall times of the figure-eight report",
            "",
            "Measured on the machine that ran the report (`manifest.json` names it and holds "
            "these values under `timing`); not compared by `--check`. "
            "[Back to the report](report.md).",
            "",
            "The MPC's OSQP update and solve per tick, two laps:",
            "",
            "| obstacles, filter | median [ms] | p99 [ms] |",
            "|---|---|---|",
            *(
                f"| {label} | {f(1e3 * t['median_s'])} | {f(1e3 * t['p99_s'])} |"
                for label, t in [
                    ("none", solve["free"]),
                    *((f"three, {x}", solve["obstacles"][x]) for x in FILTERS),
                ]
            ),
            "",
        ]
    )
    replays: dict[str, Replay] = {}
    if not args.check:  # the replays hold no number of the report
        for fname, caption, runs in (
            ("replay_free.html", "Two laps, no obstacles: every controller", free),
            ("replay_obstacles_qp.html", "Two laps, three obstacles, under qp", blocked["qp"]),
        ):
            page = replay_html(list(runs.values()), path=path, labels=list(runs), title=caption)
            replays[fname] = Replay(caption, page)
    return Report(
        name=NAME,
        text="\n".join(lines),
        numbers=numbers,
        figures=figures,
        replays=replays,
        timing=timing,
        timing_text=timing_text,
        parameters={
            "laps": LAPS,
            "a_m": A,
            "b_m": B,
            "controllers": list(makers),
            "filters": list(FILTERS),
            "obstacles_t_rad": list(OBSTACLE_T),
            "obstacle_radius_m": OBSTACLE_RADIUS,
            "t_max_s": T_MAX,
            "dt": DT,
        },
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``reports/figure_eight/`` or check it."""
    return report_main(
        NAME,
        build,
        TOLERANCES,
        argv,
        description="Every controller (P, PID, pure pursuit in both steerings, the state machine "
        "and the MPC) on two laps of SPEC §6's figure-eight, without obstacles and with three "
        "on the path under each filter: cross-track error to the continuous curve, lap time, "
        "adherence to the speed profile, and the MPC's solver statistics.",
    )


if __name__ == "__main__":
    raise SystemExit(main())
