"""Channel design against python-control's margins and textbook plants; tuning, gain files."""

from __future__ import annotations

import itertools
import math
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

from toolbox.cli import main
from toolbox.controllers import CONTROLLERS
from toolbox.linear import channel_plant, loop_tf
from toolbox.params import PParams, gain_box
from toolbox.tune import (
    DesignError,
    TuneResult,
    design_channel,
    design_loop,
    design_params,
    gains_toml,
    held_out,
    linear_margins,
    margin_shortfall,
    mean_interval,
    parse_gains,
    path_distance,
    pid_tf,
    read_gains,
    tune,
)

DT = 0.02


def _oracle(loop: control.TransferFunction) -> tuple[float, float]:
    """PM [deg] and ω_c from python-control's own margins, from scratch.

    ``C`` and ``P`` multiplied again by python-control and the margins asked for every crossing
    (``returnall``), so that the spurious low-frequency phase crossovers of a discrete loop
    with an integrator (where ``|L| >> 1``) can be set aside here as the docs of
    :func:`toolbox.stability.margins_control` describe; the smallest phase margin is kept.
    """
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # its division at z = 1
        _, pm, _, _, wgc, _ = control.stability_margins(loop, returnall=True, method="poly")
    pm, wgc = np.atleast_1d(pm), np.atleast_1d(wgc)
    j = int(np.argmin(pm))
    return float(pm[j]), float(wgc[j])


PLANT_CASES = [
    # (label, plant, form, crossover [rad/s], phase margin [deg])
    ("linear, continuous, PI", channel_plant("linear"), "pi", 1.0, 60.0),
    ("linear, dt, PI", channel_plant("linear", dt=DT), "pi", 1.5, 60.0),
    ("linear, dt, PID", channel_plant("linear", dt=DT), "pid", 5.0, 60.0),
    ("angular, continuous, PID", channel_plant("angular"), "pid", 6.0, 50.0),
    ("angular, dt, PI", channel_plant("angular", dt=DT), "pi", 2.0, 45.0),
    ("angular, dt, PID", channel_plant("angular", dt=DT), "pid", 8.0, 60.0),
    # Textbook plants, independent of the model: a type-1 second order and a first-order lag.
    ("1/(s(s+1)), PI", control.tf([1.0], [1.0, 1.0, 0.0]), "pi", 0.3, 50.0),
    ("1/(s(s+1)), PID", control.tf([1.0], [1.0, 1.0, 0.0]), "pid", 2.0, 60.0),
    ("1/(s+1), PI", control.tf([1.0], [1.0, 1.0]), "pi", 3.0, 70.0),
    (
        "1/(s+1) at 0.05 s, PI",
        control.sample_system(control.tf([1.0], [1.0, 1.0]), 0.05),
        "pi",
        2.0,
        60.0,
    ),
]


@pytest.mark.parametrize(
    ("plant", "form", "crossover", "phase_margin"),
    [c[1:] for c in PLANT_CASES],
    ids=[c[0] for c in PLANT_CASES],
)
def test_design_meets_its_targets_by_python_control(
    plant: control.TransferFunction, form: str, crossover: float, phase_margin: float
) -> None:
    d = design_loop(plant, form, crossover=crossover, phase_margin=phase_margin)  # type: ignore[arg-type]
    dt = None if plant.isctime() else plant.dt
    loop = pid_tf(d.kp, d.ki, d.kd, dt) * plant
    pm, wc = _oracle(loop)
    assert abs(pm - phase_margin) <= 1.0
    assert abs(wc - crossover) <= 0.02 * crossover
    # The closed loop is stable, by python-control's poles of the feedback.
    poles = control.feedback(loop, 1).poles()
    assert np.all(np.abs(poles) < 1.0) if dt else np.all(poles.real < 0.0)
    assert d.kp > 0 and d.ki >= 0 and d.kd >= 0


def test_p_design_on_the_textbook_plant_is_analytic() -> None:
    # L = K / (s (s + 1)): PM = 90° - atan ω_c, |L(jω_c)| = 1 gives K = ω_c √(1 + ω_c²).
    for pm in (30.0, 45.0, 60.0):
        d = design_loop(control.tf([1.0], [1.0, 1.0, 0.0]), "p", phase_margin=pm)
        w = math.tan(math.radians(90.0 - pm))
        assert d.margins.crossover_rad_s == pytest.approx(w, rel=1e-6)
        assert d.kp == pytest.approx(w * math.sqrt(1 + w * w), rel=1e-6)


