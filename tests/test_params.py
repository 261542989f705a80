"""Every parameter is validated on construction with an error naming class, field and range."""

from __future__ import annotations

import dataclasses
import math

import pytest

from toolbox.params import (
    DWAParams,
    LidarParams,
    MPCParams,
    PIDParams,
    PotentialFieldParams,
    PParams,
    PurePursuitParams,
    QPParams,
    RobotParams,
    SimParams,
    StateMachineParams,
    VFHParams,
    ZoneParams,
    check_dt,
    gain_box,
)

ALL = [
    RobotParams,
    LidarParams,
    ZoneParams,
    SimParams,
    PParams,
    PIDParams,
    PurePursuitParams,
    StateMachineParams,
    PotentialFieldParams,
    DWAParams,
    VFHParams,
]


def numeric_fields(cls):
    return [f for f in dataclasses.fields(cls) if "lo" in f.metadata]


CASES = [(cls, f.name) for cls in ALL for f in numeric_fields(cls)]


def test_defaults_match_spec():
    # SPEC §1, §3, §4, §5 defaults, typed in here from the SPEC text.
    r = RobotParams()
    assert (r.k_act, r.beta_lin, r.beta_ang, r.v_max, r.omega_max) == (5.0, 0.1, 0.1, 1.0, 2.0)
    assert (r.wheel_base, r.robot_radius, r.goal_tolerance) == (0.30, 0.20, 0.05)
    p = PIDParams()
    assert (p.kp_lin, p.ki_lin, p.kd_lin, p.kp_ang, p.ki_ang, p.kd_ang) == (
        0.8,
        0.05,
        0.15,
        2.5,
        0.03,
        0.2,
    )
    assert p.integral_limit == 0.5
    pp = PurePursuitParams()
    assert (pp.lookahead, pp.kp, pp.steering) == (0.5, 0.6, "seed")
    sm = StateMachineParams()
    assert (sm.tol, sm.hysteresis, sm.k_turn, sm.k_drive_lin, sm.k_drive_ang) == (
        0.3,
        0.0,
        2.0,
        0.8,
        1.0,
    )
    z = ZoneParams()
    assert (z.r_det, z.r_warn, z.r_crit) == (2.0, 0.7, 0.3)
    assert z.stop_half_angle == pytest.approx(math.radians(30))
    li = LidarParams()
    assert (li.n_rays, li.range_min, li.range_max, li.rate, li.noise_std) == (
        72,
        0.1,
        10.0,
        10.0,
        0.0,
    )
    assert SimParams().dt == 0.02


@pytest.mark.parametrize(("cls", "name"), CASES)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused(cls, name, bad):
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must be .*got {bad}"):
        cls(**{name: bad})


