"""Identification of the robot's model from its logs (toolbox.identify, issue 23).

The logs are made here, independently of the code under test: the model's RK4
(:func:`toolbox.model.rk4`) at a step ten times finer than the odometry's, driven by held
steps in ``v_cmd`` and ``omega_cmd``, with white Gaussian odometry noise of a stated sigma.
The reference values are the simulation's inputs.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from toolbox import identify as ti
from toolbox.cli import main
from toolbox.identify import (
    PARAMETERS,
    Log,
    fit_percent,
    identify,
    read_bag,
    read_csv,
    read_log,
    simulate_log,
)
from toolbox.model import default_model, rk4
from toolbox.params import RobotParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FINE = 0.002  # the simulation's RK4 step [s]
ODOM = 0.02  # the odometry's step [s]: every 10 fine steps
SIGMA = 0.005  # odometry noise [m] on x, y and [rad] on theta


def truth_run(k: float, bl: float, ba: float, acting: np.ndarray) -> np.ndarray:
    """States ``(n + 1, 5)`` of the model from rest under ``acting`` ``(n, 2)``, one per FINE."""
    n = acting.shape[0]
    sweep = rk4(default_model(), FINE).mapaccum(n)
    x = np.asarray(sweep(np.zeros(5), acting.T, np.tile([[k], [bl], [ba]], (1, n))))
    return np.vstack([np.zeros(5), x.T])


def step_commands(rng: np.random.Generator, n: int, hold: int) -> np.ndarray:
    """Held random levels ``(n, 2)``: ``v_cmd`` in [-0.5, 0.8] m/s, ``omega_cmd`` in ±1.5."""
    levels = rng.uniform([-0.5, -1.5], [0.8, 1.5], size=(n // hold + 1, 2))
    return np.repeat(levels, hold, axis=0)[:n]


def make_log(
    k: float,
    bl: float,
    ba: float,
    *,
    delay_steps: int = 0,
    seed: int = 0,
    duration: float = 30.0,
    speed_sigma: float | None = None,
    sigma: float = SIGMA,
) -> Log:
    """A CSV-like log: commands and odometry at 50 Hz, the robot acting ``delay_steps`` late."""
    rng = np.random.default_rng(seed)
    n = round(duration / ODOM)
    cmd = step_commands(rng, n, hold=round(1.2 / ODOM))
    acting = np.zeros_like(cmd)
    acting[delay_steps:] = cmd[: n - delay_steps]
    states = truth_run(k, bl, ba, np.repeat(acting, 10, axis=0))[::10][:n]
    pose = states[:, :3] + sigma * rng.standard_normal((n, 3))
    pose[:, 2] = np.mod(pose[:, 2] + np.pi, 2 * np.pi) - np.pi  # odometry reports wrapped yaw
    speeds = None
    if speed_sigma is not None:
        speeds = states[:, 3:] + speed_sigma * rng.standard_normal((n, 2))
    t = np.arange(n) * ODOM
    return Log(t=t, pose=pose, t_cmd=t, cmd=cmd, speeds=speeds, name=f"seed{seed}")


def make_bag_data(k: float, bl: float, ba: float, seed: int, duration: float = 30.0):
    """Commands at 20 Hz and odometry at about 50 Hz, stamps jittered, not aligned."""
    rng = np.random.default_rng(seed)
    n_fine = round(duration / FINE)
    cmd_idx = np.arange(1, n_fine, 25)  # every 0.05 s, 2 ms after the odometry's grid
    cmd = step_commands(rng, cmd_idx.size, hold=24)  # a new level every 1.2 s
    which = np.searchsorted(cmd_idx, np.arange(n_fine), side="right") - 1
    acting = np.where(which[:, None] >= 0, cmd[np.maximum(which, 0)], 0.0)
    states = truth_run(k, bl, ba, acting)
    odom_idx = (
        np.arange(10, n_fine - 10, 10)
        + rng.integers(-3, 4, size=(n_fine - 20) // 10 + 1)[: np.arange(10, n_fine - 10, 10).size]
    )
    pose = states[odom_idx, :3] + SIGMA * rng.standard_normal((odom_idx.size, 3))
    speeds = states[odom_idx, 3:] + 0.02 * rng.standard_normal((odom_idx.size, 2))
    return cmd_idx * FINE, cmd, odom_idx * FINE, pose, speeds


def inside(result, truth: dict[str, float]) -> list[bool]:
    return [result.intervals[n][0] <= truth[n] <= result.intervals[n][1] for n in PARAMETERS]


def z_scores(result, truth: dict[str, float]) -> np.ndarray:
    return np.array([(result.estimates[n] - truth[n]) / result.stderr[n] for n in PARAMETERS])


# ------------------------------------------------------------------------------------------
# Recovery of known parameters

#: 20 robots across k_act 1-20 1/s and drags 0-1 1/s; every other one with a delay of three
#: odometry steps (0.06 s, searched up to 0.1 s); every third one with measured speeds
#: (sigma 0.02). The seeds are the case numbers 0..19, fixed before the first run.
CASES = [
    (k, bl, ba, 3 if i % 2 else 0, i)
    for i, (k, (bl, ba)) in enumerate(
        (k, b)
        for k in (1.0, 2.0, 5.0, 10.0, 20.0)
        for b in ((0.0, 0.5), (0.3, 1.0), (1.0, 0.0), (0.6, 0.2))
    )
]


def test_95_percent_intervals_cover_the_true_parameters() -> None:
    """60 intervals (20 fits x 3 parameters): at least 51 (85 %) hold the true value.

    If each interval covers with probability 0.95, the number covering is Binomial(60,
    0.95) (the fits are independent: their own seeds and data): mean 57, and fewer than 51
    has probability ``stats.binom.cdf(50, 60, 0.95)`` = 0.0007 (asserted below). A
    covariance too small by a factor 2 (intervals 0.71 times too short: coverage 83 %)
    would fail with probability 0.55, by a factor 4 (coverage 68 %) almost surely. Bias is
    checked separately: the mean z-score of each parameter over the 20 fits lies within
    ±3/sqrt(20) of 0 (3 standard errors of the mean of standard normal z-scores).
    """
    assert stats.binom.cdf(50, 60, 0.95) < 0.001
    covered, zs, widths = 0, [], []
    for k, bl, ba, delay, seed in CASES:
        speed_sigma = 0.02 if seed % 3 == 0 else None
        log = make_log(k, bl, ba, delay_steps=delay, seed=seed, speed_sigma=speed_sigma)
        result = identify(log, max_delay=0.1 if delay else 0.0, validation=0.0)
        truth = {"k_act": k, "beta_lin": bl, "beta_ang": ba}
        covered += sum(inside(result, truth))
        zs.append(z_scores(result, truth))
        widths.append([result.intervals[n][1] - result.intervals[n][0] for n in PARAMETERS])
        # The delay is found exactly: three steps, against a 0.02 s grid.
        assert result.delay == pytest.approx(delay * ODOM, abs=1e-9)
        if delay:
            assert result.delay_interval[0] <= delay * ODOM <= result.delay_interval[1]
    assert covered >= 51, f"{covered} of 60 intervals cover the truth"
    assert np.all(np.abs(np.mean(zs, axis=0)) < 3 / math.sqrt(len(CASES)))
    # Informative intervals (a huge interval covers anything): k_act within ±3 % at k = 20
    # (its worst case, the lag 0.05 s being 2.5 odometry steps), drags within ±0.05 1/s.
    widths = np.array(widths)
    assert np.all(widths[:, 0] < 0.06 * np.array([c[0] for c in CASES]))
    assert np.all(widths[:, 1:] < 0.1)


def test_a_wrong_delay_costs_more_and_the_delay_interval_is_narrow() -> None:
    log = make_log(5.0, 0.3, 0.5, delay_steps=4, seed=101)
    result = identify(log, max_delay=0.2, validation=0.0)
    grid, cost = result.delay_profile.T
    assert grid == pytest.approx(np.arange(11) * ODOM)
    assert result.delay == pytest.approx(0.08)
    assert int(np.argmin(cost)) == 4
    # One step away is outside the 95 % profile interval: 0.02 s resolves a 0.2 s lag.
    assert result.delay_interval == pytest.approx((0.08, 0.08))


def test_validation_fit_is_high_on_held_out_data() -> None:
    log = make_log(5.0, 0.2, 0.4, seed=102, speed_sigma=0.02, duration=40.0)
    result = identify(log, validation=0.25)
    assert set(result.fit) == {"x", "y", "theta", "v", "omega"}
    # Noise 0.005 m against metres of travel, 0.02 m/s against speeds of ~0.5: a correct
    # model simulates the held-out 10 s within a few per cent.
    assert min(result.fit.values()) > 90.0
    assert result.validation and result.validation[0]["y_sim"].shape[1] == 5
    # The noise is estimated from the residuals: the stated sigma.
    assert result.sigma["x"] == pytest.approx(SIGMA, rel=0.15)


def test_fit_percent_matches_its_definition() -> None:
    y = np.array([0.0, 1.0, 3.0, 2.0])
    yh = np.array([0.5, 1.0, 2.0, 2.0])
    expected = 100 * (1 - math.sqrt(0.25 + 1.0) / math.sqrt(np.sum((y - 1.5) ** 2)))
    assert fit_percent(y, yh) == pytest.approx(expected)
    assert math.isnan(fit_percent([1.0, 1.0], [1.0, 2.0]))


def test_simulate_log_matches_the_fine_rk4_and_clamps() -> None:
    t = np.arange(0, 2, ODOM)
    cmd = np.tile([1.5, 0.5], (t.size, 1))  # above v_max = 1.0
    robot = RobotParams(k_act=4.0, beta_lin=0.2, beta_ang=0.3)
    log = simulate_log(t, cmd, robot=robot, speed_sigma=0.0)
    states = truth_run(4.0, 0.2, 0.3, np.repeat(np.tile([1.0, 0.5], (t.size, 1)), 10, axis=0))
    assert log.speeds is not None
    assert log.speeds[-1] == pytest.approx(states[::10][t.size - 1, 3:], abs=1e-8)
    assert np.all(log.cmd[:, 0] == 1.5)  # the log keeps the command as sent


# ------------------------------------------------------------------------------------------
# Log formats


def write_csv(path: Path, log: Log, *, extra: bool = True) -> None:
    cols = ["t", "v_cmd", "omega_cmd", "x", "y", "theta"]
    data = np.column_stack([log.t, log.cmd, log.pose])
    if log.speeds is not None:
        cols += ["v", "omega"]
        data = np.column_stack([data, log.speeds])
    if extra:
        cols.append("battery")
        data = np.column_stack([data, np.full(log.n, 12.1)])
    lines = [",".join(cols)] + [",".join(repr(float(v)) for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")


def test_csv_round_trip_and_identification(tmp_path: Path) -> None:
    log = make_log(3.0, 0.4, 0.2, seed=103, speed_sigma=0.02)
    path = tmp_path / "robot.csv"
    write_csv(path, log)
    back = read_csv(path)
    assert np.array_equal(back.t, log.t) and np.array_equal(back.pose, log.pose)
    assert back.speeds is not None and np.array_equal(back.speeds, log.speeds)
    result = identify(back, validation=0.0)
    truth = {"k_act": 3.0, "beta_lin": 0.4, "beta_ang": 0.2}
    # One fit: each estimate within 4 standard errors (a miss by chance: 6e-5 each).
    assert np.all(np.abs(z_scores(result, truth)) < 4)


def test_irregular_stamps_and_commands_between_samples(tmp_path: Path) -> None:
    """Odometry jittered by up to 6 ms, commands at 20 Hz off its grid: pieces of steps."""
    t_cmd, cmd, t_odo, pose, speeds = make_bag_data(6.0, 0.5, 0.8, seed=104)
    log = Log(t=t_odo, pose=pose, t_cmd=t_cmd, cmd=cmd, speeds=speeds)
    result = identify(log, validation=0.0)
    truth = {"k_act": 6.0, "beta_lin": 0.5, "beta_ang": 0.8}
    assert np.all(np.abs(z_scores(result, truth)) < 4)


def write_bag(
    path: Path, storage: str, data, *, stamped: bool = False, topics=None, odom_stamps=None
) -> None:
    """A bag written by rosbags' own writer; ``odom_stamps`` [s] overrides the headers."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    t_cmd, cmd, t_odo, pose, speeds = data
    origin = 1_700_000_000_000_000_000  # ROS time of a real robot, in ns
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    cmd_topic, odom_topic = topics or ("/cmd_vel", "/odom")

    def header(ns: int):
        return types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id="odom",
        )

    def vec(x: float, y: float, z: float):
        return types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def twist(v: float, w: float):
        return types["geometry_msgs/msg/Twist"](linear=vec(v, 0.0, 0.0), angular=vec(0, 0, w))

    cmd_type = "geometry_msgs/msg/TwistStamped" if stamped else "geometry_msgs/msg/Twist"
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        c_conn = writer.add_connection(cmd_topic, cmd_type, typestore=store)
        o_conn = writer.add_connection(odom_topic, "nav_msgs/msg/Odometry", typestore=store)
        events = [(round(t * 1e9), 0, i) for i, t in enumerate(t_cmd)]
        events += [(round(t * 1e9), 1, i) for i, t in enumerate(t_odo)]
        for ns, kind, i in sorted(events):
            stamp = origin + ns
            if kind == 0:
                msg = twist(*cmd[i])
                if stamped:
                    msg = types["geometry_msgs/msg/TwistStamped"](header=header(stamp), twist=msg)
                writer.write(c_conn, stamp, store.serialize_cdr(msg, cmd_type))
            else:
                x, y, th = pose[i]
                if odom_stamps is not None:
                    stamp = origin + round(odom_stamps[i] * 1e9)
                q = types["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)
                )
                p = types["geometry_msgs/msg/Pose"](
                    position=types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q
                )
                msg = types["nav_msgs/msg/Odometry"](
                    header=header(stamp),
                    child_frame_id="base_link",
                    pose=types["geometry_msgs/msg/PoseWithCovariance"](
                        pose=p, covariance=np.zeros(36)
                    ),
                    twist=types["geometry_msgs/msg/TwistWithCovariance"](
                        twist=twist(*speeds[i]), covariance=np.zeros(36)
                    ),
                )
                # The bag records a message a little after its stamp.
                record = origin + ns + 1_000_000
                writer.write(o_conn, record, store.serialize_cdr(msg, msg.__msgtype__))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_written_by_rosbags_is_read_and_identified(tmp_path: Path, storage: str) -> None:
    data = make_bag_data(4.0, 0.3, 0.6, seed=105 if storage == "mcap" else 106)
    bag = tmp_path / f"bag_{storage}"
    write_bag(bag, storage, data)
    log = read_log(bag)
    t_cmd, cmd, t_odo, pose, speeds = data
    # Times from the first message; the pose round-trips through the quaternion.
    assert log.t == pytest.approx(t_odo - t_cmd[0], abs=1e-9)
    assert log.t_cmd == pytest.approx(t_cmd - t_cmd[0], abs=1e-9)
    assert np.array_equal(log.cmd, cmd)
    assert log.pose[:, :2] == pytest.approx(pose[:, :2], abs=1e-12)
    wrapped = np.mod(pose[:, 2] + np.pi, 2 * np.pi) - np.pi
    assert log.pose[:, 2] == pytest.approx(wrapped, abs=1e-9)
    assert log.speeds is not None and log.speeds == pytest.approx(speeds, abs=1e-12)
    result = identify(log, validation=0.2)
    truth = {"k_act": 4.0, "beta_lin": 0.3, "beta_ang": 0.6}
    assert np.all(np.abs(z_scores(result, truth)) < 4)


