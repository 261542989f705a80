"""The ``qp`` filter's claim across its envelope, judged by the true geometry.

From any state of a robot in the envelope whose every barrier ``h_i`` (of the LiDAR's returns)
is non-negative, the stop ``u = 0`` keeps the disc clear of the true circles over its whole
roll. The truth is :func:`toolbox.avoidance.envelope.stop_clearance`, the model's RK4 roll
to rest against the circles themselves; no barrier is evaluated to judge it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from toolbox.avoidance.envelope import Envelope, min_obstacle_radius, stop_clearance
from toolbox.avoidance.safety_filter import barrier_rows, shadow_points
from toolbox.params import QPParams, RobotParams
from toolbox.robustness import FAULTS
from toolbox.sensors import lidar_scan

ENV = Envelope()
NUMBERS = Path(__file__).resolve().parents[2] / "reports" / "compare" / "numbers.json"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    v_max=st.floats(*ENV.v_max),
    omega_max=st.floats(*ENV.omega_max),
    k_act=st.floats(*ENV.k_act),
    beta_lin=st.floats(*ENV.beta_lin),
    beta_ang=st.floats(*ENV.beta_ang),
    v_share=st.floats(-1.0, 1.0),
    w_share=st.floats(-1.0, 1.0),
    heading=st.floats(-np.pi, np.pi),
    bearing=st.floats(-np.pi, np.pi),
    gap=st.floats(0.0, 1.0),
    size=st.floats(0.0, 1.0),
)
def test_from_every_h_non_negative_the_stop_keeps_the_disc_clear(
    v_max, omega_max, k_act, beta_lin, beta_ang, v_share, w_share, heading, bearing, gap, size
):
    robot = RobotParams(
        v_max=v_max, omega_max=omega_max, k_act=k_act, beta_lin=beta_lin, beta_ang=beta_ang
    )
    assert ENV.contains(robot)
    qp = QPParams(robot=robot)
    rho_min = min_obstacle_radius(robot, qp)
    assume(rho_min < 0.5)
    rho = rho_min + size * (0.5 - rho_min)
    # Speeds anywhere the robot can reach: |v| <= v_max k / (k + β_lin), likewise ω.
    v = v_share * v_max * k_act / (k_act + beta_lin)
    w = w_share * omega_max * k_act / (k_act + beta_ang)
    x = np.array([[0.0, 0.0, heading, v, w]])
    d = robot.robot_radius + rho + gap * (qp.return_range - robot.robot_radius)
    circle = np.array([[d * np.cos(bearing), d * np.sin(bearing), rho]])
    scan = lidar_scan(x[:, :3], circle)
    use = ~scan.no_return[0] & (scan.ranges[0] < qp.return_range)
    h, _, _ = barrier_rows(x, scan.points, qp)
    # The shadows' points too, on the stopping path's row, as the filter holds them.
    shadow, ok = shadow_points(scan, qp)
    hs, _, _ = barrier_rows(x, shadow[:, ok[0]], qp, parts=True)
    assume(use.any() and np.all(h[0, use] >= 0) and np.all(hs[0, :, 0] >= 0))
    assert stop_clearance(x, robot, circle)[0] >= 0.0


def test_the_report_s_envelope_checks_found_no_collision():
    e = json.loads(NUMBERS.read_text())["qp"]["envelope"]
    assert e["claim"]["states"] >= 100_000 and e["claim"]["collisions"] == 0
    assert e["claim"]["worst_clearance_m"] >= 0
    assert e["closed_loop"]["states"] >= 100_000
    assert e["falsification"]["evaluations"] > 0
    assert e["falsification"]["worst_clearance_m"] >= 0
    # The envelope the report states is the one the library checks.
    assert e["ranges"]["k_act"] == list(ENV.k_act) and e["ranges"]["v_max"] == list(ENV.v_max)
    # Beyond it (slower actuators) the same checks ran at the same size; their outcome is
    # what the report says it is, not asserted here.
    assert e["beyond"]["k_act"][1] == ENV.k_act[0] and e["beyond"]["k_act"][0] < ENV.k_act[0]
    assert e["beyond"]["claim"]["states"] >= 100_000


def test_the_report_s_closed_loop_check_found_no_collision():
    loop = json.loads(NUMBERS.read_text())["qp"]["envelope"]["closed_loop"]
    assert loop["collisions"] == 0 and loop["worst_clearance_m"] >= 0


def test_the_report_s_envelope_table_has_no_collision_at_any_edge():
    e = json.loads(NUMBERS.read_text())["qp"]["envelope"]
    fam = e["families"]
    expected = {"fast", "slow_actuator", "slowest_actuator", "thin_poles", "dense", "close_start"}
    assert expected | {f"fault_{f}" for f in FAULTS} == set(fam)
    for name, per in fam.items():
        assert set(per) == {"p", "pid", "pp"}, name
        for c, r in per.items():
            assert r["worlds"] >= 50, (name, c)
            assert r["collisions"] == 0, (name, c)
            assert r["min_clearance_m"] >= 0, (name, c)


def test_spec_clutter_keeps_its_goal_rate_under_qp():
    mc = json.loads(NUMBERS.read_text())["monte_carlo"]
    for c in ("p", "pid", "pp"):
        assert mc[c]["qp"]["rates"]["goal"] >= 0.95, c
        assert mc[c]["qp"]["counts"]["collision"] == 0, c