@pytest.mark.parametrize(("cls", "name"), CASES)
def test_values_outside_the_allowed_range_are_refused(cls, name):
    meta = {f.name: f.metadata for f in dataclasses.fields(cls)}[name]
    below = meta["lo"] - 1e-6 if not meta.get("lo_open") else meta["lo"]
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must be"):
        cls(**{name: below})
    if "hi" in meta:
        with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must be in [\[(]"):
            cls(**{name: meta["hi"] + 1e-6})


@pytest.mark.parametrize(("cls", "name"), CASES)
def test_non_numbers_are_refused(cls, name):
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must be a real number"):
        cls(**{name: "1.0"})
    with pytest.raises(ValueError, match=rf"^{cls.__name__}\.{name} must be a real number"):
        cls(**{name: True})


def test_spec_ranges_are_enforced_at_their_ends():
    # The ends of SPEC's closed ranges are allowed.
    PIDParams(kp_lin=0.1, ki_lin=0.0, kd_lin=1.0, kp_ang=8.0, ki_ang=1.0, kd_ang=0.0)
    PurePursuitParams(lookahead=2.0, kp=0.1)
    with pytest.raises(ValueError, match=r"PIDParams\.kp_lin must be in \[0\.1, 5\.0\], got 7\.0"):
        PIDParams(kp_lin=7.0)


def test_message_of_a_positive_field():
    with pytest.raises(ValueError, match=r"^RobotParams\.v_max must be finite and > 0, got nan$"):
        RobotParams(v_max=math.nan)
    with pytest.raises(
        ValueError, match=r"^RobotParams\.beta_lin must be finite and >= 0, got -0\.1$"
    ):
        RobotParams(beta_lin=-0.1)


def test_relations_between_fields():
    with pytest.raises(ValueError, match=r"LidarParams\.range_max must be > range_min"):
        LidarParams(range_min=2.0, range_max=1.0)
    with pytest.raises(ValueError, match=r"ZoneParams must satisfy r_crit < r_warn < r_det"):
        ZoneParams(r_warn=0.2)
    with pytest.raises(ValueError, match=r"StateMachineParams\.hysteresis must be < tol"):
        StateMachineParams(tol=0.3, hysteresis=0.3)


def test_choices_integers_and_booleans():
    with pytest.raises(
        ValueError, match=r"PurePursuitParams\.steering must be one of 'seed', 'curvature', got 'x'"
    ):
        PurePursuitParams(steering="x")
    with pytest.raises(ValueError, match=r"LidarParams\.n_rays must be an integer"):
        LidarParams(n_rays=72.0)
    with pytest.raises(ValueError, match=r"LidarParams\.n_rays must be >= 1"):
        LidarParams(n_rays=0)
    with pytest.raises(ValueError, match=r"SimParams\.record_scans must be True or False"):
        SimParams(record_scans="yes")


def test_parameters_are_frozen_and_replace_validates():
    r = RobotParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.k_act = 3.0  # type: ignore[misc]
    assert dataclasses.replace(r, k_act=3.0).k_act == 3.0
    with pytest.raises(ValueError, match="k_act"):
        dataclasses.replace(r, k_act=-1.0)


def test_model_parameters_vector():
    assert RobotParams(k_act=3.0, beta_lin=0.2, beta_ang=0.4).model_parameters.tolist() == [
        3.0,
        0.2,
        0.4,
    ]


def test_lidar_angles_are_spec_rays():
    angles = LidarParams().angles
    assert angles.shape == (72,)
    assert angles[0] == pytest.approx(-math.pi)
    assert angles[1] - angles[0] == pytest.approx(math.radians(5))
    assert angles[-1] == pytest.approx(math.pi - math.radians(5))


def test_gain_box_reads_spec_ranges():
    assert gain_box(PIDParams) == {
        "kp_lin": (0.1, 5.0),
        "ki_lin": (0.0, 1.0),
        "kd_lin": (0.0, 1.0),
        "kp_ang": (0.5, 8.0),
        "ki_ang": (0.0, 1.0),
        "kd_ang": (0.0, 1.0),
    }
    assert gain_box(PurePursuitParams) == {"lookahead": (0.1, 2.0), "kp": (0.1, 3.0)}
    with pytest.raises(ValueError, match=r"PParams has no ranged gain 'ki'"):
        gain_box(PParams, "ki")


@pytest.mark.parametrize("bad", [0.0, -0.02, math.nan, math.inf, True, "0.02"])
def test_check_dt(bad):
    with pytest.raises(ValueError, match="dt must be finite and > 0"):
        check_dt(bad)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: MPCParams(horizon=1001), r"MPCParams\.horizon must be in \[2, 1000\]"),
        (lambda: QPParams(held_scans=101), r"QPParams\.held_scans must be in \[1, 100\]"),
        (lambda: VFHParams(n_bins=3601), r"VFHParams\.n_bins must be in \[4, 3600\]"),
        (lambda: LidarParams(n_rays=3601), r"LidarParams\.n_rays must be in \[1, 3600\]"),
        (lambda: SimParams(stall_window=86400.5), r"stall_window must be at most 86400 s"),
    ],
)
def test_size_bounds_refuse_on_construction(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_size_bounds_admit_their_limits():
    MPCParams(horizon=1000)
    QPParams(held_scans=100)
    VFHParams(n_bins=3600)
    LidarParams(n_rays=3600)
    SimParams(stall_window=86400.0)