def test_bag_with_twist_stamped_and_other_topic_names(tmp_path: Path) -> None:
    data = make_bag_data(4.0, 0.3, 0.6, seed=107, duration=8.0)
    bag = tmp_path / "stamped"
    write_bag(bag, "mcap", data, stamped=True, topics=("/robot/cmd", "/robot/odom"))
    log = read_bag(bag, cmd_topic="/robot/cmd", odom_topic="/robot/odom")
    assert log.t_cmd == pytest.approx(data[0] - data[0][0], abs=1e-9)
    with pytest.raises(ValueError, match=r"no topic '/cmd_vel'.*/robot/cmd \(geometry_msgs"):
        read_bag(bag)


def test_several_logs_are_pooled() -> None:
    truth = {"k_act": 5.0, "beta_lin": 0.3, "beta_ang": 0.3}
    logs = [make_log(5.0, 0.3, 0.3, seed=s, duration=12.0) for s in (108, 109, 110)]
    one = identify(logs[0], validation=0.0)
    pooled = identify(logs, validation=0.0)
    assert np.all(np.abs(z_scores(pooled, truth)) < 4)
    # Three times the data: standard errors shrink (by about sqrt(3)).
    for name in PARAMETERS:
        assert pooled.stderr[name] < 0.8 * one.stderr[name]


