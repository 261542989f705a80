"""What every robot of a batch run is, and the rules that end its run."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.kernels import clearances, shape_clearances
from toolbox.params import SimParams
from toolbox.shapes import ShapeArrays, mover_circles, pack_shapes
from toolbox.simulate.result import _COLLISION, _DIVERGED, _GOAL, _RUNNING, _STALLED, _TIMEOUT
from toolbox.simulate.scans import _Scanner
from toolbox.trajectories import remaining_length
from toolbox.world import Scenario

#: Beyond this many times the clamp's speeds the velocity states have left the physics: a
#: first-order lag driven by a clamped command never exceeds the clamp.
SPEED_BOUND = 2.0


def _stack_obstacles(scenarios: list[Scenario]) -> NDArray[np.float64]:
    first = scenarios[0].obstacles
    if all(s.obstacles is first or np.array_equal(s.obstacles, first) for s in scenarios):
        return first
    m = max(s.obstacles.shape[0] for s in scenarios)
    out = np.zeros((len(scenarios), m, 3))  # radius 0 rows are padding
    for i, s in enumerate(scenarios):
        out[i, : s.obstacles.shape[0]] = s.obstacles
    return out


def _stack_shapes(
    scenarios: list[Scenario],
) -> tuple[ShapeArrays | None, NDArray[np.int64]]:
    """The polygons, walls and maps of the worlds, packed once per distinct scenario.

    None (and zeros) when no world holds any: a world of circles runs as it always has.
    """
    index = np.zeros(len(scenarios), dtype=np.int64)
    if not any(s.has_shapes for s in scenarios):
        return None, index
    first: dict[int, int] = {}
    worlds: list[tuple[Any, Any, Any]] = []
    for i, s in enumerate(scenarios):
        if id(s) not in first:
            first[id(s)] = len(worlds)
            worlds.append((s.polygons, s.walls, s.grid))
        index[i] = first[id(s)]
    return pack_shapes(worlds), index


class _Movers:
    """The movers of each robot's world (SPEC §9): their circles at a time, per robot.

    Circles of radius 0 pad the worlds with fewer movers.
    """

    def __init__(self, scenarios: list[Scenario]) -> None:
        self.per_robot = [s.movers for s in scenarios]
        self.width = max(len(m) for m in self.per_robot)
        self._cache: tuple[float, NDArray[np.float64]] | None = None

    def at(self, t: float) -> NDArray[np.float64]:
        """Every robot's movers at ``t`` [s], shape (n, M, 3); the last time's is kept."""
        if self._cache is not None and self._cache[0] == t:
            return self._cache[1]
        out = np.zeros((len(self.per_robot), self.width, 3))
        seen: dict[int, NDArray[np.float64]] = {}
        for i, movers in enumerate(self.per_robot):
            if id(movers) not in seen:
                seen[id(movers)] = mover_circles(movers, t)
            out[i, : len(movers)] = seen[id(movers)]
        self._cache = (t, out)
        return out

    def with_static(self, static: NDArray[np.float64], t: float, rows: Any) -> NDArray[np.float64]:
        """The static circles and the movers at ``t`` of the robots ``rows``, (r, m + M, 3)."""
        moving = self.at(t)[rows]
        fixed = static if static.ndim == 3 else static[None]
        fixed = np.broadcast_to(
            fixed if static.ndim == 2 else fixed[rows], (moving.shape[0], *fixed.shape[1:])
        )
        return np.concatenate([fixed, moving], axis=1)


def _stack_movers(scenarios: list[Scenario]) -> _Movers | None:
    """The batch's movers; None when no world holds any."""
    return _Movers(scenarios) if any(s.movers for s in scenarios) else None


