"""Worlds of obstacles, the robot-disc collision test, and scenarios.

A :class:`Scenario` is a start pose, a goal or a path, obstacles (circles, and the polygons,
walls and map_server maps of SPEC §9, :mod:`toolbox.shapes`), a time limit and a seed. The
shipped scenarios live as TOML files in ``toolbox/scenarios/`` and load by name with
:func:`load_scenario`; ``clutter`` there is a seeded generator of cluttered worlds
(:func:`clutter`).
"""

from __future__ import annotations

import math
import numbers
import re
import stat
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.kernels import shape_clearances
from toolbox.params import RobotParams
from toolbox.sensors import check_obstacles
from toolbox.shapes import (
    Mover,
    OccupancyGrid,
    ShapeArrays,
    check_polygon,
    check_walls,
    load_map,
    mover_circles,
    pack_shapes,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "MAX_CLUTTER_OBSTACLES",
    "MAX_OBSTACLES",
    "MAX_SCENARIO_BYTES",
    "Scenario",
    "clearance",
    "closed_gap_share",
    "clutter",
    "collides",
    "load_scenario",
    "load_scenarios",
    "scenario_names",
    "surface_bounds",
    "validate_scenario",
]


def clearance(
    positions: ArrayLike, obstacles: ArrayLike, robot_radius: ArrayLike
) -> NDArray[np.float64]:
    """Gap between each robot disc and the nearest obstacle surface [m].

    Parameters
    ----------
    positions : array_like, shape (n, 2) or (n, 5)
        Robot centres ``[x, y, ...]`` [m].
    obstacles : array_like, shape (m, 3) or (n, m, 3)
        Circles ``[x, y, radius]`` [m]; radius 0 is padding.
    robot_radius : float or array_like, shape (n,)
        Radius of the robot disc [m], shared or per robot.

    Returns
    -------
    ndarray, shape (n,)
        ``min_j |p - c_j| - R_j - robot_radius``; negative means overlap, ``inf`` with no
        obstacles.

    Examples
    --------
    >>> clearance([[0.0, 0.0]], [[1.0, 0.0, 0.5]], 0.2)
    array([0.3])
    """
    pos = np.asarray(positions, dtype=float)[:, :2]
    obs = check_obstacles(obstacles)
    if obs.shape[-2] == 0:
        return np.full(pos.shape[0], np.inf)
    if obs.ndim == 2:
        obs = obs[None]
    gap = np.hypot(obs[..., 0] - pos[:, 0, None], obs[..., 1] - pos[:, 1, None]) - obs[..., 2]
    gap = np.where(obs[..., 2] > 0, gap, np.inf)
    return np.asarray(gap.min(axis=1) - robot_radius)


def collides(positions: ArrayLike, obstacles: ArrayLike, robot_radius: float) -> NDArray[np.bool_]:
    """Whether each robot disc overlaps an obstacle circle (SPEC §7).

    Touching (zero clearance) is not a collision; any overlap is.

    Parameters
    ----------
    positions : array_like, shape (n, 2) or (n, 5)
        Robot centres [m].
    obstacles : array_like, shape (m, 3) or (n, m, 3)
        Circles ``[x, y, radius]`` [m].
    robot_radius : float
        Radius of the robot disc [m].

    Returns
    -------
    ndarray of bool, shape (n,)
        True where the disc overlaps some circle.

    Examples
    --------
    >>> collides([[0.0, 0.0], [0.6, 0.0]], [[1.0, 0.0, 0.5]], 0.2)
    array([False,  True])
    """
    return clearance(positions, obstacles, robot_radius) < 0


def surface_bounds(obstacles: ArrayLike) -> tuple[float, float, float, float]:
    """The smallest axis-aligned box holding every obstacle circle [m].

    Parameters
    ----------
    obstacles : array_like, shape (m, 3)
        Circles ``[x, y, radius]`` [m], at least one; rows of radius 0 (padding) are ignored.

    Returns
    -------
    x_min, x_max, y_min, y_max : float

    Examples
    --------
    >>> surface_bounds([[2.0, 0.0, 0.5], [4.0, 1.0, 1.0]])
    (1.5, 5.0, -0.5, 2.0)
    """
    obs = check_obstacles(obstacles)
    if obs.ndim != 2:
        raise ValueError(f"obstacles must have shape (m, 3), got {obs.shape}")
    obs = obs[obs[:, 2] > 0]
    if obs.shape[0] == 0:
        raise ValueError("obstacles must hold at least one circle of radius > 0")
    x, y, r = obs[:, 0], obs[:, 1], obs[:, 2]
    return (
        float(np.min(x - r)),
        float(np.max(x + r)),
        float(np.min(y - r)),
        float(np.max(y + r)),
    )