# ------------------------------------------------------------------------------------------
# Bad data


def csv_text(rows: list[str], header: str = "t,v_cmd,omega_cmd,x,y,theta") -> str:
    return header + "\n" + "\n".join(rows) + "\n"


def test_nan_odometry_rows_are_dropped_with_a_note(tmp_path: Path) -> None:
    log = make_log(5.0, 0.3, 0.3, seed=111, duration=20.0)
    path = tmp_path / "nan.csv"
    write_csv(path, log, extra=False)
    lines = path.read_text().splitlines()
    for i in (50, 51, 300):
        cells = lines[i].split(",")
        cells[3] = "nan" if i != 300 else ""
        lines[i] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    back = read_csv(path)
    assert back.n == log.n - 3 and back.t_cmd.size == log.n  # commands kept
    assert any("3 rows" in n for n in back.notes)
    result = identify(back, validation=0.0)
    assert all(np.isfinite(list(result.estimates.values())))
    assert any("3 rows" in n for n in result.notes)
    assert np.all(np.abs(z_scores(result, {"k_act": 5.0, "beta_lin": 0.3, "beta_ang": 0.3})) < 4)


def test_a_non_finite_command_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(csv_text(["0,0.5,0,0,0,0", "0.02,nan,0,0,0,0"]))
    with pytest.raises(ValueError, match=r"row 3: the command .* must be finite"):
        read_csv(path)