def test_pi_design_on_a_first_order_lag_is_analytic() -> None:
    # P = 1/(s+1), C = Kp + Ki/s: ∠L(jω) = atan(ω Kp/Ki) - 90° - atan ω, |L| = 1 at ω_c.
    w, pm = 3.0, 70.0
    d = design_loop(control.tf([1.0], [1.0, 1.0]), "pi", crossover=w, phase_margin=pm)
    lead = math.radians(pm - 90.0) + math.atan(w)  # ∠(Kp + Ki/(jω)) + 90° = atan(ω Kp / Ki)
    ratio = math.tan(lead) / w  # Kp / Ki
    ki = w * math.sqrt(1 + w * w) / math.sqrt(1 + (w * ratio) ** 2)
    assert d.ki == pytest.approx(ki, rel=1e-9)
    assert d.kp == pytest.approx(ki * ratio, rel=1e-9)


@pytest.mark.parametrize("dt", [None, DT])
def test_the_model_channels_are_designed_from_the_model_plant(dt: float | None) -> None:
    d = design_channel("angular", "pid", crossover=4.0, dt=dt)
    assert d.loop.isctime() == (dt is None)
    loop = pid_tf(*d.gains, dt) * channel_plant("angular", dt=dt)
    pm, wc = _oracle(loop)
    assert pm == pytest.approx(60.0, abs=1.0)
    assert wc == pytest.approx(4.0, rel=0.02)


def test_fastest_crossover_meets_the_margins_and_is_the_edge() -> None:
    box = {"kp": (0.1, 5.0), "ki": (0.0, 1.0), "kd": (0.0, 1.0)}
    d = design_channel("linear", "pid", dt=DT, bounds=box, gain_margin_db=6.0)
    assert d.fastest
    pm, wc = _oracle(d.loop)
    assert pm == pytest.approx(60.0, abs=1.0)
    assert d.margins.gain_margin_db >= 6.0
    assert all(lo <= g <= hi for g, (lo, hi) in zip(d.gains, box.values(), strict=True))
    # 1 % faster is refused: the edge was found, not a point below it.
    with pytest.raises(DesignError):
        design_channel("linear", "pid", crossover=1.01 * wc, dt=DT, bounds=box)


@pytest.mark.parametrize(
    ("controller", "form", "crossover"),
    [
        ("p", None, None),
        ("pid", None, None),
        ("pid", "pi", {"linear": 1.0, "angular": 2.0}),
        ("pid", "pid", {"angular": 2.5}),
    ],
)
def test_designed_parameter_sets_run_as_designed(
    controller: str, form: str | None, crossover: dict | None
) -> None:
    params, designs = design_params(controller, crossover, form=form)  # type: ignore[arg-type]
    box = gain_box(type(params))
    for name, (lo, hi) in box.items():
        assert lo <= getattr(params, name) <= hi
    for ch, d in designs.items():
        # The loop of the parameter set as the analysis reads the law (loop_tf), by
        # python-control: the design's crossover and margin.
        pm, wc = _oracle(loop_tf(params, ch, dt=DT))
        assert pm == pytest.approx(60.0, abs=1.0)
        target = (crossover or {}).get(ch)
        assert wc == pytest.approx(target if target else d.crossover_target_rad_s, rel=0.02)


