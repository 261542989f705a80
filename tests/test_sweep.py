"""Sweeps: plain specs, batches, and the same metrics from every executor."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from toolbox.harness import Progress
from toolbox.sweep import RunSpec, execute, sweep

#: Wall time per tick is the one metric that is measured, not computed.
MEASURED = ("tick_time_s",)


def specs() -> list[RunSpec]:
    """A small mixed sweep: two gain sets, two filters, seeded clutter worlds, LiDAR noise."""
    out = []
    for kp in (0.4, 0.8):
        for filt in ("none", "vfh"):
            for seed in (0, 1, 2):
                out.append(
                    RunSpec(
                        "clutter",
                        "pid",
                        gains={"kp_lin": kp},
                        filter=filt,
                        seed=seed,
                        lidar={"noise_std": 0.02},
                    )
                )
    out.append(RunSpec("single_obstacle", "pid", filter="qp"))
    return out


def assert_same_metrics(a, b):
    assert list(a.metrics) == list(b.metrics)
    for name in a.metrics:
        if name in MEASURED:
            continue
        x, y = a.metrics[name], b.metrics[name]
        if x.dtype.kind in "fc":
            np.testing.assert_array_equal(x, y, err_msg=name)  # bit for bit, inf included
        else:
            assert x.tolist() == y.tolist(), name


@pytest.fixture(scope="module")
def inline():
    return sweep(specs())


def test_the_metrics_come_back_in_spec_order(inline):
    assert inline.n == len(specs()) and inline.executor == "inline"
    assert inline.metrics["outcome"][-1] == "goal"  # qp brings pid past single_obstacle
    # Without noise a run depends on its spec alone: reversing the specs reverses the metrics.
    quiet = [RunSpec("open_field", "p", gains={"kp_lin": k}) for k in (0.2, 0.5, 0.9)]
    forward, backward = sweep(quiet), sweep(quiet[::-1])
    np.testing.assert_array_equal(
        forward.metrics["end_time_s"], backward.metrics["end_time_s"][::-1]
    )
    assert len(set(forward.metrics["end_time_s"].tolist())) == 3  # the gains reached the runs


def test_batch_size_does_not_change_any_run(inline):
    assert_same_metrics(inline, sweep(specs(), batch_size=2))


def test_a_process_pool_gives_the_same_metrics(inline):
    result = sweep(specs(), workers=2, batch_size=4)
    assert result.executor == "processes:2"
    assert_same_metrics(inline, result)


def test_a_local_dask_cluster_gives_the_same_metrics(inline):
    pytest.importorskip("distributed")
    result = sweep(specs(), dask="local", workers=2, batch_size=4)
    assert result.executor == "dask:local"
    assert_same_metrics(inline, result)


def test_the_noise_streams_differ_between_runs_and_follow_the_root_seed():
    one = [RunSpec("single_obstacle", "pid", filter="pf", lidar={"noise_std": 0.05})] * 2
    a, b = sweep(one, seed=0), sweep(one, seed=1)
    # Same world and gains; each run draws its own stream, so the two runs differ.
    assert a.metrics["path_length_m"][0] != a.metrics["path_length_m"][1]
    assert a.metrics["path_length_m"][0] != b.metrics["path_length_m"][0]


def test_progress_counts_every_run(inline):
    seen = []
    sweep(specs()[:4], progress=seen.append, batch_size=3)
    assert sum(seen) == 4 and len(seen) == 2
    bar = Progress(7, enabled=False)
    execute(abs, [-1, 2, -3], progress=bar, weights=[3, 2, 2])
    assert bar.done == 7


def test_rows_and_csv_name_each_run(inline):
    rows = inline.rows()
    assert rows[0]["run"] == "clutter#0 pid(kp_lin=0.4) none"
    # Each row holds its run's metrics as plain values, in spec order.
    for i, row in enumerate(rows):
        assert row["outcome"] == inline.metrics["outcome"][i]
        assert row["path_length_m"] == inline.metrics["path_length_m"][i]
    table = list(csv.reader(io.StringIO(inline.to_csv())))
    head = ["run", "scenario", "controller", "filter", "seed", *inline.gain_names(), "outcome"]
    assert table[0][: len(head)] == head and len(table) == inline.n + 1
    at = table[0].index("outcome")
    assert [line[at] for line in table[1:]] == inline.metrics["outcome"].tolist()
    assert table[1][0] == rows[0]["run"]
    assert table[1][1:5] == ["clutter", "pid", "none", str(inline.specs[0].seed)]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"controller": "lqr"}, r"RunSpec.controller must be one of p, pid"),
        ({"filter": "bug"}, r"RunSpec.filter must be one of none"),
        ({"gains": {"kp": 1.0}}, r"RunSpec.gains has no field 'kp'; allowed: .*kp_lin"),
        ({"filter": "vfh", "filter_params": {"bins": 3}}, r"filter_params has no field 'bins'"),
        ({"filter_params": {"x": 1}}, r"filter_params has no field 'x'; allowed: none"),
        ({"lidar": {"noise": 0.1}}, r"RunSpec.lidar has no field 'noise'"),
        ({"seed": -1}, r"RunSpec.seed must be an integer >= 0 or None, got -1"),
        ({"scenario": 3}, r"RunSpec.scenario must be a scenario name"),
        ({"gains": {"kp_lin": 0.01}}, r"PParams.kp_lin must be in \[0.1, 5.0\], got 0.01"),
    ],
)
def test_bad_specs_are_refused_with_the_field_named(kwargs, match):
    base = {"scenario": "open_field", "controller": "p" if "kp_lin" in str(kwargs) else "pid"}
    with pytest.raises(ValueError, match=match):
        RunSpec(**{**base, **kwargs})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"workers": 0}, "workers must be an integer >= 1, got 0"),
        ({"batch_size": 0}, "batch_size must be an integer >= 1, got 0"),
        ({"seed": -2}, "seed must be an integer >= 0, got -2"),
        ({"dask": ""}, "dask must be a scheduler address or 'local'"),
    ],
)
def test_bad_sweep_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        sweep([RunSpec("open_field", "pid")], **kwargs)


def test_an_empty_sweep_is_refused():
    with pytest.raises(ValueError, match="non-empty list of RunSpec"):
        sweep([])


@pytest.mark.parametrize(
    ("specs", "kwargs", "match"),
    [
        (["open_field"], {}, r"sweep: specs\[0\] must be a RunSpec, got str 'open_field'"),
        ("open_field", {}, r"sweep: specs must be a list of RunSpec, got str"),
        ([RunSpec("open_field", "pid")], {"sim": {"dt": 0.02}}, r"sim must be a SimParams"),
    ],
)
def test_wrong_types_are_a_type_error(specs, kwargs, match):
    with pytest.raises(TypeError, match=match):
        sweep(specs, **kwargs)


def _slow_or_fail(job):
    import time

    if job == "fail":
        raise ValueError("this job fails")
    time.sleep(job)
    return job


def test_a_failed_job_ends_the_pool_without_waiting_for_the_others():
    import time

    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="this job fails"):
        execute(_slow_or_fail, ["fail", 30.0, 30.0, 30.0], workers=2)
    # Before, the pool's shutdown waited for every queued job: two minutes here.
    assert time.perf_counter() - t0 < 20.0