@dataclass(frozen=True, eq=False)
class _Batch:
    """What every robot of a batch run is: per-robot arrays ``(n, ...)`` and the settings."""

    size: int
    ticks: int
    start: NDArray[np.float64]
    goals: NDArray[np.float64]
    p_model: NDArray[np.float64]
    limits: NDArray[np.float64]
    radius: NDArray[np.float64]
    tolerance: NDArray[np.float64]
    limit_ticks: NDArray[np.int_]
    obstacles: NDArray[np.float64]
    path: NDArray[np.float64] | None
    lookahead: NDArray[np.float64]
    window: int
    sim: SimParams
    scanner: _Scanner
    shapes: ShapeArrays | None = None
    shape_world: NDArray[np.int64] | None = None
    movers: _Movers | None = None

    @cached_property
    def has_obstacles(self) -> bool:
        """Whether any world holds anything to collide with."""
        return self.obstacles.shape[-2] > 0 or self.shapes is not None or self.movers is not None

    @cached_property
    def state_bounds(self) -> NDArray[np.float64]:
        """Bounds of ``|x|`` per robot, shape (n, 5).

        ``position_bound`` on the position, none on the heading (but it must be a number),
        ``SPEED_BOUND`` times the clamp's limits on the speeds.
        """
        bound = self.sim.position_bound
        out = np.empty((self.size, 5))
        out[:, :2], out[:, 2] = bound, np.inf
        out[:, 3:] = self.limits * SPEED_BOUND
        return out

    @cached_property
    def worlds(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The worlds ``(w, m, 3)`` and the index of each robot's, ``(n,)``."""
        if self.obstacles.ndim == 2:
            return self.obstacles[None], np.zeros(self.size, dtype=np.int64)
        return self.obstacles, np.arange(self.size, dtype=np.int64)

    def clearance(self, x: NDArray[np.float64], rows: Any, t: float = 0.0) -> NDArray[np.float64]:
        """SPEC §7's clearance of the robots ``rows`` at the states ``x`` [m], ``(len(x),)``.

        The gap between each robot's disc and the nearest circle of its world; negative is a
        collision. The worlds are arrays, not part of the tick's Functions: a compiled pass
        over the circles (:func:`toolbox.kernels.clearances`, whose reference
        :func:`toolbox.world.clearance` the tests hold it to).
        """
        obs, world = self.worlds
        if self.movers is None:
            gap = clearances(x, obs, world[rows], self.radius[rows])
        else:  # the movers where they are at t (SPEC §9), each robot's beside its circles
            obs = self.movers.with_static(self.obstacles, t, rows)
            gap = clearances(x, obs, np.arange(x.shape[0]), self.radius[rows])
        if self.shapes is None:
            return gap
        # SPEC §9: the disc against every geometry; the circles' distances bound the search.
        assert self.shape_world is not None
        bound = gap + self.radius[rows]
        dist = shape_clearances(x, self.shape_world[rows], self.shapes, bound)
        return np.asarray(dist - self.radius[rows])

    @cached_property
    def first_limit(self) -> int:
        """The earliest time limit of the batch [ticks]."""
        return int(self.limit_ticks.min())

    def initial(self) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
        """Outcome codes at ``k = 0`` and the distance to go from the start."""
        outcome = np.full(self.size, _RUNNING, dtype=np.int8)  # codes into OUTCOMES
        d_goal = np.hypot(*(self.goals - self.start[:, :2]).T)
        if self.path is None:
            # A point-to-point run may start inside the goal tolerance; a path run never
            # ends at k = 0.
            outcome[d_goal < self.tolerance] = _GOAL
            return outcome, d_goal
        zero = np.zeros(self.size, dtype=int)
        return outcome, self.to_go(self.start, zero, d_goal)

    def diverged(
        self,
        raw: NDArray[np.float64],
        filtered: NDArray[np.float64] | None,
        new_x: NDArray[np.float64],
        rows: Any,
    ) -> tuple[NDArray[np.bool_], NDArray[np.int8]] | None:
        """Rows whose tick went non-finite or out of bounds, and the first stage that did.

        ``controller``: its output is not finite; ``filter``: the filter's is not; ``step``:
        the new state is not, or lies beyond ``position_bound`` or ``SPEED_BOUND`` times the
        clamp's speeds. None when every row is sound (the common case, one pass each).
        """
        # The common case in a few whole-array calls (this runs every tick): a sum is finite
        # only if every term is (an overflow falls through to the detailed test), and NaN
        # fails every comparison (the heading's bound is inf: it only has to be a number).
        total = raw.sum() + (0.0 if filtered is None else filtered.sum())
        inside = np.abs(new_x) <= self.state_bounds[rows]
        if math.isfinite(total) and bool(inside.all()):
            return None
        sound_x = inside.all(axis=1)
        sound_c = np.isfinite(raw).all(axis=1)
        sound_f = np.isfinite(filtered).all(axis=1) if filtered is not None else sound_c
        if sound_x.all() and sound_c.all() and sound_f.all():
            return None
        stage = np.where(~sound_c, 1, np.where(~sound_f, 2, np.where(~sound_x, 3, 0)))
        return stage > 0, stage.astype(np.int8)

    def to_go(
        self, state: NDArray[np.float64], index: NDArray[np.int_], d_goal: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Distance still to go: to the goal, or along the path from the look-ahead point."""
        if self.path is None:
            return d_goal
        return remaining_length(self.path, index) + np.hypot(*(self.path[index] - state[:, :2]).T)

    def ends(
        self,
        k: int,
        d_goal: NDArray[np.float64],
        to_go: NDArray[np.float64],
        past: NDArray[np.float64] | None,
        collided: NDArray[np.bool_],
        tolerance: NDArray[np.float64],
        limit_ticks: NDArray[np.int_],
        index: NDArray[np.int_],
        diverged: NDArray[np.bool_] | None = None,
    ) -> tuple[NDArray[np.bool_], NDArray[np.int8] | None]:
        """Which robots end after tick ``k`` and how: divergence, collision, goal, stall, limit.

        Each that ends takes the first that holds, in that order of precedence. ``past`` is
        the distance to go one stall window ago (None before a window has passed); the
        per-robot arrays are those of the rows checked. The codes are None when none ends.
        """
        reached = d_goal < tolerance
        if self.path is not None:
            reached &= index == self.path.shape[0] - 1
        # A new array: the flags below are read again for the codes.
        ended = collided | reached if self.has_obstacles else reached.copy()
        if diverged is not None:
            ended |= diverged
        if k >= self.first_limit:
            ended |= k >= limit_ticks
        stalled = None
        if past is not None:
            progress = past - to_go
            stalled = (progress < self.sim.stall_progress) & (
                progress < self.sim.stall_fraction * past
            )
            ended |= stalled
        if not ended.any():
            return ended, None
        codes = np.full(int(ended.sum()), _TIMEOUT, dtype=np.int8)
        for flags, code in (
            (stalled, _STALLED),
            (reached, _GOAL),
            (collided, _COLLISION),
            (diverged, _DIVERGED),
        ):
            if flags is not None:
                codes[flags[ended]] = code  # later ones take precedence
        return ended, codes
