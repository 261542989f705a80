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
from pathlib import Path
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
from toolbox.reporting import Replay, Report, Tolerance, format_number, load_template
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
    numbers["ranking"] = rank_runs(numbers["tracking"])
    ob = numbers["obstacles"]
    numbers["obstacle_summary"] = {
        "runs": len(FILTERS) * len(makers),
        "collisions": sum(
            m["outcome"] == "collision" for runs in ob.values() for m in runs.values()
        ),
        "goals": sum(m["outcome"] == "goal" for runs in ob.values() for m in runs.values()),
    }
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
        text=_text(numbers),
        numbers=numbers,
        figures=figures,
        replays=replays,
        timing=timing,
        timing_text=_timing_text(solve),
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


TEMPLATES = Path(__file__).resolve().parent / "templates"


def _tracking_row(rank: int, name: str, m: dict[str, Any], total: float) -> str:
    f = format_number
    error = (
        f"{f(m['cross_track_rms_m'])} / {f(m['cross_track_p95_m'])} / {f(m['cross_track_max_m'])}"
        if m["completed"]
        else f"— ({m['outcome']})"
    )
    lap = f(m["lap_time_s"]) if m["completed"] else "—"
    return (
        f"| {rank} | {name} | {_lap_label(m, total)} | {lap} | {error} | "
        f"{f(m['speed_rms_error_m_s'])} | {f(100 * m['bend_share_above_reference'])} % |"
    )


def _obstacle_table(ob: dict[str, dict[str, Any]], names: list[str]) -> str:
    f = format_number
    rows = ["| filter | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for filt, runs in ob.items():
        cells = (
            f"completed, {f(runs[n]['cross_track_rms_m'])}"
            if runs[n]["completed"]
            else f"{runs[n]['outcome']} at {f(runs[n]['progress_m'])} m"
            for n in names
        )
        rows.append(f"| {filt} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _text(n: dict[str, Any]) -> str:
    """``report.md``: the template's words, the values and phrases chosen from ``n``."""
    f = format_number
    c, st, tr, rk, ob = n["curve"], n["settings"], n["tracking"], n["ranking"], n["obstacles"]
    names = list(tr)
    done, best = rk["completed_by_rms"], rk["best_tracker"]
    ranking = done + rk["unfinished_by_progress"]
    second = done[1] if len(done) > 1 else None
    seed = [k for k in ranking if k != "mpc"]
    pp = ("pp_seed", "pp_curvature")
    mpc, sm = tr["mpc"], tr["sm"]
    values = {
        "a": f(A),
        "b": f(B),
        "dt": f"{DT:g}",
        "pp_lookahead": f(st["pp_lookahead_m"]),
        "lookahead": f(st["lookahead_m"]),
        "stall_progress": f(st["stall_progress_m"]),
        "stall_window": f(st["stall_window_s"]),
        "kappa_crossover": f(c["kappa_at_crossover_per_m"]),
        "v_ref_crossover": f(c["v_ref_at_crossover_m_s"]),
        "kappa_high": f(c["kappa_high_per_m"]),
        "peak_kappa": f(c["peak_kappa_per_m"]),
        "peak_t": ", ".join(f(p) for p in c["peak_t_rad"]),
        "peak_x": ", ".join(f(x) for x in c["peak_x_m"]),
        "kappa_tip": f(c["kappa_at_lobe_tip_per_m"]),
        "v_ref_min": f(c["v_ref_min_m_s"]),
        "tracking_rows": "\n".join(
            _tracking_row(i, k, tr[k], n["path_length_m"]) for i, k in enumerate(ranking, 1)
        ),
        "completed_order": ", ".join(done),
        "unfinished_order": ", ".join(rk["unfinished_by_progress"]),
        "mpc_speed_error": f(mpc["speed_rms_error_m_s"]),
        "pp_seed_max": f(tr["pp_seed"]["cross_track_max_m"]),
        "pp_seed_max_x": f(tr["pp_seed"]["cross_track_max_abs_x_m"]),
        "pp_curvature_max": f(tr["pp_curvature"]["cross_track_max_m"]),
        "sm_turn_share": f(100 * sm["turn_share"]),
        "sm_min_speed": f(sm["min_speed_in_bends_m_s"]),
        "bend_shares": ", ".join(
            f"{k} {f(100 * tr[k]['bend_share_above_reference'])} %" for k in seed
        ),
        "mpc_solved": str(mpc["status"]["solved"]),
        "mpc_fallback": str(mpc["status"]["fallback"]),
        "mpc_stop": str(mpc["status"]["stop"]),
        "obstacle_radius": f(OBSTACLE_RADIUS),
        "obstacle_t": ", ".join(f(x) for x in OBSTACLE_T),
        "path_length": f(n["path_length_m"]),
        "obstacle_table": _obstacle_table(ob, names),
        "runs": str(n["obstacle_summary"]["runs"]),
        "goals": str(n["obstacle_summary"]["goals"]),
        "collisions": str(n["obstacle_summary"]["collisions"]),
        "completed_under": ", ".join(
            f"{k} under {', '.join(x for x in ob if ob[x][k]['outcome'] == 'goal')}"
            for k in names
            if any(ob[x][k]["outcome"] == "goal" for x in ob)
        )
        or "none",
    }
    if best is not None:
        values |= {"best": best, "best_lap": f(tr[best]["lap_time_s"])}
    if best is not None and second is not None:
        laps = [tr[k]["lap_time_s"] for k in done[1:]]
        values |= {
            "second": second,
            "ratio": f(tr[second]["cross_track_rms_m"] / tr[best]["cross_track_rms_m"]),
            "lap_min": f(min(laps)),
            "lap_max": f(max(laps)),
        }
    kappa_0 = c["kappa_at_crossover_per_m"]
    choices: dict[str, str | bool] = {
        "seed_crossover": (
            "inflection" if kappa_0 == 0 else "low" if kappa_0 < c["kappa_high_per_m"] else "high"
        ),
        "peak_where": "tips" if min(abs(x) for x in c["peak_x_m"]) >= 0.9 * A else "inside",
        "headline": "ranked" if best is not None else "none",
        "unfinished": best is not None and bool(rk["unfinished_by_progress"]),
        "closest": "none" if best is None else "second" if second is not None else "alone",
        "mpc_why": best == "mpc",
        "pp_where": (
            "lobes" if min(tr[k]["cross_track_max_abs_x_m"] for k in pp) > 0.6 * A else "elsewhere"
        ),
        "sm_turn": sm["turn_share"] > 0,
        "bends_above": (
            "all" if all(tr[k]["bend_share_above_reference"] > 0 for k in seed) else "some"
        ),
        "mpc_sm_stall": all(ob[x][k]["outcome"] == "stalled" for x in ob for k in ("mpc", "sm")),
    }
    return load_template(TEMPLATES / "figure_eight.md").fill(values, choices)


def _timing_text(solve: dict[str, Any]) -> str:
    """``timing.md``: the MPC's solve times, wall time."""
    f = format_number
    rows = [("none", solve["free"])]
    rows += [(f"three, {x}", t) for x, t in solve["obstacles"].items()]
    return load_template(TEMPLATES / "figure_eight_timing.md").fill(
        {
            "rows": "\n".join(
                f"| {label} | {f(1e3 * t['median_s'])} | {f(1e3 * t['p99_s'])} |"
                for label, t in rows
            )
        }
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
