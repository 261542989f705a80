"""
A sweep on a Dask ``LocalCluster``
==================================

:func:`~toolbox.sweep.sweep` takes plain run specifications (:class:`~toolbox.sweep.RunSpec`:
scenario, controller and gains, filter, world seed), groups them into batches and runs the
batches in this process, on a process pool (``workers=N``) or on a Dask cluster
(``dask=ADDRESS``). Every executor gives the same metrics bit for bit: the batches do not
depend on it, and each run's noise comes from its own child of one ``SeedSequence``.

Here a 3 x 2 gain grid of PID on three clutter worlds, on a two-process ``LocalCluster``
(the same call reaches a real cluster: ``dask="tcp://HEAD:8786"``), checked against the same
sweep run in this process.
"""

import tempfile

import dask
import matplotlib.pyplot as plt
import numpy as np
from distributed import LocalCluster

from toolbox.sweep import RunSpec, sweep

specs = [
    RunSpec("clutter", "pid", gains={"kp_lin": kp, "kp_ang": ka}, filter="qp", seed=world)
    for kp in (0.4, 0.8, 1.6)
    for ka in (1.5, 3.0)
    for world in range(3)
]

# %%
# The cluster's worker processes are started afresh and import this script again, so the work
# sits under the ``__main__`` guard (as in any script that starts processes). The scheduler
# and the workers keep their scratch space (``dask-scratch-space``) in a temporary folder
# that is removed with the cluster, not in the system's temporary directory.
if __name__ == "__main__":
    with (
        tempfile.TemporaryDirectory(prefix="arbiter-dask-") as scratch,
        dask.config.set({"temporary-directory": scratch}),
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            local_directory=scratch,
        ) as cluster,
    ):
        on_cluster = sweep(specs, dask=cluster.scheduler_address, batch_size=6)
    print(f"{len(specs)} runs on {on_cluster.executor}, {on_cluster.seconds:.1f} s")

    in_process = sweep(specs, batch_size=6)
    same = all(
        np.array_equal(on_cluster.metrics[k], in_process.metrics[k])
        for k in on_cluster.metrics
        if k != "tick_time_s"  # wall time, the one metric that is not deterministic
    )
    print("the same metrics bit for bit:", same)

# %%
# Metrics come back as one array per metric, one entry per spec in spec order: here the
# time to the goal of each gain pair, its median over the three worlds.
if __name__ == "__main__":
    t = np.asarray(on_cluster.metrics["time_to_goal_s"]).reshape(3, 2, 3)
    fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
    for j, ka in enumerate((1.5, 3.0)):
        ax.plot((0.4, 0.8, 1.6), np.median(t[:, j], axis=1), "o-", label=f"Kp_ang = {ka}")
    ax.set_xlabel("Kp_lin [1/s]")
    ax.set_ylabel("median time to goal [s]")
    ax.legend()
    plt.show()