def closed_gap_share(worlds: Sequence[Scenario], width: float) -> float:
    """Share of the circles whose nearest neighbour's surface is closer than ``width`` [-].

    Over all circles of all worlds: a circle counts when the surface-to-surface gap to the
    nearest other circle of its world is below ``width`` (a robot that needs ``width`` of
    free space cannot pass between them). A circle alone in its world never counts.

    Parameters
    ----------
    worlds : sequence of Scenario
        The worlds.
    width : float
        Gap that counts as closed [m], >= 0.

    Returns
    -------
    float
        0 when the worlds hold no circle.

    Examples
    --------
    >>> w = Scenario(name="w", start=[0.0, 0.0, 0.0], goal=[9.0, 0.0],
    ...              obstacles=[[3.0, 0.0, 0.5], [4.2, 0.0, 0.5], [8.0, 3.0, 0.5]])
    >>> closed_gap_share([w], 0.6)  # the first two are 0.2 m apart
    0.6666666666666666
    """
    if not (math.isfinite(width) and width >= 0):
        raise ValueError(f"width must be finite and >= 0 [m], got {width!r}")
    closed = total = 0
    for w in worlds:
        obs = w.obstacles
        if obs.shape[0] < 2:
            total += obs.shape[0]
            continue
        d = np.hypot(*(obs[:, None, :2] - obs[None, :, :2]).transpose(2, 0, 1))
        gap = d - obs[:, None, 2] - obs[None, :, 2]
        np.fill_diagonal(gap, np.inf)
        closed += int(np.sum(gap.min(axis=1) < width))
        total += obs.shape[0]
    return closed / max(total, 1)


def _array(value: Any, shape_text: str, who: str, ndim: int, width: int) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{who} must be {shape_text}, got {value!r}") from None
    if arr.size == 0 and ndim == 2:
        arr = arr.reshape(0, width)
    if arr.ndim != ndim or arr.shape[-1] != width:
        raise ValueError(f"{who} must be {shape_text}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} must be finite, got {value!r}")
    arr.setflags(write=False)
    return arr


#: Most obstacles of a :class:`Scenario`: a million circles, 24 MB. The simulator holds the
#: world as arrays, not in its tick's Functions, so a world compiles nothing; each circle
#: costs a few nanoseconds per robot and tick (the collision check and the LiDAR; the run's
#: estimate, :func:`toolbox.budget.estimate_batch`, counts it). The shipped worlds hold at
#: most 36.
MAX_OBSTACLES = 1_000_000
#: Largest scenario file read [bytes]: 1 MiB, some 30,000 obstacles written one per line
#: with comments (a larger world is built in code, as an array of circles). A larger file is
#: refused before it is read.
MAX_SCENARIO_BYTES = 2**20


def _count(value: Any) -> int:
    """Rows of an obstacle list without converting it (0 for what has no length)."""
    if isinstance(value, np.ndarray):
        return int(value.shape[0]) if value.ndim else 0
    try:
        return len(value)
    except TypeError:
        return 0


#: The fields of SPEC §9's geometry beside the circles.
_SHAPE_FIELDS = ("polygons", "walls", "grid", "movers")

#: What a scenario's name may be: it is used in file names, so no separator, no leading dot.
_NAME = re.compile(r"[A-Za-z0-9_+#][A-Za-z0-9_.+#-]{0,63}")


