"""The figures of the bode, figure-eight and stability reports, as library functions: what they
draw."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from toolbox.controllers import make_controller
from toolbox.params import PIDParams, SimParams
from toolbox.plotting import (
    plot_bode_channels,
    plot_curvature_profile,
    plot_dt_convergence,
    plot_loci,
    plot_nyquist_channels,
    plot_slices,
    plot_stability_grid,
    plot_tracking_along,
    plot_tracking_grid,
    plot_validation_grid,
)
from toolbox.simulate import simulate
from toolbox.stability import dt_convergence, frequency_data, parameter_loci
from toolbox.trajectories import curvature, figure_eight, speed_profile
from toolbox.world import Scenario


@pytest.fixture(scope="module")
def runs():
    points, _ = figure_eight(2.0, 1.0, 200)
    path = np.concatenate([points, points[:1]])
    world = Scenario(
        name="eight",
        start=np.array([0.0, 0.0, math.atan2(1.0, 2.0)]),
        path=path,
        obstacles=np.array([[1.0, 0.5, 0.1]]),
        t_max=2.0,
        lookahead=0.4,
    )
    sim = SimParams(record_scans=False)
    out = {name: simulate(world, make_controller(name), sim=sim) for name in ("p", "pid")}
    return path, out


def test_the_tracking_grid_draws_each_run_over_the_path(runs):
    path, results = runs
    fig = plot_tracking_grid(results, path, "title", cols=3)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == len(results) == 2
    for ax, (name, r) in zip(visible, results.items(), strict=True):
        ref, robot = ax.get_lines()
        np.testing.assert_array_equal(ref.get_xydata(), path)
        end = int(r.end_tick[0])
        np.testing.assert_array_equal(robot.get_xydata(), r.states[: end + 1, 0, :2])
        assert ax.get_title().startswith(f"{name}: {r.outcome[0]} at ")
        assert len(ax.patches) == 1  # the obstacle
    assert visible[0].get_ylabel() == "y [m]"
    assert all(ax.get_xlabel() == "x [m]" for ax in fig.axes[-3:])
    assert fig.get_suptitle() == "title"


def test_the_along_figure_has_a_line_per_run_and_the_reference_speed(runs):
    _, results = runs
    fig = plot_tracking_along(results, laps=1)
    ax_v, ax_e = fig.axes
    assert [ln.get_label() for ln in ax_v.get_lines()] == ["p", "pid", "v_ref"]
    assert [ln.get_label() for ln in ax_e.get_lines()] == ["p", "pid"]
    assert (ax_v.get_ylabel(), ax_e.get_ylabel()) == ("speed v [m/s]", "cross-track error [m]")
    r = results["p"]
    end = int(r.end_tick[0])
    np.testing.assert_array_equal(ax_v.get_lines()[0].get_ydata(), r.states[1 : end + 1, 0, 3])
    s, v_ref = ax_v.get_lines()[-1].get_xydata().T
    assert s[-1] == 1.0
    np.testing.assert_allclose(v_ref, speed_profile(curvature(2 * np.pi * s)))
    assert ax_e.get_yscale() == "log"


def test_the_curvature_profile_marks_the_peaks_at_their_curvature():
    fig = plot_curvature_profile(2.0, 1.0, peak_t=[1.2, 4.0])
    ax, right = fig.axes
    lines = ax.get_lines()
    kappa, marks, peaks, crossover = lines[0], lines[1:3], lines[3], lines[4]
    assert len(lines) == 5 and [m.get_xdata()[0] for m in marks] == [1.2, 4.0]
    t, k = kappa.get_xydata().T
    np.testing.assert_allclose(k, curvature(t))
    np.testing.assert_allclose(peaks.get_ydata(), curvature(np.array([1.2, 4.0])))
    np.testing.assert_array_equal(crossover.get_ydata(), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(right.get_lines()[0].get_ydata(), speed_profile(k))
    assert ax.get_xlabel() == "curve parameter t [rad]"


def _loop_data():
    loop = control.tf([2.0], [1.0, 1.0, 0.0])
    return frequency_data(loop, "L", points=40), frequency_data(
        control.sample_system(loop, 0.02), "L", points=40
    )


def test_the_bode_channels_give_a_column_per_channel():
    cont, disc = _loop_data()
    fig = plot_bode_channels({"linear": [cont, disc], "angular": [cont]}, "x")
    assert len(fig.axes) == 4
    mag = fig.axes[0]
    assert mag.get_ylabel() == "magnitude [dB]"
    # L, S and T of each loop: 6 curves in the first column, 3 in the second.
    curves = [ln for ln in mag.get_lines() if len(ln.get_xdata()) == cont.omega.size]
    assert len(curves) == 6
    np.testing.assert_allclose(curves[0].get_ydata(), 20 * np.log10(np.abs(cont.loop)))
    assert fig.get_suptitle() == "x"


def test_the_nyquist_channels_draw_each_loop_and_its_mirror():
    cont, disc = _loop_data()
    fig = plot_nyquist_channels({"linear": [cont, disc], "angular": [cont]})
    left, right = fig.axes
    assert (left.get_title(), right.get_title()) == ("linear channel", "angular channel")
    # Each loop twice (positive and negative frequencies), the unit circle, the point -1.
    assert len(left.get_lines()) == 2 * 2 + 2 and len(right.get_lines()) == 2 + 2
    np.testing.assert_array_equal(left.get_lines()[1].get_ydata(), -cont.loop.imag)


def test_the_loci_fill_the_grid_and_hide_the_rest():
    loci = parameter_loci(n=5)[:4]
    fig = plot_loci(loci, cols=3)
    grid = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(grid) == 6
    assert [ax.get_visible() for ax in grid] == [True] * 4 + [False] * 2
    assert [ax.get_title() for ax in grid[:4]] == [f"{lc.name} vs {lc.parameter}" for lc in loci]


def test_the_dt_convergence_draws_the_study_with_units():
    study = dt_convergence(PIDParams(), "angular", [0.05, 0.02, 0.01])
    fig = plot_dt_convergence({"angular": study})
    pm, dm = fig.axes
    assert (pm.get_ylabel(), dm.get_ylabel()) == ("phase margin [deg]", "delay margin [s]")
    assert pm.get_xlabel() == "sample time dt [s]" and pm.get_xscale() == "log"
    line, level = pm.get_lines()
    np.testing.assert_array_equal(line.get_xdata(), [0.05, 0.02, 0.01])
    np.testing.assert_array_equal(
        line.get_ydata(), [study["discrete"][d]["phase_margin_deg"] for d in (0.05, 0.02, 0.01)]
    )
    assert level.get_ydata()[0] == study["continuous"]["phase_margin_deg"]


def test_the_stability_grid_draws_each_map_with_its_labels():
    from toolbox.stability import pid_map

    maps = [pid_map("linear", "kp_lin", y, n=6) for y in ("ki_lin", "kd_lin")]
    fig = plot_stability_grid(maps, cols=3, title="maps")
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert [ax.get_visible() for ax in panels] == [True, True, False]
    for ax, m in zip(panels, maps, strict=False):
        assert (ax.get_xlabel(), ax.get_ylabel()) == (m.x_label, m.y_label)
        mesh = ax.collections[0]
        np.testing.assert_array_equal(mesh.get_array().reshape(m.measure.shape), m.measure)
    assert fig.get_suptitle() == "maps"


def test_the_slices_draw_continuous_and_discrete_along_each_gain():
    from toolbox.stability import pid_slices

    slices = pid_slices("angular", n=7)
    fig = plot_slices(slices, cols=2)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == len(slices) and len(fig.axes) == 4
    for ax, s in zip(visible, slices, strict=True):
        cont, disc = ax.get_lines()[:2]
        np.testing.assert_array_equal(cont.get_xdata(), s.values)
        np.testing.assert_array_equal(cont.get_ydata(), s.continuous)
        np.testing.assert_array_equal(disc.get_ydata(), s.discrete)
        assert ax.get_xlabel() == s.label and ax.get_ylabel() == "slowest mode Re λ [1/s]"


def test_the_validation_grid_puts_each_panel_on_its_gains():
    from toolbox.stability import validate

    v = validate("sm", n_spread=4, n_boundary=4, t_max=20.0)
    fig = plot_validation_grid([(v, None, "tol", "tol"), (v, None, "tol", "tol")], cols=3)
    assert [ax.get_visible() for ax in fig.axes] == [True, True, False]
    ax = fig.axes[0]
    assert ax.get_ylabel() == "run index [-]" and ax.get_title().startswith("sm: nonlinear runs")
    x = np.concatenate([c.get_offsets()[:, 0] for c in ax.collections])
    np.testing.assert_array_equal(np.sort(x), np.sort(v.points["tol"]))


def test_the_tracking_errors_have_a_line_per_run_in_units(runs):
    from toolbox.geometry import tracking_errors
    from toolbox.plotting import plot_tracking_errors

    _, results = runs
    fig = plot_tracking_errors(results, "errors")
    ax_d, ax_a = fig.axes
    assert [ln.get_label() for ln in ax_d.get_lines()] == list(results)
    assert (ax_d.get_ylabel(), ax_a.get_ylabel()) == (
        "distance to goal d [m]",
        "heading error α [deg]",
    )
    assert ax_a.get_xlabel() == "time t [s]"
    one = results["pid"].robot(0)
    d, alpha = tracking_errors(one.states[:, 0], one.goals)
    np.testing.assert_array_equal(ax_d.get_lines()[1].get_ydata(), d)
    np.testing.assert_allclose(ax_a.get_lines()[1].get_ydata(), np.degrees(alpha))