def test_duplicate_and_unsorted_stamps(tmp_path: Path) -> None:
    path = tmp_path / "dup.csv"
    path.write_text(csv_text(["0,0.5,0,0,0,0", "0.02,0.5,0,0.01,0,0", "0.02,0.5,0,0.01,0,0"]))
    log = read_csv(path)
    assert log.n == 2 and "dropped 1 exactly repeated rows" in log.notes
    path.write_text(csv_text(["0,0.5,0,0,0,0", "0.02,0.5,0,0.01,0,0", "0.02,0.5,0,0.02,0,0"]))
    with pytest.raises(ValueError, match=r"rows 3 and 4 have the same stamp"):
        read_csv(path)
    path.write_text(csv_text(["0,0.5,0,0,0,0", "0.04,0.5,0,0.01,0,0", "0.02,0.5,0,0.02,0,0"]))
    with pytest.raises(ValueError, match=r"strictly increasing.*0.02 after 0.04"):
        read_csv(path)


def test_missing_columns_and_bad_cells(tmp_path: Path) -> None:
    path = tmp_path / "cols.csv"
    path.write_text(csv_text(["0,0.5,0,0,0"], header="t,v_cmd,omega_cmd,x,y"))
    with pytest.raises(ValueError, match=r"missing theta"):
        read_csv(path)
    path.write_text(csv_text(["0,0.5,0,0,0,0,0.1"], header="t,v_cmd,omega_cmd,x,y,theta,v"))
    with pytest.raises(ValueError, match=r"both columns v and omega"):
        read_csv(path)
    path.write_text(csv_text(["0,0.5,0,zero,0,0"]))
    with pytest.raises(ValueError, match=r"row 2, column x: not a number"):
        read_csv(path)
    (tmp_path / "log.txt").write_text("x")
    with pytest.raises(ValueError, match=r"must be a .csv file or a ROS 2 bag"):
        read_log(tmp_path / "log.txt")