def test_design_params_refuses_what_it_does_not_cover() -> None:
    with pytest.raises(ValueError, match="controller must be one of 'p', 'pid'"):
        design_params("pp")
    with pytest.raises(ValueError, match="takes form 'p' only"):
        design_params("p", form="pi")
    with pytest.raises(DesignError, match=r"ki = 1.063 outside \[0, 1\]"):
        design_params("pid", {"linear": 3.0})


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"form": "pi", "crossover": 5.0}, "fastest crossover that meets PM 60"),
        ({"form": "p", "crossover": 2.0}, "a P law's"),
        ({"form": "pid", "crossover": 160.0}, "Nyquist"),
    ],
)
def test_an_unreachable_target_says_the_best_that_can(kwargs: dict, words: str) -> None:
    with pytest.raises(DesignError) as info:
        design_channel("linear", dt=DT, **kwargs)
    text = str(info.value)
    if words == "a P law's":
        assert "phase margin 67.4" in text  # a P law at 2 rad/s has the margin it has
    else:
        assert words in text
    best = info.value.best_crossover_rad_s
    assert math.isfinite(best) and best > 0
    assert f"{best:.4g}" in text
    # The best it names is itself met.
    form = kwargs["form"]
    ok = design_channel("linear", form, crossover=best * (1 - 1e-6), dt=DT) if form != "p" else None
    assert ok is None or abs(ok.margins.phase_margin_deg - 60.0) <= 1.0


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"form": "pd"}, "form must be one of"),
        ({"phase_margin": 190.0}, "phase_margin must be in (0, 180)"),
        ({"crossover": -1.0}, "crossover must be finite and > 0"),
        ({"bounds": {"kq": (0, 1)}}, "unknown gain 'kq'"),
    ],
)
def test_bad_arguments_are_refused(kwargs: dict, words: str) -> None:
    with pytest.raises(ValueError, match=r".") as info:
        design_loop(channel_plant("linear"), **kwargs)
    assert words in str(info.value)


# --------------------------------------------------------------------------------------------
# Tuning through the nonlinear loop
# --------------------------------------------------------------------------------------------

#: A small search: P with the DWA filter on clutter worlds 0-3 (SPEC's defaults collide in
#: most of them), 3 x 2 members over 3 generations.
SMALL = {"filter": "dwa", "seeds": range(4), "popsize": 3, "generations": 3, "seed": 7}


@pytest.fixture(scope="module")
def small_tune() -> TuneResult:
    return tune("p", **SMALL)


def test_the_same_seed_gives_the_same_gains(small_tune: TuneResult) -> None:
    again = tune("p", **SMALL)
    assert again.gains == small_tune.gains
    assert np.array_equal(again.history, small_tune.history)
    other = tune("p", **{**SMALL, "seed": 8})
    assert other.gains != small_tune.gains


def test_the_history_is_a_best_so_far_and_ends_at_the_result(small_tune: TuneResult) -> None:
    h = small_tune.history
    assert h.shape == (SMALL["generations"] + 1,)
    assert np.all(np.diff(h) <= 0.0)
    assert h[-1] == small_tune.cost <= small_tune.default_cost  # the defaults are a member


def test_tuning_improves_on_held_out_worlds(small_tune: TuneResult) -> None:
    seeds = range(100, 130)  # distinct from the tuning seeds 0-3
    assert not set(seeds) & set(small_tune.seeds)
    h = held_out(
        {"spec": small_tune.default, "tuned": small_tune.params}, "p", seeds=seeds, filter="dwa"
    )
    gain = h.improvement("spec", "tuned")
    assert gain["n"] == 30
    assert gain["low"] is not None and gain["low"] > 0.0  # the 95 % interval excludes 0
    assert h.summary("tuned")["goal_rate"] > h.summary("spec")["goal_rate"]


@pytest.mark.parametrize("pm", [45.0, 75.0])
def test_tuned_gains_never_break_the_margins(pm: float) -> None:
    r = tune("p", filter="dwa", seeds=range(2), popsize=3, generations=2, phase_margin_deg=pm)
    for m in r.margins.values():
        assert m.gain_margin_db >= 6.0 and m.phase_margin_deg >= pm
    # Independently: python-control's margins of the tuned loops at the simulator's dt.
    for ch in ("linear", "angular"):
        # python-control warns of its division at z = 1 (the pitfall margins_control notes).
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            _, pms, _, _, _, _ = control.stability_margins(
                loop_tf(r.params, ch, dt=DT), returnall=True, method="poly"
            )
        assert np.min(pms) >= pm - 1e-9


def test_margins_no_gain_set_can_meet_are_refused() -> None:
    with pytest.raises(ValueError, match="no gain set of 'p' tried") as info:
        tune("p", seeds=range(1), popsize=2, generations=1, phase_margin_deg=95.0)
    assert "phase margin >= 95 deg" in str(info.value)


