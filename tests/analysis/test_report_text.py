"""The texts of the bode and figure-eight reports: made from numbers.json by their templates,
each finding's sentence chosen by the value it states."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from analysis import bode, figure_eight

REPORTS = Path(__file__).resolve().parents[2] / "reports"
CONTROLLERS = ("p", "pid", "pp_seed", "pp_curvature", "sm", "mpc")


def _load(name: str) -> tuple[dict, str]:
    return (
        json.loads((REPORTS / name / "numbers.json").read_text()),
        (REPORTS / name / "report.md").read_text(encoding="utf-8"),
    )


@pytest.fixture
def eight() -> tuple[dict, str]:
    n, text = _load("figure_eight")
    # numbers.json sorts its keys; the driver holds the runs in the order it made them.
    n["tracking"] = {k: n["tracking"][k] for k in CONTROLLERS}
    n["obstacles"] = {
        x: {k: n["obstacles"][x][k] for k in CONTROLLERS} for x in figure_eight.FILTERS
    }
    return n, text


@pytest.fixture
def margins() -> tuple[dict, list[str], str]:
    n, text = _load("bode")
    for ch in ("linear", "angular"):
        d = n["dt_convergence"][ch]["discrete"]
        n["dt_convergence"][ch]["discrete"] = {f"{dt:g}": d[f"{dt:g}"] for dt in bode.DTS}
    loci = [ln[2:].split(":")[0] for ln in text.splitlines() if "rightmost pole" in ln]
    n["root_loci"] = {k: n["root_loci"][k] for k in loci}
    notes = text.split("the same rule the sweep uses:\n\n", 1)[1].split("\n\n", 1)[0]
    return n, [ln[2:] for ln in notes.splitlines()], text


def test_the_committed_texts_are_their_numbers_in_the_templates(eight, margins):
    n, text = eight
    assert figure_eight._text(n) == text
    n, notes, text = margins
    assert bode._text(n, notes) == text


def test_the_figure_eight_findings_follow_the_numbers(eight):
    n, text = eight
    assert "The MPC's preview is why" in text
    assert "spends 15.9 % of the run in TURN" in text
    m = copy.deepcopy(n)
    m["ranking"] = figure_eight.rank_runs(
        m["tracking"] | {"mpc": m["tracking"]["mpc"] | {"cross_track_rms_m": 1.0}}
    )
    m["tracking"]["sm"]["turn_share"] = 0.0
    m["obstacles"]["qp"]["sm"]["outcome"] = "collision"
    out = figure_eight._text(m)
    assert "The MPC's preview is why" not in out and "The MPC is not the closest here." in out
    assert "pp_curvature tracks the curve closest" in out
    assert "never needs to stop and turn" in out
    assert "each of their runs stalls" not in out
    m["ranking"] = figure_eight.rank_runs(
        {k: v | {"completed": False} for k, v in m["tracking"].items()}
    )
    assert "No controller completes both laps, so none is ranked as a tracker." in (
        figure_eight._text(m)
    )


def test_the_bode_findings_follow_the_numbers(margins):
    n, notes, text = margins
    assert "the fallback saved it" in text and "but stay stable over the whole range." in text
    m = copy.deepcopy(n)
    m["root_loci"]["PID linear loop vs k_act"]["max_real_part"] = 0.1
    m["linear"]["pid"]["default"]["discrete"]["python_control_default"]["phase_margin_deg"] = 80.0
    m["python_control_spurious"]["count"] = 0
    m["max_sensitivity_peak"]["db"] = 8.0
    m["linear"]["p"]["default"]["continuous"]["gain_margin_db"] = 20.0
    out = bode._text(m, notes)
    assert "- PID linear loop vs k_act: crosses into the right half-plane" in out
    assert "and some lose stability within the range." in out
    assert "the fallback saved it" not in out and "which differ from the sweep's" in out
    assert "does not show here" in out and "of them here, between" not in out
    assert "some loops are poorly damped." in out
    assert "Not every continuous loop here has an infinite gain margin" in out


@pytest.fixture
def stab() -> tuple[dict, str]:
    from analysis import stability

    n, text = _load("stability")
    robust = ("pid_linear_discrete", "pid_angular_discrete", "p", "pp_seed", "sm_drive")
    n["robustness"] = {k: n["robustness"][k] for k in robust}
    per = n["validation"]["per_controller"]
    n["validation"]["per_controller"] = {
        k: per[k] for k in ("p", "pid", "pp_seed", "pp_curvature", "sm")
    }
    maps = n["nonlinear_maps"]["maps"]
    n["nonlinear_maps"]["maps"] = {
        key: maps[key]
        | {
            "reached_share_by_heading": dict(
                sorted(maps[key]["reached_share_by_heading"].items(), key=lambda kv: float(kv[0]))
            )
        }
        for key in (".".join(m) for m in stability.NONLINEAR_MAPS)
    }
    return n, text


def test_the_stability_text_is_its_numbers_in_the_template(stab):
    from analysis import stability

    n, text = stab
    assert stability._text(n) == text


def test_the_stability_findings_follow_the_numbers(stab):
    from analysis import stability

    n, text = stab
    assert "The state machine's DRIVE mode is the telling one" in text
    assert "has a positive eigenvalue equal to s*" in text
    m = copy.deepcopy(n)
    m["coupled"]["sm_drive"]["slow_time_constant_s"] = 2.0
    m["coupled"]["pp_curvature"]["default"]["eigenvalues"]["real"][-1] = 0.2
    m["robustness"]["sm_drive"]["unstable_share"] = 0.0
    m["robustness"]["pid_linear_discrete"]["unstable_share"] = 0.01
    m["validation"]["per_controller"]["pid"]["agreement"] = 0.9
    m["linear"]["pid"]["unstable_fraction"]["discrete"] = 0.001
    out = stability._text(m)
    assert "is the telling one" not in out and "beats the closing rate s* = 0.968 1/s" in out
    assert "has no eigenvalue equal to s* at its defaults" in out
    assert "DRIVE mode keeps its heading loop over the whole rectangle" in out
    assert "The decoupled PID loops lose stability on 0.01 (linear)" in out
    assert "The PID fares worst" not in out
    assert "does not make the corner larger" in out
    for law in ("p", "pp_seed", "pp_curvature"):
        m["coupled"][law] |= {"no_equilibrium_fraction": 0.0, "unstable_fraction": 0.0}
    assert "Their trouble lies in the coupling" in text
    assert "Nor does the coupling near the goal trouble them" in stability._text(m)


def test_the_simulation_text_and_its_findings_follow_the_numbers():
    from analysis import simulation

    n, text = _load("simulation")
    n["runs"] = {
        s: {c: n["runs"][s][c] for c in simulation.CONTROLLERS} for s in simulation.SCENARIOS
    }
    assert simulation._text(n) == text
    m = copy.deepcopy(n)
    m["integrator"]["euler_over_rk4_arc"] = 1e6
    m["runs"]["open_field"]["sm"]["time_s"] = 20.0
    m["runs"]["goal_behind"]["sm"]["path_length_m"] = 6.0
    out = simulation._text(m)
    assert "does not hold, in order of magnitude, on the smooth arc alone" in out
    assert "Pure pursuit is not the slowest to arrive in every scenario." in out
    assert "turns in place before it drives" not in out