def test_a_gap_splits_the_log_and_the_fit_holds() -> None:
    log = make_log(5.0, 0.3, 0.3, seed=112, duration=30.0)
    keep = np.ones(log.n, dtype=bool)
    keep[600:700] = False  # two seconds of odometry lost (a forward clock jump looks alike)
    gapped = Log(t=log.t[keep], pose=log.pose[keep], t_cmd=log.t_cmd, cmd=log.cmd)
    result = identify(gapped, validation=0.0)
    assert any("split at 1 gaps" in n for n in result.notes)
    assert np.all(np.abs(z_scores(result, {"k_act": 5.0, "beta_lin": 0.3, "beta_ang": 0.3})) < 4)
    # A clock that jumps 2 s forward (rows continuous, stamps not): the same split. Without
    # it the 2 s step would be integrated under one command and bias the estimate.
    t = log.t.copy()
    t[600:] += 2.0
    jumped = Log(t=t, pose=log.pose, t_cmd=t, cmd=log.cmd)
    result = identify(jumped, validation=0.0)
    assert any("split at 1 gaps" in n for n in result.notes)
    assert np.all(np.abs(z_scores(result, {"k_act": 5.0, "beta_lin": 0.3, "beta_ang": 0.3})) < 4)


def test_a_clock_that_jumps_back_in_a_bag_is_an_error(tmp_path: Path) -> None:
    t_cmd, cmd, t_odo, pose, speeds = make_bag_data(4.0, 0.3, 0.6, seed=113, duration=4.0)
    stamps = t_odo.copy()
    stamps[100:] -= 0.5  # the odometry's clock steps back half a second; the bag's does not
    bag = tmp_path / "jump"
    write_bag(bag, "sqlite3", (t_cmd, cmd, t_odo, pose, speeds), odom_stamps=stamps)
    with pytest.raises(ValueError, match=r"/odom: stamps must be increasing.*jumped back"):
        read_bag(bag)