def test_margin_shortfall_counts_what_is_missing() -> None:
    m = linear_margins(PParams(kp_lin=5.0, kp_ang=8.0))
    need = 180.0  # more phase margin than any loop has
    short = margin_shortfall(m, 6.0, need)
    assert short == pytest.approx(sum(need - x.phase_margin_deg for x in m.values()))
    assert margin_shortfall(m, 6.0, 1.0) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"objective": "speed"}, "objective must be one of"),
        ({"filter": "nope"}, "filter must be one of"),
        ({"popsize": 1}, "popsize must be an integer >= 2"),
        ({"generations": 0}, "generations must be an integer >= 1"),
        ({"seed": -1}, "seed must be an integer >= 0"),
    ],
)
def test_tune_refuses_bad_arguments(kwargs: dict, words: str) -> None:
    with pytest.raises(ValueError, match=r".") as info:
        tune("p", seeds=range(1), **kwargs)
    assert words in str(info.value)


def test_path_distance_against_brute_force() -> None:
    rng = np.random.default_rng(3)
    path = rng.uniform(-1, 1, (6, 2))
    points = rng.uniform(-2, 2, (50, 2))
    s = np.linspace(0.0, 1.0, 20001)
    dense = np.concatenate([a + s[:, None] * (b - a) for a, b in itertools.pairwise(path)])
    brute = np.min(np.linalg.norm(points[:, None] - dense[None], axis=2), axis=1)
    assert np.allclose(path_distance(points, path), brute, atol=1e-4)


def test_mean_interval_against_scipy() -> None:
    from scipy import stats

    v = np.array([1.0, 4.0, 2.5, 3.0, np.inf])
    r = mean_interval(v)
    lo, hi = stats.t.interval(0.95, 3, loc=np.mean(v[:4]), scale=stats.sem(v[:4]))
    assert (r["low"], r["high"], r["n"]) == (pytest.approx(lo), pytest.approx(hi), 4)


def test_cli_tune_writes_a_gain_file_that_reads_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "gains.toml"
    argv = ["tune", "--controller", "p", "--filter", "dwa", "--seeds", "2", "--popsize", "2"]
    assert main([*argv, "--generations", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    params = read_gains(out, "p")
    assert f"kp_lin = {params.kp_lin:.6g}" in printed
    assert tune("p", filter="dwa", seeds=range(2), popsize=2, generations=1).params == params


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--objective", "speed"], "invalid choice: 'speed'"),
        (["--phase-margin", "120"], "no gain set of 'p' tried"),
    ],
)
def test_cli_tune_user_errors_are_one_line(
    extra: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["tune", "--controller", "p", "--seeds", "1", "--popsize", "2", "--generations", "1"]
    try:
        code = main([*argv, *extra])
    except SystemExit as exc:  # argparse's own errors exit from the parser
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert words in err[-1] and err[-1].startswith("arbiter tune: error:")


# --------------------------------------------------------------------------------------------
# Gain files
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_a_gain_file_round_trips_every_registered_controller(controller: str) -> None:
    params = CONTROLLERS[controller][1]()
    assert parse_gains(gains_toml(params, "a comment\nover two lines"), controller) == params


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[pid]\nkq = 1.0\n", "[pid] unknown key 'kq' = 1.0; allowed: kp_lin, ki_lin"),
        ("[pid]\nkp_lin = 'a'\n", "kp_lin = 'a' has the wrong type (str); allowed: a number"),
        ("[pid]\nkp_lin = true\n", "kp_lin = True has the wrong type (bool)"),
        ("[pid]\nkp_lin = nan\n", "kp_lin = nan; allowed: a number in [0.1, 5]"),
        ("[pid]\nkp_lin = inf\n", "kp_lin = inf is out of range; allowed: a number in [0.1, 5]"),
        ("[pid]\nki_ang = -0.1\n", "ki_ang = -0.1 is out of range; allowed: a number in [0, 1]"),
        ("[p]\nkp_lin = 1.0\n", "no table [pid] for controller 'pid'; the file has [p]"),
        ("kp_lin = 1.0\n", "unknown top-level key 'kp_lin' = 1.0; allowed: a table named"),
        ("[robot]\nk_act = 1.0\n", "unknown top-level key 'robot'"),
        ("[pid\n", "not valid TOML"),
    ],
)
def test_a_bad_gain_file_names_file_key_value_and_allowed(text: str, words: str) -> None:
    with pytest.raises(ValueError, match=r".") as info:
        parse_gains(text, "pid", "my.toml")
    assert str(info.value).startswith("my.toml: ")
    assert words in str(info.value)