@dataclass(frozen=True, eq=False)
class Scenario:
    """A world and a task for the robot.

    Parameters
    ----------
    name : str
        Identifier used in reports.
    start : array_like, shape (3,)
        Start pose ``[x, y, θ]`` [m, m, rad]; the robot starts at rest.
    obstacles : array_like, shape (m, 3)
        Circles ``[x, y, radius]`` [m], radius > 0; at most :data:`MAX_OBSTACLES` (1,000,000).
    goal : array_like, shape (2,), optional
        Goal point [m] of a point-to-point run.
    path : array_like, shape (k, 2), optional
        Waypoints [m] of a path-following run; exactly one of ``goal`` and ``path`` is given.
    t_max : float
        Time limit [s].
    seed : int
        Seed of the run's random numbers (LiDAR noise).
    lookahead : float
        Look-ahead distance [m] along a path for controllers without one of their own
        (pure pursuit uses its ``L_d``).
    description : str
        One line for humans.
    polygons : sequence of array_like, shape (k, 2)
        Solid polygons, each a ring of ``k >= 3`` points [m], convex or not, not
        self-intersecting (:func:`toolbox.shapes.check_polygon`), SPEC §9.
    walls : array_like, shape (m, 5)
        Walls ``[ax, ay, bx, by, thickness]`` [m]: the points within ``thickness / 2`` of
        the segment (:func:`toolbox.shapes.check_walls`).
    grid : OccupancyGrid or mapping, optional
        A map_server map (:func:`toolbox.shapes.load_map`), or its
        :meth:`~toolbox.shapes.OccupancyGrid.to_dict`; occupied and unknown cells are solid.
    movers : sequence of Mover or mapping
        Circles moving along paths (:class:`toolbox.shapes.Mover`, or its ``to_dict``),
        each at its path's first point at t = 0; the LiDAR sees them and the robot collides
        with them where they are at each tick.
    """

    name: str
    start: NDArray[np.float64]
    obstacles: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    goal: NDArray[np.float64] | None = None
    path: NDArray[np.float64] | None = None
    t_max: float = 30.0
    seed: int = 0
    lookahead: float = 0.5
    description: str = ""
    polygons: tuple[NDArray[np.float64], ...] = ()
    walls: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 5)))
    grid: OccupancyGrid | None = None
    movers: tuple[Mover, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            # The name becomes part of file names (--out, replays): nothing that can leave
            # the folder it is written to.
            raise ValueError(
                "scenario name must be a string of letters, digits and _ - . + # (at most "
                f"64, not starting with . or -), got {type(self.name).__name__} {self.name!r}"
            )
        who = f"scenario {self.name!r}"
        set_ = object.__setattr__
        set_(self, "start", _array(self.start, "[x, y, theta]", f"{who}: start", 1, 3))
        n_obs = _count(self.obstacles)
        if n_obs > MAX_OBSTACLES:  # before the array is made, and long before a tick
            raise ValueError(
                f"{who}: obstacles must hold at most {MAX_OBSTACLES} circles, got {n_obs}"
            )
        obstacles = _array(self.obstacles, "a list of [x, y, radius]", f"{who}: obstacles", 2, 3)
        if np.any(obstacles[:, 2] <= 0):
            raise ValueError(f"{who}: obstacle radii must be > 0, got {obstacles[:, 2].min()!r}")
        set_(self, "obstacles", obstacles)
        if (self.goal is None) == (self.path is None):
            raise ValueError(f"{who}: give exactly one of goal and path")
        if self.goal is not None:
            set_(self, "goal", _array(self.goal, "[x, y]", f"{who}: goal", 1, 2))
        if self.path is not None:
            path = _array(self.path, "a list of [x, y] waypoints", f"{who}: path", 2, 2)
            if path.shape[0] < 2:
                raise ValueError(f"{who}: path needs at least 2 waypoints, got {path.shape[0]}")
            set_(self, "path", path)
        if (
            isinstance(self.t_max, bool)
            or not isinstance(self.t_max, (int, float))
            or not (math.isfinite(self.t_max) and self.t_max > 0)
        ):
            raise ValueError(f"{who}: t_max must be finite and > 0 [s], got {self.t_max!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"{who}: seed must be an integer >= 0, got {self.seed!r}")
        if not (isinstance(self.lookahead, (int, float)) and 0 < self.lookahead < math.inf):
            raise ValueError(f"{who}: lookahead must be finite and > 0 [m], got {self.lookahead!r}")
        if isinstance(self.polygons, (str, bytes, np.ndarray)) or not isinstance(
            self.polygons, Sequence
        ):
            raise ValueError(
                f"{who}: polygons must be a sequence of point lists, got {_typed(self.polygons)}"
            )
        set_(
            self,
            "polygons",
            tuple(
                check_polygon(p, f"{who}: polygons[{i}].points")
                for i, p in enumerate(self.polygons)
            ),
        )
        set_(self, "walls", check_walls(self.walls, f"{who}: walls"))
        if isinstance(self.grid, Mapping):
            try:
                set_(self, "grid", OccupancyGrid(**self.grid))
            except TypeError as exc:
                raise ValueError(f"{who}: grid: {exc}") from None
        elif self.grid is not None and not isinstance(self.grid, OccupancyGrid):
            raise ValueError(
                f"{who}: grid must be an OccupancyGrid or None, got {_typed(self.grid)}"
            )
        if isinstance(self.movers, (str, bytes, Mapping)) or not isinstance(self.movers, Sequence):
            raise ValueError(
                f"{who}: movers must be a sequence of Mover, got {_typed(self.movers)}"
            )
        movers = []
        for i, m in enumerate(self.movers):
            try:
                movers.append(m if isinstance(m, Mover) else Mover(**m))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{who}: movers[{i}]: {exc}") from None
        set_(self, "movers", tuple(movers))

    @property
    def has_shapes(self) -> bool:
        """Whether the world holds polygons, walls or a map beside its circles."""
        return bool(self.polygons) or self.walls.shape[0] > 0 or self.grid is not None

    @cached_property
    def shapes(self) -> ShapeArrays | None:
        """The polygons, walls and map as arrays for the kernels (one world), or None."""
        if not self.has_shapes:
            return None
        return pack_shapes([(self.polygons, self.walls, self.grid)])

    def clearance(self, positions: ArrayLike, robot_radius: ArrayLike) -> NDArray[np.float64]:
        """Gap between each robot disc and the nearest surface of every geometry [m].

        :func:`clearance` of the circles, lowered by the polygons, walls and map
        (:func:`toolbox.kernels.shape_clearances`: inside a polygon or a solid cell the
        distance is negative).

        Parameters
        ----------
        positions : array_like, shape (n, 2) or (n, 5)
            Robot centres [m].
        robot_radius : float or array_like, shape (n,)
            Radius of the robot disc [m].

        Returns
        -------
        ndarray, shape (n,)
            Negative means overlap, ``inf`` in an empty world.

        Examples
        --------
        >>> s = Scenario(name="w", start=[0.0, 0.0, 0.0], goal=[1.0, 0.0],
        ...              walls=[[2.0, -1.0, 2.0, 1.0, 0.2]])
        >>> s.clearance([[0.0, 0.0], [1.8, 0.0]], 0.2)
        array([ 1.7, -0.1])
        """
        pos = np.asarray(positions, dtype=float)
        pos = pos.reshape(-1, pos.shape[-1])[:, :2]
        radius = np.asarray(robot_radius, dtype=float)
        circles = clearance(pos, self.obstacles, 0.0)
        if self.shapes is None:
            return np.asarray(circles - radius)
        world = np.zeros(pos.shape[0], dtype=np.int64)
        return np.asarray(shape_clearances(pos, world, self.shapes, circles) - radius)

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON-ready values; ``Scenario(**s.to_dict())`` rebuilds ``s``.

        Floats survive a JSON round trip exactly (their shortest repr), so the rebuilt
        scenario is bit for bit the same.

        Returns
        -------
        dict
            Field name to value, arrays as nested lists.

        Examples
        --------
        >>> s = load_scenario("single_obstacle")
        >>> s.to_dict()["obstacles"], Scenario(**s.to_dict()).t_max == s.t_max
        ([[3.0, 0.0, 0.5]], True)
        """
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _SHAPE_FIELDS:
                # Written only when present, so a world of circles reads as it always has.
                if f.name == "grid" and value is not None:
                    out[f.name] = value.to_dict()
                elif f.name == "polygons" and value:
                    out[f.name] = [p.tolist() for p in value]
                elif f.name == "walls" and value.shape[0]:
                    out[f.name] = value.tolist()
                elif f.name == "movers" and value:
                    out[f.name] = [m.to_dict() for m in value]
                continue
            out[f.name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    @property
    def final_point(self) -> NDArray[np.float64]:
        """The goal, or the last waypoint of the path [m], shape (2,)."""
        if self.goal is not None:
            return self.goal
        assert self.path is not None
        return self.path[-1]


def validate_scenario(scenario: Scenario, robot: RobotParams | None = None) -> Scenario:
    """Refuse a start where the robot overlaps an obstacle, or a goal it cannot reach.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    robot : RobotParams, optional
        Supplies the robot radius; SPEC defaults when omitted.

    Returns
    -------
    Scenario
        The same scenario.

    Raises
    ------
    ValueError
        When the robot disc at the start, or at the goal (the last waypoint of a path),
        overlaps an obstacle (a circle, polygon, wall or solid map cell), or at the start a
        mover where it is at t = 0.
    """
    robot = robot or RobotParams()
    obs = scenario.obstacles
    checks = (("start", scenario.start[:2]), ("goal", scenario.final_point))
    for what, point in checks:
        gap = clearance(point[None], obs, robot.robot_radius)[0]
        if (
            gap >= 0
            and scenario.has_shapes
            and scenario.clearance(point[None], robot.robot_radius)[0] < 0
        ):
            raise ValueError(
                f"scenario {scenario.name!r}: the robot disc (radius {robot.robot_radius:g} m) at "
                f"the {what} ({point[0]:g}, {point[1]:g}) overlaps a polygon, wall or map cell"
            )
        if gap < 0:
            j = int(np.argmin(np.hypot(*(obs[:, :2] - point).T) - obs[:, 2]))
            x, y, r = obs[j]
            raise ValueError(
                f"scenario {scenario.name!r}: the robot disc (radius {robot.robot_radius:g} m) at "
                f"the {what} ({point[0]:g}, {point[1]:g}) overlaps obstacle {j} at "
                f"({x:g}, {y:g}) with radius {r:g} m"
            )
    if scenario.movers:
        circles = mover_circles(scenario.movers, 0.0)
        gap = clearance(scenario.start[None, :2], circles, robot.robot_radius)[0]
        if gap < 0:
            raise ValueError(
                f"scenario {scenario.name!r}: the robot disc (radius {robot.robot_radius:g} m) at "
                f"the start overlaps a mover at t = 0"
            )
    return scenario


# Keys a scenario file may hold; anything else is refused so that a typo is never ignored.
_SCENARIO_KEYS = {
    "name",
    "description",
    "start",
    "goal",
    "path",
    "obstacles",
    "t_max",
    "seed",
    "lookahead",
    "clutter",
    "polygons",
    "walls",
    "map",
    "movers",
}
_CLUTTER_KEYS = {"n_obstacles", "radius_min", "radius_max", "area", "min_gap", "keep_out"}
#: Most circles :func:`clutter` places. Each draw is checked against every circle placed, and
#: up to 50 draws are made per circle, so the generation grows with the square of the count
#: (about ten seconds at this limit); the LiDAR's cost grows with it too. The shipped world
#: has 12.
MAX_CLUTTER_OBSTACLES = 1000


def _typed(value: Any) -> str:
    """``str 'vfh'``: a value with its type, for messages about a wrong type."""
    return f"{type(value).__name__} {value!r}"


def clutter(
    seed: int,
    *,
    start: ArrayLike = (0.0, 0.0, 0.0),
    goal: ArrayLike = (8.0, 0.0),
    n_obstacles: int = 12,
    radius_min: float = 0.15,
    radius_max: float = 0.4,
    area: ArrayLike = (1.0, 7.0, -2.5, 2.5),
    min_gap: float = 0.5,
    keep_out: float = 0.6,
    t_max: float = 40.0,
    name: str = "clutter",
    robot: RobotParams | None = None,
) -> Scenario:
    """A seeded random world of circular obstacles between a start and a goal.

    Circles are drawn uniformly in ``area`` with radii uniform in ``[radius_min, radius_max]``
    and kept when their surface is at least ``min_gap`` from every other circle and at least
    ``keep_out`` from the start and the goal. With ``min_gap`` above the robot's diameter the
    inflated obstacles are disjoint, so the free space is connected and the goal is always
    reachable; a failure to reach it is the controller's or the filter's, never the world's.

    Parameters
    ----------
    seed : int
        Seed of the generator; the same seed gives the same world.
    start : array_like, shape (3,)
        Start pose [m, m, rad].
    goal : array_like, shape (2,)
        Goal [m].
    n_obstacles : int
        Circles to place, at most :data:`MAX_CLUTTER_OBSTACLES`; fewer when the area fills up
        (after a bounded number of draws).
    radius_min, radius_max : float
        Radius range [m].
    area : array_like, shape (4,)
        ``[x_min, x_max, y_min, y_max]`` of the centres [m].
    min_gap : float
        Smallest surface-to-surface gap between circles [m]; must exceed the robot diameter.
    keep_out : float
        Smallest gap between a circle and the robot disc at the start and at the goal [m].
    t_max : float
        Time limit [s].
    name : str
        Scenario name; the seed is appended.
    robot : RobotParams, optional
        Supplies the robot radius.

    Returns
    -------
    Scenario
        The world, named ``{name}-{seed}``, its seed recorded.

    Raises
    ------
    TypeError
        On a seed or count that is not an integer, or a length that is not a number.
    ValueError
        On a negative seed, a count out of range, a length that is not finite, an empty or
        infinite area, or settings under which the goal could be unreachable.

    Examples
    --------
    >>> world = clutter(3)
    >>> world.name, world.obstacles.shape[1]
    ('clutter-3', 3)
    """
    robot = robot or RobotParams()
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"clutter seed must be an integer >= 0, got {_typed(seed)}")
    if seed < 0:
        raise ValueError(f"clutter seed must be an integer >= 0, got {seed!r}")
    seed = int(seed)  # a numpy integer is welcome; the Scenario keeps a Python int
    if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, numbers.Integral):
        raise TypeError(
            f"clutter n_obstacles must be an integer in [0, {MAX_CLUTTER_OBSTACLES}], "
            f"got {_typed(n_obstacles)}"
        )
    if not 0 <= n_obstacles <= MAX_CLUTTER_OBSTACLES:
        raise ValueError(
            f"clutter n_obstacles must be an integer in [0, {MAX_CLUTTER_OBSTACLES}], "
            f"got {n_obstacles!r}"
        )
    for key, value in (
        ("radius_min", radius_min),
        ("radius_max", radius_max),
        ("min_gap", min_gap),
        ("keep_out", keep_out),
    ):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"clutter {key} must be a number [m], got {_typed(value)}")
        if not math.isfinite(value):
            raise ValueError(f"clutter {key} must be finite [m], got {value!r}")
    if not 0 < radius_min <= radius_max:
        raise ValueError(
            f"clutter needs 0 < radius_min <= radius_max, got {radius_min!r}, {radius_max!r}"
        )
    if not min_gap > 2 * robot.robot_radius:
        raise ValueError(
            f"clutter min_gap must exceed the robot diameter {2 * robot.robot_radius:g} m so the "
            f"goal stays reachable, got {min_gap!r}"
        )
    if keep_out < 0:
        raise ValueError(f"clutter keep_out must be >= 0 [m], got {keep_out!r}")
    box = _array(area, "[x_min, x_max, y_min, y_max]", "clutter area", 1, 4)
    if not (box[0] < box[1] and box[2] < box[3]):
        raise ValueError(
            f"clutter area must be [x_min, x_max, y_min, y_max] with x_min < x_max and "
            f"y_min < y_max, got {area!r}"
        )
    start_a = _array(start, "[x, y, theta]", "clutter start", 1, 3)
    goal_a = _array(goal, "[x, y]", "clutter goal", 1, 2)
    rng = np.random.default_rng(seed)
    placed: list[tuple[float, float, float]] = []
    keep = np.array([start_a[:2], goal_a])
    for _ in range(50 * max(n_obstacles, 1)):
        if len(placed) == n_obstacles:
            break
        x, y = rng.uniform(box[0], box[1]), rng.uniform(box[2], box[3])
        r = rng.uniform(radius_min, radius_max)
        if np.any(np.hypot(keep[:, 0] - x, keep[:, 1] - y) - r - robot.robot_radius < keep_out):
            continue
        if any(math.hypot(x - px, y - py) - r - pr < min_gap for px, py, pr in placed):
            continue
        placed.append((x, y, r))
    return Scenario(
        name=f"{name}-{seed}",
        start=start_a,
        goal=goal_a,
        obstacles=np.array(placed).reshape(-1, 3),
        t_max=t_max,
        seed=seed,
        description=f"random clutter, seed {seed}",
    )


def _scenario_dir() -> Path:
    return Path(str(resources.files("toolbox") / "scenarios"))


def scenario_names() -> list[str]:
    """Names of the scenarios shipped with the toolbox.

    Returns
    -------
    list of str
        Sorted names, each loadable by :func:`load_scenario`.

    Examples
    --------
    >>> "open_field" in scenario_names()
    True
    """
    return sorted(p.stem for p in _scenario_dir().glob("*.toml"))


def _table_list(
    data: dict[str, Any], key: str, keys: set[str], source: str
) -> list[dict[str, Any]]:
    """The ``[[key]]`` tables of a scenario file, each holding only ``keys``."""
    tables = data.get(key, [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ValueError(f"{source}: {key!r} must be an array of tables ([[{key}]])")
    for i, t in enumerate(tables):
        bad = sorted(set(t) - keys)
        if bad:
            raise ValueError(
                f"{source}: unknown key '{key}[{i}].{bad[0]}'; allowed: {', '.join(sorted(keys))}"
            )
    return tables


def _shapes_of(data: dict[str, Any], source: str, base: Path) -> dict[str, Any]:
    """The polygons, walls and map of a scenario file, checked, as Scenario keywords."""
    out: dict[str, Any] = {}
    polygons = []
    for i, t in enumerate(_table_list(data, "polygons", {"points"}, source)):
        if "points" not in t:
            raise ValueError(f"{source}: missing key 'polygons[{i}].points'")
        polygons.append(check_polygon(t["points"], f"{source}: polygons[{i}].points"))
    if polygons:
        out["polygons"] = tuple(polygons)
    walls = []
    for i, t in enumerate(_table_list(data, "walls", {"a", "b", "thickness"}, source)):
        for key in ("a", "b"):
            if key not in t:
                raise ValueError(f"{source}: missing key 'walls[{i}].{key}'")
            value = t[key]
            if not (
                isinstance(value, list)
                and len(value) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            ):
                raise ValueError(f"{source}: walls[{i}].{key} must be [x, y] [m], got {value!r}")
        thickness = t.get("thickness", 0.0)
        if isinstance(thickness, bool) or not isinstance(thickness, (int, float)):
            raise ValueError(
                f"{source}: walls[{i}].thickness must be a number >= 0 [m], got {thickness!r}"
            )
        walls.append([*t["a"], *t["b"], thickness])
    if walls:
        out["walls"] = check_walls(walls, f"{source}: walls")
    movers = []
    keys = {"radius", "path", "speed", "mode"}
    for i, t in enumerate(_table_list(data, "movers", keys, source)):
        for key in sorted(keys):
            if key not in t:
                raise ValueError(f"{source}: missing key 'movers[{i}].{key}'")
        try:
            movers.append(Mover(**t))
        except ValueError as exc:
            raise ValueError(f"{source}: movers[{i}]: {exc}") from None
    if movers:
        out["movers"] = tuple(movers)
    if "map" in data:
        table = data["map"]
        if not isinstance(table, dict):
            raise ValueError(f"{source}: 'map' must be a table ([map]) with the key 'yaml'")
        bad = sorted(set(table) - {"yaml"})
        if bad:
            raise ValueError(f"{source}: unknown key 'map.{bad[0]}'; allowed: yaml")
        yaml_file = table.get("yaml")
        if not isinstance(yaml_file, str) or not yaml_file:
            raise ValueError(f"{source}: map.yaml must be a file name, got {yaml_file!r}")
        try:
            out["grid"] = load_map(base / yaml_file)  # paths are relative to the file (§9)
        except ValueError as exc:
            raise ValueError(f"{source}: map.yaml: {exc}") from None
    return out


def _from_mapping(
    data: dict[str, Any], source: str, seed: int | None, base: Path | None = None
) -> Scenario:
    unknown = sorted(set(data) - _SCENARIO_KEYS)
    if unknown:
        raise ValueError(
            f"{source}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(_SCENARIO_KEYS))}"
        )
    for key in ("name", "start"):
        if key not in data:
            raise ValueError(f"{source}: missing key {key!r}")
    if "clutter" in data:
        gen = data["clutter"]
        if not isinstance(gen, dict):
            raise ValueError(f"{source}: 'clutter' must be a table of generator settings")
        bad = sorted(set(gen) - _CLUTTER_KEYS)
        if bad:
            raise ValueError(
                f"{source}: unknown key 'clutter.{bad[0]}'; "
                f"allowed: {', '.join(sorted(_CLUTTER_KEYS))}"
            )
        if "obstacles" in data or "path" in data:
            raise ValueError(
                f"{source}: a clutter scenario generates its obstacles; drop 'obstacles'"
            )
        for key in ("polygons", "walls", "map", "movers"):
            if key in data:
                raise ValueError(f"{source}: a clutter scenario holds circles only; drop {key!r}")
        extra = {k: data[k] for k in ("t_max",) if k in data}
        try:
            return clutter(
                data.get("seed", 0) if seed is None else seed,
                start=data["start"],
                goal=data.get("goal", (8.0, 0.0)),
                name=data["name"],
                **gen,
                **extra,
            )
        except (TypeError, ValueError) as exc:  # the file's values: name the file
            raise ValueError(f"{source}: {exc}") from None
    skip = ("clutter", "polygons", "walls", "map", "movers")
    kwargs = {k: v for k, v in data.items() if k not in skip}
    kwargs.update(_shapes_of(data, source, base or Path(".")))
    if seed is not None:
        kwargs["seed"] = seed
    try:
        return Scenario(**kwargs)
    except TypeError as exc:  # wrong value types in the file
        raise ValueError(f"{source}: {exc}") from None


def _read(name_or_file: str | Path) -> tuple[dict[str, Any], Path]:
    """The parsed TOML of a shipped name or a scenario file, and the file's path."""
    text = str(name_or_file)
    path = Path(text)
    if path.suffix != ".toml" and not path.exists():
        if text not in scenario_names():
            raise ValueError(
                f"scenario must be one of {', '.join(scenario_names())} or a .toml file, "
                f"got {text!r}"
            )
        path = _scenario_dir() / f"{text}.toml"
    try:
        # stat, not open: opening a FIFO (or a terminal) waits for a writer forever.
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise ValueError(f"scenario file {text!r} cannot be read: it is {kind}")
        if info.st_size > MAX_SCENARIO_BYTES:
            raise ValueError(_too_large(text, info.st_size))
        content = path.read_text(encoding="utf-8")
        if len(content) > MAX_SCENARIO_BYTES:  # it grew since the stat
            raise ValueError(_too_large(text, len(content)))
        return tomllib.loads(content), path
    except FileNotFoundError:
        raise ValueError(f"scenario file {text!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"scenario file {text!r} cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {text!r} is not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per level of nested arrays or tables
        raise ValueError(
            f"scenario file {text!r} is not valid TOML for a scenario: its arrays or tables "
            "are nested too deeply"
        ) from None


def _too_large(text: str, size: int) -> str:
    return (
        f"scenario file {text!r} is {size:,} bytes, more than the {MAX_SCENARIO_BYTES:,} a "
        "scenario file may hold (MAX_SCENARIO_BYTES)"
    )


def load_scenario(name_or_file: str | Path, *, seed: int | None = None) -> Scenario:
    """Load a shipped scenario by name, or a scenario file.

    Parameters
    ----------
    name_or_file : str or Path
        A shipped name (see :func:`scenario_names`) or the path of a TOML file: a regular
        file (not a folder, FIFO or device, which are refused without being opened) of at
        most :data:`MAX_SCENARIO_BYTES` (1 MiB), holding at most :data:`MAX_OBSTACLES`
        obstacles.
    seed : int, optional
        Overrides the file's seed (for ``clutter``, it picks the world).

    Returns
    -------
    Scenario
        Validated against the default robot (start and goal clear of obstacles).

    Raises
    ------
    ValueError
        On an unknown name; a file that is missing, unreadable, not a regular file, larger
        than the cap, malformed or nested too deeply for the TOML reader; an unknown key;
        more obstacles than the cap; or a start or goal inside an obstacle. Each is refused
        in well under a second.

    Examples
    --------
    >>> load_scenario("single_obstacle").obstacles.shape
    (1, 3)
    """
    data, path = _read(name_or_file)
    return validate_scenario(_from_mapping(data, f"scenario file {path.name}", seed, path.parent))


def load_scenarios(name_or_file: str | Path, seeds: Sequence[int]) -> list[Scenario]:
    """One scenario per seed, the file read once: ``[load_scenario(f, seed=s) for s in seeds]``.

    Parameters
    ----------
    name_or_file : str or Path
        A shipped name or the path of a TOML file.
    seeds : sequence of int
        Seeds, each overriding the file's (for ``clutter``, each picks a world).

    Returns
    -------
    list of Scenario
        Validated as :func:`load_scenario` validates them.

    Examples
    --------
    >>> [w.name for w in load_scenarios("clutter", [4, 5])]
    ['clutter-4', 'clutter-5']
    """
    data, path = _read(name_or_file)
    source = f"scenario file {path.name}"
    return [validate_scenario(_from_mapping(data, source, seed, path.parent)) for seed in seeds]