def test_a_missing_topic_is_named(tmp_path: Path) -> None:
    data = make_bag_data(4.0, 0.3, 0.6, seed=114, duration=2.0)
    bag = tmp_path / "topics"
    write_bag(bag, "sqlite3", data, topics=("/cmd_vel", "/wheel_odom"))
    with pytest.raises(ValueError, match=r"no topic '/odom'.*/wheel_odom \(nav_msgs/msg/Odometry"):
        read_bag(bag)


def constant_log(v: float, w: float, duration: float = 20.0, seed: int = 115) -> Log:
    """A robot already at its steady speed under a constant command (no transient)."""
    k, bl, ba = 5.0, 0.3, 0.3
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration, ODOM)
    vs, ws = k / (k + bl) * v, k / (k + ba) * w
    theta = ws * t
    if ws:
        x, y = vs / ws * np.sin(theta), vs / ws * (1 - np.cos(theta))
    else:
        x, y = vs * t, 0 * t
    pose = np.column_stack([x, y, theta]) + SIGMA * rng.standard_normal((t.size, 3))
    return Log(t=t, pose=pose, t_cmd=t, cmd=np.tile([v, w], (t.size, 1)))


def test_one_constant_speed_cannot_identify_the_lag() -> None:
    with pytest.raises(ValueError, match=r"too little excitation.*k_act.*beta_lin.*steps") as e:
        identify(constant_log(0.5, 0.4), validation=0.0)
    assert "v_cmd" in str(e.value)


