"""What a run of the closed loop gives back: :class:`RunResult`, the outcomes and stages."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.sensors import Scan
from toolbox.shapes import Mover, ShapeArrays

__all__ = ["OUTCOMES", "STAGES", "RunResult"]

#: Outcome of a run; ``running`` only inside the loop. ``diverged``: the state or a command
#: went non-finite, or the state left :attr:`SimParams.position_bound` or twice the clamp's
#: speeds (:attr:`RunResult.diverged_in` names the stage).
OUTCOMES = ("running", "goal", "collision", "stalled", "timeout", "diverged")
_RUNNING, _GOAL, _COLLISION, _STALLED, _TIMEOUT, _DIVERGED = range(len(OUTCOMES))
#: The stages of a tick that can diverge, as :attr:`RunResult.diverged_in` names them.
STAGES = ("", "controller", "filter", "step")


@dataclass(frozen=True, eq=False)
class RunResult:
    """Time-major logs and outcome of a batch of closed-loop runs.

    ``T`` is the number of ticks simulated (until every robot ended), ``n`` the batch size.
    After a robot's run ends its state is frozen and its commands read zero.

    Attributes
    ----------
    t : ndarray, shape (T + 1,)
        Time of each logged state [s].
    states : ndarray, shape (T + 1, n, 5)
        States ``[x, y, θ, v, ω]``.
    targets : ndarray, shape (T, n, 2)
        Target handed to the controller on each tick (goal or look-ahead point) [m].
    commands_raw, commands_filtered, commands : ndarray, shape (T, n, 2)
        Controller output (before any clamp), avoidance output, and the clamped command
        applied to the plant.
    controller_memory, filter_memory : dict of str to ndarray
        Each memory field logged after every tick, shape ``(T, n, ...)`` (for example the state
        machine's ``mode``).
    target_index : ndarray of int, shape (T, n)
        Look-ahead waypoint index of path runs (zeros for point-to-point runs).
    scan_ticks : ndarray of int, shape (S,)
        Ticks at which a new scan was taken.
    scans : ndarray, shape (S, n, n_rays), or None
        The ranges of those scans (None when ``SimParams.record_scans`` is off).
    final_scan : Scan
        The last scan of the run.
    outcome : ndarray of str, shape (n,)
        ``goal``, ``collision``, ``stalled``, ``timeout`` or ``diverged`` per robot.
    end_tick : ndarray of int, shape (n,)
        Ticks each robot ran; its run ends at ``end_tick * dt``.
    obstacles : ndarray, shape (m, 3) or (n, m, 3)
        The worlds (radius 0 is padding).
    goals : ndarray, shape (n, 2)
        Final goal of each robot [m].
    robot_radius : ndarray, shape (n,)
        Disc radius per robot [m].
    limits : ndarray, shape (n, 2)
        ``[v_max, omega_max]`` per robot, the clamp's limits [m/s, rad/s].
    clamp_before_filter : bool
        Whether the filter was handed the clamped controller output
        (``SimParams.clamp_before_filter``); see :attr:`filter_inputs`.
    tick_seconds : ndarray, shape (T,)
        Wall time of each batch tick [s] (not deterministic; not part of the result's identity).
    scenario_names : tuple of str
        One per robot.
    controller, filter : str
        Registry names.
    dt : float
        Tick [s].
    range_max : float
        The LiDAR's ``range_max`` [m]: a recorded range there had no return.
    backend : {"c", "vm"}
        How the tick's CasADi Functions ran: compiled C or CasADi's virtual machine.
    log_every : int
        ``SimParams.log_every`` of the run: 1 for full logs. Otherwise the logs hold only
        the ticks ``0, k, 2k, ...`` and the last (``t`` says which; ``commands[r]`` is the
        command of the tick that led to ``states[r + 1]``), or with 0 only the first and
        last states.
    metrics : dict of str to ndarray, or None
        With light logs, every metric of :data:`toolbox.metrics.METRICS` accumulated tick by
        tick as the run ran (:func:`toolbox.metrics.run_metrics` returns them); None with
        full logs.
    scan_poses : ndarray, shape (S, n, 3), or None
        The pose each of :attr:`scans` was taken from (with a delay fault, earlier than its
        scan tick: the scan reached the filter late); None when ``scans`` is.
    diverged_in : ndarray of str, shape (n,), or None
        For a ``diverged`` run the stage of its last tick that produced the bad value
        (:data:`STAGES`: ``controller``, ``filter`` or ``step``), else ``""``; its
        ``end_tick`` is that tick (1-based, as every end).
    shapes : toolbox.shapes.ShapeArrays, optional
        The worlds' polygons, walls and maps (SPEC §9); None in worlds of circles.
    shape_world : ndarray of int, shape (n,), optional
        Each robot's world in ``shapes``.
    movers : tuple of tuple of Mover, optional
        Each robot's movers (SPEC §9); None when no world holds any.
    """

    t: NDArray[np.float64]
    states: NDArray[np.float64]
    targets: NDArray[np.float64]
    commands_raw: NDArray[np.float64]
    commands_filtered: NDArray[np.float64]
    commands: NDArray[np.float64]
    controller_memory: dict[str, NDArray[Any]]
    filter_memory: dict[str, NDArray[Any]]
    target_index: NDArray[np.int_]
    scan_ticks: NDArray[np.int_]
    scans: NDArray[np.float64] | None
    final_scan: Scan
    outcome: NDArray[np.str_]
    end_tick: NDArray[np.int_]
    obstacles: NDArray[np.float64]
    goals: NDArray[np.float64]
    robot_radius: NDArray[np.float64]
    limits: NDArray[np.float64]
    clamp_before_filter: bool
    tick_seconds: NDArray[np.float64]
    scenario_names: tuple[str, ...]
    controller: str
    filter: str
    dt: float
    range_max: float = 10.0
    backend: str = "vm"
    log_every: int = 1
    metrics: dict[str, NDArray[Any]] | None = None
    diverged_in: NDArray[np.str_] | None = None
    scan_poses: NDArray[np.float64] | None = None
    shapes: ShapeArrays | None = None
    shape_world: NDArray[np.int64] | None = None
    movers: tuple[tuple[Mover, ...], ...] | None = None

    @property
    def n(self) -> int:
        """Batch size."""
        return int(self.states.shape[1])

    @property
    def filter_inputs(self) -> NDArray[np.float64]:
        """The commands the avoidance filter was handed, shape (T, n, 2).

        The controller's output clamped to :attr:`limits` (or as it was, when the run did not
        clamp before the filter); compare with :attr:`commands_filtered` to see what the
        filter changed.
        """
        if not self.clamp_before_filter:
            return self.commands_raw
        return np.clip(self.commands_raw, -self.limits[None], self.limits[None])

    @property
    def end_time(self) -> NDArray[np.float64]:
        """Time at which each robot's run ended [s], shape (n,)."""
        return np.asarray(self.end_tick * self.dt)

    def scan_at(self, tick: int, robot: int = 0) -> Scan:
        """The scan robot ``robot``'s filter was handed at ``tick`` (held since it was taken).

        Parameters
        ----------
        tick : int
            Tick, ``0 <= tick < T``.
        robot : int
            Robot index.

        Returns
        -------
        Scan
            A batch of one, with the pose it was taken from.

        Raises
        ------
        ValueError
            When the run did not record its scans (``SimParams.record_scans``) or the tick is
            out of range.
        """
        if self.scans is None:
            raise ValueError("scan_at needs a run with SimParams.record_scans on")
        if not 0 <= tick < self.commands.shape[0]:
            raise ValueError(f"tick must be in [0, {self.commands.shape[0]}), got {tick}")
        held = int(np.searchsorted(self.scan_ticks, tick, side="right") - 1)
        ranges = self.scans[held, robot][None]
        if self.scan_poses is not None:
            pose = self.scan_poses[held, robot][None]
        else:  # a result saved before scan poses were kept: taken when handed over
            pose = self.states[int(self.scan_ticks[held]), robot, :3][None]
        return Scan(ranges, ranges >= self.range_max, self.final_scan.angles, pose)

    def robot(self, i: int) -> RunResult:
        """The run of robot ``i`` alone: a batch of one, trimmed to its own end.

        Parameters
        ----------
        i : int
            Robot index.

        Returns
        -------
        RunResult
            A new result of one robot, its logs ending at its own ``end_tick``.
        """
        if not -self.n <= i < self.n:
            raise ValueError(f"robot index must be in [0, {self.n}), got {i}")
        i = i % self.n
        k = int(self.end_tick[i])
        if self.log_every != 1:  # rows are the logged ticks, not every tick
            logged = np.rint(self.t / self.dt).astype(int)
            k = max(int(np.searchsorted(logged, k, side="right")) - 1, 0)
        s = slice(i, i + 1)
        scan_sel = self.scan_ticks < max(k, 1)
        return replace(
            self,
            t=self.t[: k + 1],
            states=self.states[: k + 1, s],
            targets=self.targets[:k, s],
            commands_raw=self.commands_raw[:k, s],
            commands_filtered=self.commands_filtered[:k, s],
            commands=self.commands[:k, s],
            controller_memory={key: v[:k, s] for key, v in self.controller_memory.items()},
            filter_memory={key: v[:k, s] for key, v in self.filter_memory.items()},
            target_index=self.target_index[:k, s],
            scan_ticks=self.scan_ticks[scan_sel],
            scans=None if self.scans is None else self.scans[scan_sel][:, s],
            scan_poses=None if self.scan_poses is None else self.scan_poses[scan_sel][:, s],
            final_scan=Scan(
                self.final_scan.ranges[s],
                self.final_scan.no_return[s],
                self.final_scan.angles,
                self.final_scan.poses[s],
            ),
            outcome=self.outcome[s],
            end_tick=self.end_tick[s],
            obstacles=self.obstacles if self.obstacles.ndim == 2 else self.obstacles[s],
            goals=self.goals[s],
            robot_radius=self.robot_radius[s],
            limits=self.limits[s],
            tick_seconds=self.tick_seconds[: int(self.end_tick[i])],
            scenario_names=(self.scenario_names[i],),
            metrics=None
            if self.metrics is None
            else {key: v[s].copy() for key, v in self.metrics.items()},
            diverged_in=None if self.diverged_in is None else self.diverged_in[s],
            shapes=self.shapes,
            shape_world=None if self.shape_world is None else self.shape_world[s],
            movers=None if self.movers is None else (self.movers[i],),
        )


def _light_rows(ticks: int, every: int) -> int:
    """State rows of a log: every tick, every ``every``-th and the last, or first and last."""
    if every == 1:
        return ticks + 1
    return ticks // every + 2 if every else 2
