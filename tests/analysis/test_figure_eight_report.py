"""The committed figure-eight report: the MPC tracks closest, the curve's facts hold, and a run
that ends early is marked as such, never ranked beside the completed laps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from toolbox.reporting import format_number
from toolbox.trajectories import curvature

NUMBERS = Path(__file__).resolve().parents[2] / "reports" / "figure_eight" / "numbers.json"


def test_the_mpc_tracks_the_figure_eight_closer_than_every_other_controller():
    n = json.loads(NUMBERS.read_text())
    rms = {k: v["cross_track_rms_m"] for k, v in n["tracking"].items()}
    assert set(rms) == {"p", "pid", "pp_seed", "pp_curvature", "sm", "mpc"}
    assert all(rms["mpc"] < v for k, v in rms.items() if k != "mpc")
    assert n["tracking"]["mpc"]["outcome"] == "goal"


def test_the_curve_facts_of_the_report_match_the_formula():
    n = json.loads(NUMBERS.read_text())["curve"]
    assert n["kappa_at_crossover_per_m"] == 0.0
    # The peaks: local maxima of (19), checked on a grid independent of the report's.
    t = np.linspace(0.0, 2 * np.pi, 1_000_001)
    k = curvature(t)
    assert abs(n["peak_kappa_per_m"] - k.max()) < 1e-9
    for tp in n["peak_t_rad"]:
        assert abs(curvature(np.array([tp]))[0] - k.max()) < 1e-8


REPORT = NUMBERS.with_name("report.md")


def _two_laps_length() -> float:
    """Length of the report's path, two laps of 200 waypoints and the closing point [m]."""
    t = 2.0 * np.pi * np.arange(2 * 200 + 1) / 200
    x, y = 2.0 * np.sin(t), np.sin(t) * np.cos(t)
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))))


def _runs(n):
    yield from n["tracking"].items()
    for runs in n["obstacles"].values():
        yield from runs.items()


def test_a_run_is_completed_only_at_the_goal_and_says_how_far_it_got():
    n = json.loads(NUMBERS.read_text())
    total = _two_laps_length()
    assert abs(n["path_length_m"] - total) < 1e-9
    seen_unfinished = 0
    for _, m in _runs(n):
        assert m["completed"] == (m["outcome"] == "goal")
        if m["completed"]:
            assert m["progress_m"] == n["path_length_m"]
        else:
            seen_unfinished += 1
            assert 0.0 <= m["progress_m"] < total
    assert seen_unfinished > 0  # the obstacle runs that stall: what the marking is for


def test_a_stalled_run_with_a_small_error_ranks_after_every_completed_lap():
    from analysis.figure_eight import rank_runs

    tracking = {
        "a": {"completed": True, "cross_track_rms_m": 0.03, "progress_m": 24.0},
        "b": {"completed": False, "cross_track_rms_m": 0.001, "progress_m": 3.0},
        "c": {"completed": True, "cross_track_rms_m": 0.02, "progress_m": 24.0},
        "d": {"completed": False, "cross_track_rms_m": 0.5, "progress_m": 9.0},
    }
    assert rank_runs(tracking) == {
        "completed_by_rms": ["c", "a"],
        "unfinished_by_progress": ["d", "b"],
        "best_tracker": "c",
    }
    none = {"b": tracking["b"]}
    assert rank_runs(none)["best_tracker"] is None


def test_the_ranking_and_the_best_tracker_come_from_the_completed_laps():
    n = json.loads(NUMBERS.read_text())
    tr, rk = n["tracking"], n["ranking"]
    done = [k for k, m in tr.items() if m["completed"]]
    assert sorted(rk["completed_by_rms"]) == sorted(done)
    rms = [tr[k]["cross_track_rms_m"] for k in rk["completed_by_rms"]]
    assert rms == sorted(rms)
    assert sorted(rk["unfinished_by_progress"]) == sorted(set(tr) - set(done))
    assert rk["best_tracker"] == rk["completed_by_rms"][0]
    text = REPORT.read_text()
    assert (
        "Ranked by RMS cross-track error over the completed laps: "
        + ", ".join(rk["completed_by_rms"])
    ) in text
    assert f"{rk['best_tracker']} tracks the curve closest" in text
    # The MPC's headline keeps its lap time.
    assert f"at a lap of {format_number(tr['mpc']['lap_time_s'])} s" in text


def test_the_obstacle_table_shows_where_unfinished_runs_ended_not_their_error():
    n = json.loads(NUMBERS.read_text())
    ob = n["obstacles"]
    table = [
        [c.strip() for c in line.split("|")[1:-1]]
        for line in REPORT.read_text().splitlines()
        if line.startswith("| filter |")
        or (line.startswith("| ") and line.split("|")[1].strip() in ob)
    ]
    header, rows = table[0][1:], {row[0]: row[1:] for row in table[1:]}
    assert set(rows) == set(ob) and set(header) == set(n["tracking"])
    for filt, cells in rows.items():
        for name, cell in zip(header, cells, strict=True):
            m = ob[filt][name]
            if m["completed"]:
                assert cell == f"completed, {format_number(m['cross_track_rms_m'])}"
            else:
                assert cell == f"{m['outcome']} at {format_number(m['progress_m'])} m"
                assert format_number(m["cross_track_rms_m"]) not in cell


def test_the_terms_are_defined_and_spec_is_linked():
    text = REPORT.read_text()
    for term in ("*SPEC*", "*The seed*", "`pp_seed` is", "`pp_curvature`", "SPEC §6* is"):
        assert term in text
    link = "](../../docs/spec.rst)"
    assert link in text
    assert (REPORT.parent / "../../docs/spec.rst").resolve().is_file()