def test_no_turning_cannot_identify_beta_ang() -> None:
    rng = np.random.default_rng(116)
    n = round(15.0 / ODOM)
    cmd = step_commands(rng, n, hold=round(1.2 / ODOM))
    cmd[:, 1] = 0.0  # straight ahead and back only
    states = truth_run(5.0, 0.3, 0.3, np.repeat(cmd, 10, axis=0))[::10][:n]
    pose = states[:, :3] + SIGMA * rng.standard_normal((n, 3))
    t = np.arange(n) * ODOM
    straight = Log(t=t, pose=pose, t_cmd=t, cmd=cmd)
    with pytest.raises(
        ValueError, match=r"excitation: .*; beta_ang not identified; drive steps in omega_cmd"
    ):
        identify(straight, validation=0.0)


def test_a_constant_command_cannot_date_a_delay() -> None:
    with pytest.raises(ValueError, match=r"excitation for the delay.*flat over 0..0.1 s"):
        identify(constant_log(0.5, 0.4), max_delay=0.1, validation=0.0)


def test_bad_arguments_are_named() -> None:
    log = make_log(5.0, 0.3, 0.3, seed=117, duration=5.0)
    with pytest.raises(ValueError, match=r"validation must be in \[0, 0.9\], got 2"):
        identify(log, validation=2)
    with pytest.raises(ValueError, match=r"max_delay must be finite and >= 0, got -1"):
        identify(log, max_delay=-1)
    with pytest.raises(ValueError, match=r"too few odometry samples"):
        identify(Log(t=[0.0, 0.02], pose=np.zeros((2, 3)), t_cmd=[0.0], cmd=[[0.0, 0.0]]))
    n = ti.MAX_SAMPLES + 1
    huge = Log(t=np.arange(n) * 0.02, pose=np.zeros((n, 3)), t_cmd=[0.0], cmd=[[0.0, 0.0]])
    with pytest.raises(ValueError, match=rf"{n} odometry samples, at most {n - 1} are"):
        identify(huge)
    with pytest.raises(ValueError, match=r"Log.t must be strictly increasing"):
        Log(t=[0.0, 0.0], pose=np.zeros((2, 3)), t_cmd=[0.0], cmd=[[0.0, 0.0]])


# ------------------------------------------------------------------------------------------
# The command line


def test_arbiter_identify_writes_a_robot_toml(tmp_path: Path, capsys) -> None:
    log = make_log(8.0, 0.2, 0.5, delay_steps=2, seed=118, speed_sigma=0.02)
    csv_path = tmp_path / "robot log.csv"
    write_csv(csv_path, log)
    out, fig = tmp_path / "robot.toml", tmp_path / "fit.png"
    argv = ["identify", str(csv_path), "--out", str(out), "--max-delay", "0.1"]
    assert main([*argv, "--figure", str(fig)]) == 0
    stdout = capsys.readouterr().out
    assert "k_act" in stdout and "fit % on held-out data" in stdout
    assert "delay     =    0.0400 s" in stdout
    table = tomllib.loads(out.read_text())["robot"]
    robot = RobotParams.from_toml(out)  # the reader of --robot FILE
    assert robot == RobotParams(**table)
    assert set(table) == set(RobotParams.__dataclass_fields__)
    assert abs(robot.k_act - 8.0) < 0.5
    assert robot.v_max == pytest.approx(np.abs(log.cmd[:, 0]).max())
    assert "# Robot identified by `arbiter identify`" in out.read_text()
    # The file drives a simulation (the other commands read it as simulate does).
    assert (
        main(["simulate", "--robot", str(out), "--scenario", "open_field", "--controller", "pid"])
        == 0
    )
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 10_000


