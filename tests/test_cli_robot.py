"""``--robot FILE`` on the command line: simulate, compare, sweep and the stability report.

The slow robot (``v_max = 0.1 m/s``) cannot reach open_field's goal, 5 m away, in its 30 s
(3 m at most); SPEC's robot reaches it. The soft robot (``k_act = 2 1/s``) has the linear
channel's plant ``k / (s + k + β)``: its denominator's coefficient is ``k + β = 2.1``, not
SPEC's 5.1.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest

import analysis.stability as stability
from toolbox.cli import main
from toolbox.params import PIDParams, RobotParams, gain_box
from toolbox.runfile import META_KEY
from toolbox.stability import box_fraction, pid_unstable_indicator, validate


@pytest.fixture
def slow(tmp_path: Path) -> Path:
    path = tmp_path / "slow.toml"
    RobotParams(v_max=0.1).to_toml(path)
    return path


@pytest.fixture
def soft(tmp_path: Path) -> Path:
    path = tmp_path / "soft.toml"
    path.write_text("[robot]\nk_act = 2\n", encoding="utf-8")  # by hand, as a user would
    return path


@pytest.fixture
def identified(tmp_path: Path) -> Path:
    # The robot file as `arbiter identify` writes it, from a simulated log of a slow
    # actuator (k_act = 2 1/s): steps in both commands, odometry noise of 5 mm.
    from toolbox.identify import simulate_log, write_csv

    rng = np.random.default_rng(7)
    t = np.arange(0, 30, 0.02)
    cmd = np.repeat(rng.uniform([-0.8, -1.5], [0.8, 1.5], (25, 2)), t.size // 25, axis=0)
    log = simulate_log(t, cmd, robot=RobotParams(k_act=2.0), pose_sigma=0.005, seed=7)
    write_csv(log, tmp_path / "log.csv")
    path = tmp_path / "identified.toml"
    assert main(["identify", str(tmp_path / "log.csv"), "--out", str(path)]) == 0
    return path


def _one_error_line(capsys: pytest.CaptureFixture[str], fragment: str) -> None:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert "Traceback" not in err[0]


def test_simulate_runs_the_robot_of_the_file(slow, capsys):
    argv = ["simulate", "--scenario", "open_field", "--controller", "pid", "--filter", "qp"]
    assert main(argv) == 0
    assert ": goal at t = " in capsys.readouterr().out
    assert main([*argv, "--robot", str(slow)]) == 0
    assert ": timeout at t = 30.00 s" in capsys.readouterr().out


def test_a_run_of_another_robot_is_recorded_and_reruns_bit_for_bit(soft, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["simulate", "--scenario", "open_field", "--controller", "mpc", "--filter", "qp"]
    assert main([*argv, "--robot", str(soft), "--out", str(out)]) == 0
    npz = out / "open_field_mpc_qp.npz"
    with np.load(npz) as data:
        meta = json.loads(str(data[META_KEY][()]))
    assert meta["robot"]["k_act"] == 2.0 and meta["model"] == "default"
    assert meta["filter"]["params"]["robot"]["k_act"] == 2.0
    capsys.readouterr()
    assert main(["rerun", str(npz)]) == 0
    assert "reproduced bit for bit" in capsys.readouterr().out


def test_compare_and_sweep_run_the_robot_of_the_file(slow, capsys):
    common = ["--scenario", "open_field", "--filters", "none,qp", "--robot", str(slow)]
    assert main(["compare", "--controllers", "pid", *common]) == 0
    rows = [ln.split() for ln in capsys.readouterr().out.splitlines() if ln.startswith("pid ")]
    assert [r[:3] for r in rows] == [["pid", "none", "timeout"], ["pid", "qp", "timeout"]]
    assert main(["sweep", "--controllers", "pid", *common]) == 0
    rows = [ln.split() for ln in capsys.readouterr().out.splitlines() if ln.startswith("pid ")]
    # goal, collision, stalled, timeout: both runs time out.
    assert [r[3:] for r in rows] == [["0", "0", "0", "1"], ["0", "0", "0", "1"]]


@pytest.mark.parametrize("command", ["simulate", "compare", "sweep"])
def test_a_bad_robot_file_is_one_line_and_exit_2(command, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nk_act = -1.0\n", encoding="utf-8")
    argv = [command, "--scenario", "open_field"]
    argv += ["--controller", "pid"] if command == "simulate" else []
    argv += ["--robot", str(bad)]
    assert main(argv) == 2
    _one_error_line(capsys, f"robot file '{bad}': [robot] RobotParams.k_act must be finite")
    assert main([*argv[:-1], str(tmp_path / "missing.toml")]) == 2
    _one_error_line(capsys, "missing.toml' does not exist")


def _help(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main([*argv, "--help"])
    assert info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_help_explains_robot(capsys):
    for argv in (["simulate"], ["compare"], ["sweep"], ["report", "stability"]):
        text = _help(argv, capsys)
        assert "--robot FILE" in text and "[robot] table" in text, argv
    report = _help(["report", "stability"], capsys)
    assert "--out DIR" in report and "needs --out" in report
    # The report command's own help names the option.
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    assert "--robot FILE --out DIR" in " ".join(capsys.readouterr().out.split())


def test_a_report_of_another_robot_needs_out_and_a_good_file(soft, tmp_path, capsys):
    assert main(["report", "stability", "--robot", str(soft)]) == 2
    _one_error_line(capsys, "--robot needs --out DIR")
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nwheels = 3\n", encoding="utf-8")
    assert main(["report", "stability", "--robot", str(bad), "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, "[robot] has no field 'wheels' (= 3); allowed: k_act,")
    assert not (tmp_path / "stability").exists()


def test_the_stability_report_of_an_identified_robot_is_its_robots(
    identified, tmp_path, monkeypatch, capsys
):
    # The driver as it runs, on smaller grids and samples (the full one takes minutes).
    monkeypatch.setattr(stability, "WORKERS", 1)
    monkeypatch.setattr(stability, "CROSSCHECK_POINTS", 40)
    monkeypatch.setattr(stability, "TICK_MAP_POINTS", 2)
    monkeypatch.setattr(stability, "NONLINEAR_N", 3)
    monkeypatch.setattr(stability, "NONLINEAR_MAPS", (("pid", "kp_lin", "ki_lin"),))
    monkeypatch.setattr(
        stability,
        "validate",
        lambda c, **kw: validate(c, n_spread=8, n_boundary=0, t_max=15.0, **kw),
    )
    for name in ("pid_map", "approach_map", "robustness_map"):  # coarser grids
        monkeypatch.setattr(stability, name, functools.partial(getattr(stability, name), n=11))
    monkeypatch.setattr(stability, "pid_slices", functools.partial(stability.pid_slices, n=11))
    out = tmp_path / "out"
    assert main(["report", "stability", "--robot", str(identified), "--out", str(out)]) == 0
    robot = RobotParams.from_toml(identified)
    assert abs(robot.k_act - 2.0) < 0.2  # identified from the log, within its noise
    numbers = json.loads((out / "stability" / "numbers.json").read_text(encoding="utf-8"))
    assert numbers["parameters"]["k_act"] == robot.k_act
    # The plant k / (s (s + k + β)) from command to position: its pole from the file's robot.
    den = numbers["plant"]["linear"]["continuous"]["den"]
    assert den == pytest.approx([1.0, robot.k_act + robot.beta_lin, 0.0])
    # A map's number as the library computes it for the file's robot, and not SPEC's.
    box = {k: gain_box(PIDParams)[k] for k in ("kp_lin", "ki_lin", "kd_lin")}
    mine = box_fraction(pid_unstable_indicator("linear", None, robot), box, line="kp_lin")
    spec = box_fraction(pid_unstable_indicator("linear", None, RobotParams()), box, line="kp_lin")
    got = numbers["linear"]["pid"]["unstable_fraction"]["continuous"]
    assert got == pytest.approx(mine.value, rel=1e-12)
    assert got != pytest.approx(spec.value, rel=1e-3)
    manifest = json.loads((out / "stability" / "manifest.json").read_text(encoding="utf-8"))
    assert "k_act" in json.dumps(manifest)  # the report says which robot it is for
    assert not (Path("reports") / "out").exists()
