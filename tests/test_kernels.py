"""The compiled kernels against their numpy references (toolbox.kernels, tests/references.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests import references
from toolbox import kernels
from toolbox.avoidance import make_filter
from toolbox.params import LidarParams, VFHParams
from toolbox.sensors import Scan, lidar_scan
from toolbox.world import clutter


@pytest.fixture
def both(monkeypatch):
    """Run a callable with the kernels, then with their numpy references; give back both."""

    def run(fn):
        compiled = fn()
        with monkeypatch.context() as m:
            references.install(m)
            reference = fn()
        return compiled, reference

    return run


def poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1, 11, n), rng.uniform(-5, 5, n), rng.uniform(-4, 4, n)])


@pytest.mark.parametrize("per_robot", [False, True])
def test_the_lidar_kernel_agrees_with_the_numpy_reference(both, per_robot):
    n = 300
    worlds = [clutter(s, n_obstacles=20) for s in range(n if per_robot else 1)]
    obs = np.stack([w.obstacles for w in worlds]) if per_robot else worlds[0].obstacles
    pose = poses(n, 1)
    pose[0, :2] = obs[0, 0, :2] if per_robot else obs[0, :2]  # a sensor inside a circle
    a, b = both(lambda: lidar_scan(pose, obs))
    np.testing.assert_array_equal(a.no_return, b.no_return)
    # numpy's vectorised sin and cos may differ from libm's in the last bit; a range is
    # along - sqrt(disc), so an ulp of the direction moves it by ~1e-15 m.
    np.testing.assert_allclose(a.ranges, b.ranges, rtol=0, atol=1e-12)
    assert np.all(a.ranges[0] == LidarParams().range_min)
    assert (~a.no_return).sum() > n  # the worlds are seen


def random_scans(n: int, seed: int) -> tuple[Scan, np.ndarray]:
    rng = np.random.default_rng(seed)
    angles = LidarParams().angles
    ranges = rng.uniform(0.1, 3.0, (n, angles.size))
    ranges[rng.random((n, angles.size)) < 0.5] = 10.0
    ranges[0] = 10.0  # nothing seen: every bin free
    ranges[1] = 0.5  # surrounded: no bin free
    ranges[2, :36] = 10.0  # one gap across a half
    no_return = ranges >= 10.0
    state = np.column_stack(
        [
            rng.uniform(-1, 1, n),
            rng.uniform(-1, 1, n),
            rng.uniform(-4, 4, n),
            rng.uniform(-1, 1, (n, 2)),
        ]
    )
    return Scan(ranges, no_return, angles, state[:, :3].copy()), state


@pytest.mark.parametrize("rule", ["widest", "nearest_to_target"])
def test_the_vfh_kernel_agrees_with_the_numpy_reference(both, rule):
    n = 500
    scan, state = random_scans(n, 2)
    rng = np.random.default_rng(3)
    command = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-2, 2, n)])
    target = rng.uniform(-5, 5, (n, 2))
    f = make_filter("vfh", dataclasses.replace(VFHParams(), gap_rule=rule))
    (ca, ma), (cb, mb) = both(lambda: f.step(command, scan, state, target, f.init(n)))
    np.testing.assert_array_equal(ca, cb)
    for name in ma._fields:
        np.testing.assert_array_equal(getattr(ma, name), getattr(mb, name), err_msg=name)
    # The cases the scans were built for, and every branch taken somewhere.
    assert mb.gap_width[0] == f.params.n_bins and mb.gap_start[1] == -1
    assert mb.active.any() and (~mb.active).any() and mb.stopped.any()


def test_the_compiled_metric_accumulator_agrees_with_its_numpy_reference(both):
    # No filter, so no scan: the runs are the same and only the accumulator's kernel differs.
    from toolbox.compare import clutter_worlds
    from toolbox.controllers import make_controller
    from toolbox.params import PIDParams, SimParams
    from toolbox.simulate import simulate

    gains = [PIDParams(kp_lin=k) for k in np.linspace(0.3, 2.0, 6)]
    worlds = clutter_worlds(range(6))

    def run():
        sim = SimParams(record_scans=False, log_every=0)
        return simulate(worlds, make_controller("pid", gains), sim=sim).metrics

    a, b = both(run)
    for name, values in a.items():
        if name != "tick_time_s":
            np.testing.assert_array_equal(values, b[name], err_msg=name)


def test_the_references_replace_every_kernel_the_library_calls(monkeypatch):
    # Every kernel a library module imports has a reference that install() puts in its place,
    # so a run "with the references" runs no compiled kernel at all.
    import ast
    import importlib
    import pathlib

    root = pathlib.Path(kernels.__file__).parent.parent
    used = set()
    for path in (root / "toolbox").rglob("*.py"):
        module = ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "toolbox.kernels":
                used |= {(module, alias.name) for alias in node.names}
    assert {name for _, name in used} >= {"qp_pairs", "vfh_step", "nearest_hits", "clearances"}
    with monkeypatch.context() as m:
        references.install(m)
        for module, name in used:
            got = getattr(importlib.import_module(module), name)
            assert got is getattr(references, name), (module, name)


def test_importing_the_kernels_writes_nothing_to_the_environment():
    import subprocess
    import sys

    code = (
        "import os; before = dict(os.environ); import toolbox.kernels, toolbox.simulate; "
        "assert dict(os.environ) == before, set(os.environ) ^ set(before)"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_CACHE_DIR"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_the_qp_kernels_agree_with_the_numpy_reference(both):
    # Whole closed-loop runs of the qp filter, which takes every branch of its kernels here:
    # rows that bind and rows that cannot, nominal commands that break a row, robots held
    # by the QP (the symmetry rule chooses a side, keeps it, backs off) and inside their
    # margin (h < 0, the flanks). The logs must be bit for bit the same.
    from toolbox.avoidance import SafetyFilter
    from toolbox.compare import clutter_worlds
    from toolbox.controllers import make_controller
    from toolbox.params import SimParams
    from toolbox.simulate import simulate

    worlds = clutter_worlds(range(12))

    def run():
        return simulate(
            worlds, make_controller("pid"), SafetyFilter(), sim=SimParams(record_scans=False)
        )

    a, b = both(run)
    np.testing.assert_array_equal(a.commands_filtered, b.commands_filtered)
    names = ("status", "min_h", "n_rows", "n_active", "intervention", "held", "held_ticks")
    for name in (*names, "side", "side_ticks", "back_ticks"):
        np.testing.assert_array_equal(a.filter_memory[name], b.filter_memory[name], err_msg=name)
    mem = b.filter_memory
    assert (mem["back_ticks"] > 0).any() and (mem["side"] != 0).any()
    assert (mem["min_h"] < 0).any() and (mem["status"] == 1).any()


def test_the_qp_kernels_agree_on_a_batch_with_non_finite_robots(both):
    # Robots with a non-finite state, command or scan pose have no pairs and stop; the
    # others are filtered as usual, by either kernel set alike.
    from toolbox.avoidance import SafetyFilter

    n = 6
    rng = np.random.default_rng(3)
    state = np.column_stack([rng.uniform(-0.2, 0.2, (n, 2)), rng.uniform(-1, 1, n)])
    state = np.column_stack([state, np.full(n, 0.6), np.zeros(n)])
    scan = lidar_scan(state[:, :3], np.array([[1.0, 0.0, 0.3], [0.0, 1.0, 0.3], [-1, -1, 0.4]]))
    state[1, 3], state[4, 0] = np.inf, np.nan
    cmd = np.tile([0.8, 0.3], (n, 1))
    cmd[2, 1] = np.nan
    poses = scan.poses.copy()
    poses[3, 2] = np.nan
    scan = dataclasses.replace(scan, poses=poses)

    def run():
        f = SafetyFilter()
        return f.step(cmd, scan, state, np.zeros((n, 2)), f.init(n))

    (out_a, mem_a), (out_b, mem_b) = both(run)
    np.testing.assert_array_equal(out_a, out_b)
    for name in ("status", "min_h", "n_rows", "intervention", "held"):
        np.testing.assert_array_equal(getattr(mem_a, name), getattr(mem_b, name), err_msg=name)
    np.testing.assert_array_equal(out_a[1:5], 0.0)
    # The invalid robots have no pairs (min h = inf); the valid ones see the circles.
    assert np.all(np.isinf(mem_a.min_h[1:5])) and np.all(np.isfinite(mem_a.min_h[[0, 5]]))


@pytest.mark.parametrize("case", ["healthy", "lying", "no_geometry", "noise"])
def test_the_emergency_stop_kernel_agrees_with_the_numpy_reference(both, case):
    from toolbox.avoidance import emergency_stop
    from toolbox.params import ZoneParams

    n = 400
    scan, _ = random_scans(n, 5)
    rng = np.random.default_rng(6)
    ranges = scan.ranges.copy()
    ranges[:, ::9] = rng.uniform(0.05, 0.35, ranges[:, ::9].shape)  # returns in the cones
    scan = dataclasses.replace(scan, ranges=ranges)
    if case == "lying":
        ranges[rng.random(ranges.shape) < 0.05] = np.nan
        scan = dataclasses.replace(scan, ranges=ranges)
    elif case == "no_geometry":
        scan = dataclasses.replace(scan, range_min=np.nan)
    elif case == "noise":
        scan = dataclasses.replace(scan, noise_std=2.0)
    command = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-2, 2, n)])
    command[::7] = 0.0
    command[3::11, 0], command[5::13, 1] = np.nan, np.inf
    (ca, sa), (cb, sb) = both(lambda: emergency_stop(command, scan, ZoneParams()))
    np.testing.assert_array_equal(ca, cb)
    np.testing.assert_array_equal(sa, sb)
    assert np.all(np.isfinite(ca)) and sb.any() and (~sb).any()