def test_arbiter_identify_bad_input_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r.toml"
    assert main(["identify", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such log" in err
    flat = tmp_path / "flat.csv"
    flat.write_text(csv_text([f"{i * 0.02},0.5,0,{i * 0.01},0,0" for i in range(300)]))
    assert main(["identify", str(flat), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "too little excitation" in err
    assert not out.exists()
    assert main(["identify", str(flat), "--out", str(tmp_path / "no" / "r.toml")]) == 2
    assert "--out must be a file in an existing folder" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------
# Speed limits


def saturated_log(seed: int, vmax: float, wmax: float) -> Log:
    """Commands up to 1.28 m/s and 2.4 rad/s; the robot clamps them to vmax, wmax first."""
    rng = np.random.default_rng(seed)
    n = round(30.0 / ODOM)
    cmd = 1.6 * step_commands(rng, n, hold=round(1.2 / ODOM))
    acting = np.clip(cmd, [-vmax, -wmax], [vmax, wmax])
    states = truth_run(6.0, 0.2, 0.4, np.repeat(acting, 10, axis=0))[::10][:n]
    pose = states[:, :3] + SIGMA * rng.standard_normal((n, 3))
    t = np.arange(n) * ODOM
    return Log(t=t, pose=pose, t_cmd=t, cmd=cmd)


def test_speed_limits_are_estimated_where_the_commands_exceed_them() -> None:
    log = saturated_log(119, vmax=0.9, wmax=1.8)
    result = identify(log, limits=True, validation=0.0)
    truth = {"k_act": 6.0, "beta_lin": 0.2, "beta_ang": 0.4, "v_max": 0.9, "omega_max": 1.8}
    assert result.parameters == (*PARAMETERS, "v_max", "omega_max")
    assert result.covariance.shape == (5, 5)
    z = [(result.estimates[n] - v) / result.stderr[n] for n, v in truth.items()]
    assert np.all(np.abs(z) < 4)
    robot = result.robot()
    assert robot.v_max == result.estimates["v_max"] and robot.omega_max < 1.81
    # Without the clamp in the model the same log gives a biased lag: k_act off by > 10 %.
    plain = identify(log, validation=0.0)
    assert abs(plain.estimates["k_act"] - 6.0) > 0.6


def test_limits_not_reached_are_not_seen() -> None:
    log = make_log(6.0, 0.2, 0.4, seed=120)
    result = identify(log, limits=True, validation=0.0)
    assert result.parameters == PARAMETERS
    assert sum("the limit is not seen in the data" in n for n in result.notes) == 2
    assert result.limits["v_max"] == pytest.approx(np.abs(log.cmd[:, 0]).max())
    assert np.all(np.abs(z_scores(result, {"k_act": 6.0, "beta_lin": 0.2, "beta_ang": 0.4})) < 4)


# ------------------------------------------------------------------------------------------
# Writing logs


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_write_bag_and_write_csv_round_trip(tmp_path: Path, storage: str) -> None:
    log = make_log(5.0, 0.3, 0.3, seed=121, duration=3.0, speed_sigma=0.02)
    ti.write_bag(log, tmp_path / "bag", storage=storage, start=1.7e9)
    back = read_bag(tmp_path / "bag")
    assert back.t == pytest.approx(log.t, abs=1e-9)
    assert np.array_equal(back.cmd, log.cmd) and np.array_equal(back.speeds, log.speeds)
    assert back.pose == pytest.approx(log.pose, abs=1e-12)
    ti.write_csv(log, tmp_path / "log.csv")
    again = read_csv(tmp_path / "log.csv")
    assert np.array_equal(again.pose, log.pose) and np.array_equal(again.cmd, log.cmd)
    with pytest.raises(ValueError, match=r"exists"):
        ti.write_bag(log, tmp_path / "bag")
    # A driver that leaves the odometry's twist at zero: not taken as measured speeds.
    ti.write_bag(replace(log, speeds=None), tmp_path / "no_twist", storage=storage)
    blank = read_bag(tmp_path / "no_twist")
    assert blank.speeds is None and any("twist is zero throughout" in n for n in blank.notes)
    with pytest.raises(ValueError, match=r"storage must be 'sqlite3' or 'mcap', got 'zip'"):
        ti.write_bag(log, tmp_path / "other", storage="zip")