def test_gain_files_take_integers_for_numbers_and_check_the_other_kinds() -> None:
    assert parse_gains("[pid]\nkp_lin = 2\n", "pid").kp_lin == 2.0
    assert parse_gains('[pp]\nsteering = "curvature"\n', "pp").steering == "curvature"
    with pytest.raises(ValueError, match=r"steering = 'x' is out of range; allowed: one of"):
        parse_gains('[pp]\nsteering = "x"\n', "pp")
    with pytest.raises(ValueError, match=r"horizon = 2.5 has the wrong type \(float\)"):
        parse_gains("[mpc]\nhorizon = 2.5\n", "mpc")
    with pytest.raises(ValueError, match=r"\[sm\] StateMachineParams.hysteresis must be < tol"):
        parse_gains("[sm]\ntol = 0.2\nhysteresis = 0.25\n", "sm")


def test_read_gains_refuses_what_is_not_a_gain_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        read_gains(tmp_path / "none.toml", "p")
    with pytest.raises(ValueError, match="it is a folder"):
        read_gains(tmp_path, "p")
    big = tmp_path / "big.toml"
    big.write_text("[p]\n" + "#" * 70000 + "\n")
    with pytest.raises(ValueError, match="holds more than 65,536 bytes"):
        read_gains(big, "p")


def test_simulate_runs_the_gains_of_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from toolbox import PController, load_scenario, simulate

    path = tmp_path / "g.toml"
    path.write_text("[p]\nkp_lin = 0.33\nkp_ang = 0.6\n")
    argv = ["simulate", "--scenario", "open_field", "--controller", "p"]
    assert main([*argv, "--gains", str(path)]) == 0
    with_file = capsys.readouterr().out
    r = simulate(load_scenario("open_field"), PController(PParams(kp_lin=0.33, kp_ang=0.6)))
    assert f"at t = {r.end_time[0]:.2f} s" in with_file
    assert main(argv) == 0
    assert capsys.readouterr().out != with_file  # SPEC's gains run otherwise


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--scenario", "open_field", "--controller", "pid"],
        ["compare", "--controllers", "pid", "--filters", "none"],
        ["sweep", "--controllers", "pid,p", "--filters", "none"],
    ],
)
def test_a_bad_gain_file_is_one_line_and_exit_2(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "g.toml"
    path.write_text("[pid]\nkp_lin = 9.0\n")
    assert main([*argv, "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"gain file {str(path)!r}: [pid] kp_lin = 9.0 is out of range" in err


def test_compare_and_sweep_need_a_table_for_one_listed_controller(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "g.toml"
    path.write_text("[sm]\ntol = 0.4\n")
    assert main(["sweep", "--controllers", "pid,p", "--gains", str(path)]) == 2
    assert "has no table for any of the controllers pid, p" in capsys.readouterr().err


def test_run_costs_follow_their_stated_definitions() -> None:
    from toolbox import PController, load_scenario, simulate
    from toolbox.metrics import control_effort
    from toolbox.tune import run_costs

    worlds = [load_scenario("open_field"), load_scenario("single_obstacle")]
    r = simulate(worlds, PController())
    assert r.outcome.tolist() == ["goal", "collision"]
    t_max = np.array([w.t_max for w in worlds])
    time = run_costs(r, worlds, "time")
    assert time["cost"][0] == r.end_time[0]  # the time to the goal
    assert time["cost"][1] == 2 * t_max[1] + 10 * t_max[1]  # a failure, and a collision
    effort = run_costs(r, worlds, "effort")
    assert np.allclose(effort["cost"], control_effort(r) + np.array([0.0, 10.0 + 100.0]))
    track = run_costs(r, worlds, "tracking")
    # open_field: from the origin to (4, 3), the line along (0.8, 0.6): the distance from it
    # is |0.6 x - 0.8 y| where the foot lies between start and goal (it does all the way).
    end = int(r.end_tick[0])
    x, y = r.states[: end + 1, 0, 0], r.states[: end + 1, 0, 1]
    foot = 0.8 * x + 0.6 * y
    assert np.all((foot >= 0.0) & (foot <= 5.0))
    expected = np.sqrt(np.mean((0.6 * x - 0.8 * y) ** 2))
    assert track["cost"][0] == pytest.approx(expected, abs=1e-12)
    assert track["cost"][1] == pytest.approx(track["cross_track_rms_m"][1] + 1.0 + 10.0)
