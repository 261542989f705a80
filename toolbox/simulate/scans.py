"""The LiDAR of a run as its filter sees it: the scan schedule, held scans, sensor faults."""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.faults import corrupt, unknown_scan
from toolbox.params import FaultParams, LidarParams
from toolbox.sensors import Scan, lidar_scan
from toolbox.shapes import ShapeArrays


class _Scanner:
    """The LiDAR of a run as its filter sees it: a scan every ``every`` ticks, held between.

    None is taken when no filter reads them (and none is recorded). Each scan is stamped
    with its time and passes the sensor faults of SPEC §8 on its way to the filter: the
    per-ray ones (:func:`toolbox.faults.corrupt`) as it is taken, then a freeze (no new scans
    after ``frozen_after``) and a delay (the filter is handed the scan of ``delay`` periods
    ago; before one has arrived, :func:`toolbox.faults.unknown_scan`). :attr:`scan` is the
    whole batch's held scan; with compaction (``rows``), :attr:`live` is the live robots'.
    """

    def __init__(
        self,
        obstacles: NDArray[np.float64],
        lidar: LidarParams,
        rngs: Any,
        every: int,
        needed: bool,
        record: bool,
        dt: float = 0.02,
        faults: FaultParams | None = None,
        fault_rngs: list[np.random.Generator] | None = None,
        shapes: ShapeArrays | None = None,
        shape_world: NDArray[np.int64] | None = None,
        movers: Any = None,
    ) -> None:
        self.obstacles, self.lidar, self.rngs, self.every = obstacles, lidar, rngs, every
        # SPEC §9's polygons, walls and maps, and each robot's world among them.
        self.shapes, self.shape_world = shapes, shape_world
        self.movers = movers  # SPEC §9's moving circles (toolbox.simulate.batch._Movers)
        self.needed, self.record, self.dt = needed, record, dt
        self.faults = faults or FaultParams()
        self.fault_rngs = fault_rngs
        self.ticks: list[int] = []
        self.kept: list[NDArray[np.float64]] = []
        self.kept_poses: list[NDArray[np.float64]] = []
        self.scan: Scan | None = None  # what the whole batch's filter holds
        self.latest: Scan | None = None  # the newest scan taken, before any delay
        self.queue: deque[Scan] = deque()  # taken, not yet delivered (with a delay)
        self.live: Scan | None = None

    def _take(self, k: int, state: NDArray[np.float64], rows: Any) -> Scan | None:
        """A new scan at tick ``k`` of the robots ``rows`` (all when None); None if frozen."""
        t = k * self.dt
        frozen = self.faults.frozen_after
        if frozen is not None and t >= frozen - 1e-12:
            return None
        if rows is None:
            obs, rngs, f_rngs, x = self.obstacles, self.rngs, self.fault_rngs, state
        else:
            obs = self.obstacles if self.obstacles.ndim == 2 else self.obstacles[rows]
            rngs = None if self.rngs is None else [self.rngs[i] for i in rows]
            f_rngs = None if self.fault_rngs is None else [self.fault_rngs[i] for i in rows]
            x = state[rows]
        new = self._scan(x, obs, rngs, t, rows)
        if self.faults.per_ray:
            assert f_rngs is not None
            new = corrupt(new, self.faults, f_rngs)
        return new

    def _scan(
        self,
        x: NDArray[np.float64],
        obs: NDArray[np.float64],
        rngs: Any,
        t: float | None,
        rows: Any,
    ) -> Scan:
        """The LiDAR of the robots ``rows`` (all when None) at the states ``x``."""
        if self.movers is not None:  # the movers where they are at t
            obs = self.movers.with_static(
                self.obstacles, 0.0 if t is None else t, slice(None) if rows is None else rows
            )
        if self.shapes is None:
            return lidar_scan(x, obs, self.lidar, rngs, time=t)
        assert self.shape_world is not None
        world = self.shape_world if rows is None else self.shape_world[rows]
        return lidar_scan(x, obs, self.lidar, rngs, time=t, shapes=self.shapes, world=world)

    def _deliver(self, new: Scan, rows: Any) -> None:
        """Merge a new scan into the batch's and hand the filter what has arrived by now."""
        if rows is None or self.latest is None:
            latest = new
        else:
            held = self.latest
            assert held.stamp is not None
            assert new.stamp is not None
            ranges, no_return = held.ranges.copy(), held.no_return.copy()
            poses, stamp = held.poses.copy(), held.stamp.copy()
            ranges[rows], no_return[rows], poses[rows], stamp[rows] = (
                new.ranges,
                new.no_return,
                new.poses,
                new.stamp,
            )
            latest = replace(held, ranges=ranges, no_return=no_return, poses=poses, stamp=stamp)
        self.latest = latest
        delay = self.faults.delay
        if not delay:
            self.scan = latest
            return
        self.queue.append(latest)
        if len(self.queue) > delay:
            self.scan = self.queue.popleft()
        elif self.scan is None:
            self.scan = unknown_scan(latest)

    def first(self, state: NDArray[np.float64]) -> None:
        """The scan before the first tick (a filter may be handed it at ``k = 0``)."""
        if self.needed:
            new = self._take(0, state, None)
            if new is None:  # frozen from the start: the filter never sees a scan
                new = self._scan(state, self.obstacles, self.rngs, 0.0, None)
                self.latest, self.scan = new, unknown_scan(new)
            elif self.faults.delay:
                # Nothing has reached the filter yet; the scan of tick 0 arrives `delay`
                # periods late.
                self.latest, self.scan = new, unknown_scan(new)
            else:
                self._deliver(new, None)

    def at(self, k: int, state: NDArray[np.float64], rows: Any = None) -> Scan | None:
        """The scan the filter is handed at tick ``k``: new on every ``every``-th tick.

        With ``rows`` (the robots still running), only their scans are taken and handed
        back; the held scan of a finished robot stays as it was at its end.
        """
        if rows is None:
            if self.needed and k % self.every == 0:
                new = self._take(k, state, None)
                if new is not None:
                    self._deliver(new, None)
                    self.ticks.append(k)
                    if self.record:
                        assert self.scan is not None
                        self.kept.append(self.scan.ranges)
                        self.kept_poses.append(self.scan.poses)
            return self.scan
        if not self.needed:
            return None
        assert self.scan is not None  # taken by first()
        if k % self.every == 0:
            new = self._take(k, state, rows)
            if new is not None:
                self._deliver(new, rows)
                self.ticks.append(k)
                if self.record:
                    self.kept.append(self.scan.ranges)
                    self.kept_poses.append(self.scan.poses)
                self.live = self.scan.rows(rows)
        assert self.live is not None
        return self.live

    def rows(self, rows: NDArray[np.int_]) -> None:
        """The robots of the next ticks changed: hand back their rows of the held scan."""
        if not self.needed:
            return
        assert self.scan is not None  # taken by first()
        self.live = self.scan.rows(rows)

    def recorded(self, n: int) -> NDArray[np.float64] | None:
        """The recorded ranges ``(S, n, n_rays)``, or None when not recording."""
        if not self.record:
            return None
        return np.array(self.kept).reshape(-1, n, self.lidar.n_rays)

    def recorded_poses(self, n: int) -> NDArray[np.float64] | None:
        """The poses the recorded scans were taken from ``(S, n, 3)``, or None."""
        if not self.record:
            return None
        return np.array(self.kept_poses).reshape(-1, n, 3)

    def final(self, state: NDArray[np.float64]) -> Scan:
        """The last scan of the run; one from the final state if none was needed."""
        if self.scan is None:
            self.scan = self._scan(state, self.obstacles, self.rngs, None, None)
        return self.scan
