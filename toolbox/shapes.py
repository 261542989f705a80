"""Worlds beyond circles: polygons, walls and map_server occupancy grids, SPEC §9.

The geometry a scenario may hold beside its circles, checked strictly when it is made, and
packed as arrays (:class:`ShapeArrays`) for the compiled LiDAR and collision passes of
:mod:`toolbox.kernels`: the tick's Functions never hold a world, so a world of any size
compiles nothing new.

- A polygon is a closed ring of ``k >= 3`` points ``[x, y]``, convex or not, not
  self-intersecting, of nonzero area; its inside is solid.
- A wall is the segment ``a``–``b`` with a ``thickness`` >= 0: the set of points within
  ``thickness / 2`` of the segment (a capsule: two sides and two round end caps; a line when
  the thickness is 0).
- A map is a ROS map_server occupancy grid (:func:`load_map`): occupied and unknown cells
  are solid (SPEC §9: unknown is an obstacle, conservatively); outside the image's
  rectangle the map holds nothing.
"""

from __future__ import annotations

import math
import numbers
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.sensors import MAX_EXTENT

__all__ = [
    "MAX_MAP_BYTES",
    "MAX_MAP_CELLS",
    "MAX_POLYGON_POINTS",
    "MAX_SEGMENTS",
    "Mover",
    "OccupancyGrid",
    "ShapeArrays",
    "check_polygon",
    "check_walls",
    "load_map",
    "map_cells",
    "mover_circles",
    "pack_shapes",
    "read_pgm",
]

#: Most cells of a map: 4096 × 4096 (16.8 million, 16 MB as bytes). A 20 m square at 5 cm
#: is 400 × 400.
MAX_MAP_CELLS = 4096 * 4096
#: Largest map image or map YAML file read [bytes]: a 16-bit image of the most cells, with
#: room for a header. A larger file is refused before it is read.
MAX_MAP_BYTES = 2 * MAX_MAP_CELLS + 4096
#: Most points of one polygon; its self-intersection check compares every pair of edges.
MAX_POLYGON_POINTS = 4096
#: Most segments (polygon edges and walls) of a world; each costs a few nanoseconds per
#: robot and tick, as a circle does.
MAX_SEGMENTS = 1_000_000

#: Cell values of :attr:`OccupancyGrid.cells`.
FREE, OCCUPIED, UNKNOWN = 0, 1, -1


def _finite_array(value: Any, who: str, shape_text: str, width: int) -> NDArray[np.float64]:
    """A (k, width) float array of finite values within ±MAX_EXTENT, or a ValueError."""
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{who} must be {shape_text}, got {value!r}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{who} must be {shape_text}, got {value!r}") from None
    if arr.size == 0:
        arr = arr.reshape(0, width)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{who} must be {shape_text}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        row = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise ValueError(f"{who}[{row}] must be finite (no NaN or inf), got {arr[row].tolist()!r}")
    if arr.size and float(np.abs(arr).max()) > MAX_EXTENT:
        raise ValueError(
            f"{who} must be within ±{MAX_EXTENT:g} m (float64 cannot resolve a range beyond "
            f"it), got {float(np.abs(arr).max()):g}"
        )
    return arr


def _cross(ax: Any, ay: Any, bx: Any, by: Any) -> Any:
    return ax * by - ay * bx


def check_polygon(points: ArrayLike, who: str = "polygon") -> NDArray[np.float64]:
    """Validate a polygon's ring of points and return it, shape (k, 2), read-only.

    A ring given closed (its last point equal to its first) loses the repeated point.

    Parameters
    ----------
    points : array_like, shape (k, 2)
        Corners ``[x, y]`` [m] in order (either orientation), ``3 <= k <=``
        :data:`MAX_POLYGON_POINTS`.
    who : str
        Names the polygon in messages (a file and key).

    Returns
    -------
    ndarray, shape (k, 2)
        The ring, open (no repeated last point), as floats.

    Raises
    ------
    ValueError
        On fewer than 3 points, non-finite or huge coordinates, a repeated consecutive
        point, zero area, or a ring that crosses or touches itself.

    Examples
    --------
    >>> check_polygon([[0, 0], [1, 0], [0, 1], [0, 0]]).shape
    (3, 2)
    >>> check_polygon([[0, 0], [1, 1], [1, 0], [0, 1]])
    Traceback (most recent call last):
    ...
    ValueError: polygon must not intersect itself: edges 0 and 2 meet
    """
    text = "a list of at least 3 points [x, y]"
    n_given = len(points) if isinstance(points, (list, tuple)) else None
    if n_given is not None and n_given > MAX_POLYGON_POINTS + 1:
        raise ValueError(f"{who} must hold at most {MAX_POLYGON_POINTS} points, got {n_given}")
    p = _finite_array(points, who, text, 2)
    if p.shape[0] >= 2 and np.array_equal(p[0], p[-1]):
        p = p[:-1]
    k = p.shape[0]
    if k < 3:
        raise ValueError(f"{who} must be {text}, got {k} distinct point(s)")
    if k > MAX_POLYGON_POINTS:
        raise ValueError(f"{who} must hold at most {MAX_POLYGON_POINTS} points, got {k}")
    a, b = p, np.roll(p, -1, axis=0)
    e = b - a
    zero = np.flatnonzero((e[:, 0] == 0) & (e[:, 1] == 0))
    if zero.size:
        raise ValueError(
            f"{who} must not repeat a point: points {zero[0]} and {(zero[0] + 1) % k} are "
            f"both {p[zero[0]].tolist()}"
        )
    # Every pair of edges: non-adjacent ones must not meet at all, adjacent ones only at the
    # point they share (they fold back on each other when collinear and opposed).
    for i in range(k - 1):
        j = np.arange(i + 1, k)
        if i == 0:
            j = j[j != k - 1]
        j = j[j != i + 1]
        if j.size:
            hit = _segments_meet(a[i], b[i], a[j], b[j])
            if hit.any():
                raise ValueError(
                    f"{who} must not intersect itself: edges {i} and {int(j[hit][0])} meet"
                )
        nxt = (i + 1) % k
        if _cross(*e[i], *e[nxt]) == 0 and float(e[i] @ e[nxt]) < 0:
            raise ValueError(f"{who} must not intersect itself: edges {i} and {nxt} overlap")
    if _cross(*e[k - 1], *e[0]) == 0 and float(e[k - 1] @ e[0]) < 0:
        raise ValueError(f"{who} must not intersect itself: edges {k - 1} and 0 overlap")
    area = 0.5 * float(np.sum(_cross(a[:, 0], a[:, 1], b[:, 0], b[:, 1])))
    if area == 0:
        raise ValueError(f"{who} must have nonzero area, got 0 (its points are collinear)")
    p.setflags(write=False)
    return p


def _segments_meet(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], d: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """Whether the closed segment a–b meets each closed segment c–d, shape (m,)."""

    def orient(p: Any, q: Any, r: Any) -> Any:
        return np.sign(_cross(q[..., 0] - p[..., 0], q[..., 1] - p[..., 1],
                              r[..., 0] - p[..., 0], r[..., 1] - p[..., 1]))  # fmt: skip

    def within(p: Any, q: Any, r: Any) -> Any:  # r on the line p–q: inside its box?
        lo, hi = np.minimum(p, q), np.maximum(p, q)
        return np.all((r >= lo) & (r <= hi), axis=-1)

    a_, b_ = np.broadcast_to(a, c.shape), np.broadcast_to(b, c.shape)
    d1, d2 = orient(a_, b_, c), orient(a_, b_, d)
    d3, d4 = orient(c, d, a_), orient(c, d, b_)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    touch = (
        ((d1 == 0) & within(a_, b_, c))
        | ((d2 == 0) & within(a_, b_, d))
        | ((d3 == 0) & within(c, d, a_))
        | ((d4 == 0) & within(c, d, b_))
    )
    return np.asarray(proper | touch)


def check_walls(walls: ArrayLike, who: str = "walls") -> NDArray[np.float64]:
    """Validate walls ``[ax, ay, bx, by, thickness]`` and return them, shape (k, 5), read-only.

    Parameters
    ----------
    walls : array_like, shape (k, 5)
        End points [m] and thickness [m] (>= 0; 0 is a line) of each wall.
    who : str
        Names the walls in messages.

    Returns
    -------
    ndarray, shape (k, 5)
        The walls as floats.

    Raises
    ------
    ValueError
        On a wrong shape, non-finite or huge values, a negative thickness, or a wall whose
        end points coincide.

    Examples
    --------
    >>> check_walls([[0, 0, 1, 0, 0.1]]).tolist()
    [[0.0, 0.0, 1.0, 0.0, 0.1]]
    """
    w = _finite_array(walls, who, "a list of [ax, ay, bx, by, thickness]", 5)
    if w.shape[0] > MAX_SEGMENTS:
        raise ValueError(f"{who} must hold at most {MAX_SEGMENTS} walls, got {w.shape[0]}")
    bad = np.flatnonzero(w[:, 4] < 0)
    if bad.size:
        raise ValueError(f"{who}[{bad[0]}].thickness must be >= 0 [m], got {float(w[bad[0], 4])!r}")
    same = np.flatnonzero((w[:, 0] == w[:, 2]) & (w[:, 1] == w[:, 3]))
    if same.size:
        raise ValueError(
            f"{who}[{same[0]}]: a and b must differ (a wall has a length), both are "
            f"{w[same[0], :2].tolist()}"
        )
    w.setflags(write=False)
    return w


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """An occupancy grid: cells of ``resolution`` metres, the pose of its lower-left corner.

    Parameters
    ----------
    cells : array_like of int, shape (rows, cols)
        :data:`OCCUPIED` (1), :data:`FREE` (0) or :data:`UNKNOWN` (-1) per cell; row 0 is
        the bottom of the map (a map_server image's last row), column 0 its left.
    resolution : float
        Side of a cell [m], > 0.
    origin : array_like, shape (3,)
        ``[x, y, yaw]`` [m, m, rad] of the lower-left corner of cell (0, 0); the map is
        rotated by ``yaw`` about it.
    source : str
        Where the map came from (its YAML file), for messages and records.

    Examples
    --------
    >>> g = OccupancyGrid([[0, 1], [-1, 0]], 0.5, [0.0, 0.0, 0.0])
    >>> g.blocked.tolist(), g.shape
    ([[False, True], [True, False]], (2, 2))
    """

    cells: NDArray[np.int8]
    resolution: float
    origin: NDArray[np.float64]
    source: str = ""

    def __post_init__(self) -> None:
        who = f"map {self.source!r}" if self.source else "map"
        try:
            cells = np.array(self.cells)
        except (TypeError, ValueError):
            raise ValueError(f"{who}: cells must be a 2-d array of -1, 0, 1") from None
        if cells.ndim != 2 or cells.size == 0:
            raise ValueError(f"{who}: cells must be a non-empty 2-d array, got {cells.shape}")
        if cells.size > MAX_MAP_CELLS:
            raise ValueError(f"{who}: at most {MAX_MAP_CELLS} cells, got {cells.size}")
        if not (np.issubdtype(cells.dtype, np.integer) or cells.dtype == bool) or not np.all(
            np.isin(cells, (FREE, OCCUPIED, UNKNOWN))
        ):
            raise ValueError(f"{who}: cells must hold -1 (unknown), 0 (free) or 1 (occupied)")
        cells = cells.astype(np.int8)
        cells.setflags(write=False)
        res = self.resolution
        if (
            isinstance(res, bool)
            or not isinstance(res, numbers.Real)
            or not (math.isfinite(res) and res > 0)
        ):
            raise ValueError(f"{who}: resolution must be finite and > 0 [m/cell], got {res!r}")
        origin = _finite_array([self.origin], f"{who}: origin", "[x, y, yaw]", 3)[0]
        origin.setflags(write=False)
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "resolution", float(res))
        object.__setattr__(self, "origin", origin)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return int(self.cells.shape[0]), int(self.cells.shape[1])

    @property
    def blocked(self) -> NDArray[np.bool_]:
        """Cells that are solid: occupied or unknown (SPEC §9, conservative), (rows, cols)."""
        return np.asarray(self.cells != FREE)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values; ``OccupancyGrid(**g.to_dict())`` rebuilds ``g``.

        Returns
        -------
        dict
            ``cells`` as nested lists, ``resolution``, ``origin`` and ``source``.
        """
        return {
            "cells": self.cells.tolist(),
            "resolution": self.resolution,
            "origin": self.origin.tolist(),
            "source": self.source,
        }


def _read_capped(path: Path, who: str, cap: int) -> bytes:
    """The bytes of a regular file of at most ``cap`` bytes, or a ValueError naming it."""
    try:
        info = path.stat()  # stat, not open: a FIFO would wait for a writer forever
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{who} {str(path)!r} cannot be read: it is not a regular file")
        if info.st_size > cap:
            raise ValueError(f"{who} {str(path)!r} is {info.st_size:,} bytes, more than {cap:,}")
        data = path.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"{who} {str(path)!r} does not exist") from None
    except OSError as exc:
        raise ValueError(f"{who} {str(path)!r} cannot be read: {exc}") from None
    if len(data) > cap:  # it grew since the stat
        raise ValueError(f"{who} {str(path)!r} is {len(data):,} bytes, more than {cap:,}")
    return data


def read_pgm(data: bytes, who: str = "image") -> tuple[NDArray[np.int64], int]:
    r"""Pixels of a binary (P5) or plain (P2) PGM image and its maxval.

    Parameters
    ----------
    data : bytes
        The whole file: one image, nothing after its pixels but whitespace (P2).
    who : str
        Names the image in messages.

    Returns
    -------
    pixels : ndarray of int, shape (height, width)
        In file order: row 0 is the image's top.
    maxval : int
        In ``[1, 65535]``; 16-bit P5 pixels are big-endian.

    Raises
    ------
    ValueError
        On anything else: another format, a bad header, too many cells, a pixel above
        maxval, too few or too many pixels.

    Examples
    --------
    >>> pixels, maxval = read_pgm(b"P2\n# two by one\n2 1\n255\n0 255\n")
    >>> pixels.tolist(), maxval
    ([[0, 255]], 255)
    """
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise ValueError(f"{who} is not a PGM image (P5 or P2), it starts with {data[:2]!r}")
    pos, fields = 2, list[int]()
    while len(fields) < 3:
        # Whitespace and comments (from # to the end of the line) separate the header fields.
        while pos < len(data) and (data[pos : pos + 1].isspace() or data[pos] == ord("#")):
            if data[pos] == ord("#"):
                end = data.find(b"\n", pos)
                pos = len(data) if end < 0 else end
            pos += 1
        start = pos
        while pos < len(data) and data[pos : pos + 1].isdigit():
            pos += 1
        if start == pos:
            raise ValueError(f"{who}: the PGM header must hold width, height and maxval")
        if pos - start > 9:
            raise ValueError(f"{who}: a PGM header number is too long ({data[start:pos]!r})")
        fields.append(int(data[start:pos]))
    width, height, maxval = fields
    if width < 1 or height < 1:
        raise ValueError(f"{who}: width and height must be >= 1, got {width} × {height}")
    if width * height > MAX_MAP_CELLS:
        raise ValueError(f"{who}: at most {MAX_MAP_CELLS} pixels, got {width} × {height}")
    if not 1 <= maxval <= 65535:
        raise ValueError(f"{who}: maxval must be in [1, 65535], got {maxval}")
    if pos >= len(data) or not data[pos : pos + 1].isspace():
        raise ValueError(f"{who}: the PGM header must end with one whitespace byte")
    pos += 1
    count = width * height
    if magic == b"P5":
        size = 1 if maxval < 256 else 2
        body = data[pos:]
        if len(body) != count * size:
            raise ValueError(
                f"{who}: {width} × {height} pixels of {size} byte(s) need {count * size} "
                f"bytes after the header, got {len(body)}"
            )
        pixels = np.frombuffer(body, dtype=np.uint8 if size == 1 else ">u2").astype(np.int64)
    else:
        try:
            words = data[pos:].split()
            if len(words) != count:
                raise ValueError(
                    f"{who}: {width} × {height} pixels need {count} numbers, got {len(words)}"
                )
            if not all(w.isdigit() and len(w) <= 5 for w in words):
                raise ValueError(f"{who}: a plain PGM's pixels must be numbers in [0, {maxval}]")
            pixels = np.array([int(w) for w in words], dtype=np.int64)
        except MemoryError:  # pragma: no cover - capped above
            raise ValueError(f"{who}: too large") from None
    if int(pixels.max()) > maxval:
        raise ValueError(f"{who}: a pixel reads {int(pixels.max())}, above maxval {maxval}")
    return pixels.reshape(height, width), maxval


def map_cells(
    pixels: ArrayLike, maxval: int, *, negate: bool, occupied_thresh: float, free_thresh: float
) -> NDArray[np.int8]:
    """Classify an image's pixels as map_server does (trinary), row 0 at the map's bottom.

    ``occ = (maxval - p) / maxval`` (``p / maxval`` when negated); ``occ > occupied_thresh``
    is occupied (1), ``occ < free_thresh`` free (0), anything else unknown (-1).

    Parameters
    ----------
    pixels : array_like of int, shape (height, width)
        In image order: row 0 is the image's top.
    maxval : int
        The image's largest value (255 for 8-bit).
    negate : bool
        Whether white is occupied.
    occupied_thresh, free_thresh : float
        Thresholds, ``0 <= free_thresh < occupied_thresh <= 1``.

    Returns
    -------
    ndarray of int8, shape (height, width)
        Row 0 is the image's last (bottom) row.

    Examples
    --------
    >>> map_cells([[0, 255], [128, 255]], 255, negate=False, occupied_thresh=0.65,
    ...           free_thresh=0.196).tolist()
    [[-1, 0], [1, 0]]
    """
    p = np.asarray(pixels, dtype=np.float64)
    occ = p / maxval if negate else (maxval - p) / maxval
    out = np.full(p.shape, UNKNOWN, dtype=np.int8)
    out[occ > occupied_thresh] = OCCUPIED
    out[occ < free_thresh] = FREE
    return out[::-1].copy()


_MAP_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")


def _number(value: Any, who: str, allowed: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{who} must be {allowed}, got {type(value).__name__} {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{who} must be {allowed}, got {value!r}")
    return float(value)


def _read_image(path: Path, who: str) -> tuple[NDArray[np.int64], int]:
    """Pixels (row 0 the top) and maxval of a PGM or an 8/16-bit greyscale PNG."""
    data = _read_capped(path, who, MAX_MAP_BYTES)
    if data[:2] in (b"P5", b"P2"):
        return read_pgm(data, f"{who} {path.name!r}")
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        import io

        from PIL import Image  # matplotlib's dependency

        try:
            with Image.open(io.BytesIO(data)) as img:
                if img.width * img.height > MAX_MAP_CELLS:
                    raise ValueError(f"{who} {path.name!r}: at most {MAX_MAP_CELLS} pixels")
                mode = img.mode
                if mode in ("L", "I;16", "I;16B", "I"):
                    maxval = 255 if mode == "L" else 65535
                    pixels = np.asarray(img, dtype=np.int64)
                    if pixels.size and not 0 <= int(pixels.min()) <= int(pixels.max()) <= maxval:
                        raise ValueError(f"{who} {path.name!r}: pixels must lie in [0, {maxval}]")
                    return pixels, maxval
        except (OSError, SyntaxError) as exc:
            raise ValueError(f"{who} {path.name!r} cannot be read as PNG: {exc}") from None
        raise ValueError(
            f"{who} {path.name!r} must be a greyscale PNG (mode L or I;16), got mode {mode}"
        )
    raise ValueError(
        f"{who} {path.name!r} must be a PGM (P5 or P2) or a greyscale PNG image, it starts "
        f"with {data[:8]!r}"
    )


def load_map(yaml_file: str | Path) -> OccupancyGrid:
    """Load a ROS map_server map: its YAML file and the image it names, SPEC §9.

    The YAML holds exactly ``image`` (a path relative to the YAML file), ``resolution``
    [m/cell] > 0, ``origin = [x, y, yaw]`` (the pose of the image's lower-left pixel's
    corner), ``negate`` (0 or 1), ``occupied_thresh`` and ``free_thresh`` with
    ``0 <= free_thresh < occupied_thresh <= 1``, and optionally ``mode: trinary``. The
    image (PGM P5 or P2, or a greyscale PNG) has its first row at the map's top.

    Parameters
    ----------
    yaml_file : str or Path
        The map's YAML file, at most 64 KiB.

    Returns
    -------
    OccupancyGrid
        Cells classified by :func:`map_cells`; unknown cells are solid for the LiDAR and
        the collision check.

    Raises
    ------
    ValueError
        Naming the file and key: a missing or unreadable file, a missing or unknown key, a
        value out of range (with what is allowed), an image that is not one of the formats
        or holds more than :data:`MAX_MAP_CELLS` cells.
    """
    import yaml  # dask's dependency

    path = Path(yaml_file)
    who = f"map file {path.name!r}"
    text = _read_capped(path, "map file", 65536)
    try:
        data = yaml.safe_load(text.decode("utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{who} is not valid YAML: {exc}") from None
    if not isinstance(data, Mapping):
        raise ValueError(f"{who} must be a mapping of {', '.join(_MAP_KEYS)}")
    unknown = sorted(str(k) for k in set(data) - {*_MAP_KEYS, "mode"})
    if unknown:
        raise ValueError(
            f"{who}: unknown key {unknown[0]!r}; allowed: {', '.join(_MAP_KEYS)}, mode"
        )
    for key in _MAP_KEYS:
        if key not in data:
            raise ValueError(f"{who}: missing key {key!r}")
    if data.get("mode", "trinary") != "trinary":
        raise ValueError(f"{who}: mode must be 'trinary', got {data['mode']!r}")
    res = _number(data["resolution"], f"{who}: resolution", "finite and > 0 [m/cell]")
    if not res > 0:
        raise ValueError(f"{who}: resolution must be finite and > 0 [m/cell], got {res!r}")
    origin = data["origin"]
    if not (isinstance(origin, Sequence) and not isinstance(origin, str) and len(origin) == 3):
        raise ValueError(f"{who}: origin must be [x, y, yaw] [m, m, rad], got {origin!r}")
    origin = [_number(v, f"{who}: origin", "[x, y, yaw] of finite numbers") for v in origin]
    negate = data["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise ValueError(f"{who}: negate must be 0 or 1, got {negate!r}")
    occ = _number(data["occupied_thresh"], f"{who}: occupied_thresh", "a number in (0, 1]")
    free = _number(data["free_thresh"], f"{who}: free_thresh", "a number in [0, 1)")
    if not 0 <= free < occ <= 1:
        raise ValueError(
            f"{who}: thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1, got "
            f"free_thresh {free!r}, occupied_thresh {occ!r}"
        )
    image = data["image"]
    if not isinstance(image, str) or not image:
        raise ValueError(f"{who}: image must be a file name, got {image!r}")
    pixels, maxval = _read_image(path.parent / image, f"{who}: image")
    cells = map_cells(pixels, maxval, negate=bool(negate), occupied_thresh=occ, free_thresh=free)
    return OccupancyGrid(cells, res, np.array(origin), source=str(path))


@dataclass(frozen=True, eq=False)
class ShapeArrays:
    """The polygons, walls and maps of a batch of worlds as flat arrays for the kernels.

    World ``w``'s polygons are ``polygons[world_polygons[w, 0]:world_polygons[w, 1]]``, each
    a range ``[start, end)`` of ``segments``; its walls are
    ``segments[world_walls[w, 0]:world_walls[w, 1]]``. Its map is the cells
    ``cells[grids[w, 0]:][:grids[w, 1] * grids[w, 2]]`` (row-major, ``grids[w, 1]`` columns,
    row 0 at the bottom; 0 columns for no map) in the frame ``grid_frames[w]`` =
    ``[x0, y0, yaw, resolution]``.

    Attributes
    ----------
    segments : ndarray, shape (S, 5)
        ``[ax, ay, bx, by, half_thickness]`` [m]: polygon edges (half thickness 0), walls.
    polygons : ndarray of int, shape (P, 2)
    world_polygons, world_walls : ndarray of int, shape (w, 2)
    cells : ndarray of uint8, shape (C,)
        1 where solid (occupied or unknown).
    grids : ndarray of int, shape (w, 3)
    grid_frames : ndarray, shape (w, 4)
    rim_cells : ndarray of int, shape (E,)
        The solid cells with a free 4-neighbour or on the map's edge (where the nearest
        solid point to a point outside lies), as indices into their world's cells; world
        ``w``'s are ``rim_cells[world_rims[w, 0]:world_rims[w, 1]]``.
    world_rims : ndarray of int, shape (w, 2)
    """

    segments: NDArray[np.float64]
    polygons: NDArray[np.int64]
    world_polygons: NDArray[np.int64]
    world_walls: NDArray[np.int64]
    cells: NDArray[np.uint8]
    grids: NDArray[np.int64]
    grid_frames: NDArray[np.float64]
    rim_cells: NDArray[np.int64]
    world_rims: NDArray[np.int64]

    @property
    def n_worlds(self) -> int:
        """Worlds packed."""
        return int(self.grids.shape[0])


def pack_shapes(
    worlds: Sequence[tuple[Sequence[NDArray[np.float64]], NDArray[np.float64], Any]],
) -> ShapeArrays:
    """Pack each world's ``(polygons, walls, grid)`` into :class:`ShapeArrays`.

    Parameters
    ----------
    worlds : sequence of (sequence of ndarray (k, 2), ndarray (m, 5), OccupancyGrid or None)
        Per world: checked polygons (:func:`check_polygon`), walls (:func:`check_walls`) and
        its map.

    Returns
    -------
    ShapeArrays
        Every world's geometry, in the order given.

    Examples
    --------
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> s = pack_shapes([([square], np.array([[0.0, 2.0, 1.0, 2.0, 0.2]]), None)])
    >>> s.segments.shape, s.polygons.tolist(), s.world_walls.tolist()
    ((5, 5), [[0, 4]], [[4, 5]])
    """
    segs: list[NDArray[np.float64]] = []
    polys: list[tuple[int, int]] = []
    w_polys, w_walls, grids, frames, cells, rims, w_rims = [], [], [], [], [], [], []
    n_seg = n_cell = n_rim = 0
    for polygons, walls, grid in worlds:
        p0 = len(polys)
        for ring in polygons:
            k = ring.shape[0]
            seg = np.zeros((k, 5))
            seg[:, :2], seg[:, 2:4] = ring, np.roll(ring, -1, axis=0)
            segs.append(seg)
            polys.append((n_seg, n_seg + k))
            n_seg += k
        w_polys.append((p0, len(polys)))
        wall = np.zeros((walls.shape[0], 5))
        wall[:, :4], wall[:, 4] = walls[:, :4], 0.5 * walls[:, 4]
        segs.append(wall)
        w_walls.append((n_seg, n_seg + wall.shape[0]))
        n_seg += wall.shape[0]
        if n_seg > MAX_SEGMENTS:
            raise ValueError(f"worlds must hold at most {MAX_SEGMENTS} segments, got {n_seg}")
        if grid is None:
            grids.append((n_cell, 0, 0))
            frames.append((0.0, 0.0, 0.0, 1.0))
            w_rims.append((n_rim, n_rim))
        else:
            rows, cols = grid.shape
            solid = grid.blocked
            cells.append(solid.astype(np.uint8).ravel())
            grids.append((n_cell, cols, rows))
            frames.append((*grid.origin.tolist(), grid.resolution))
            n_cell += rows * cols
            pad = np.pad(solid, 1)  # beyond the map is free
            inner = pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
            rim = np.flatnonzero(solid & ~inner)
            rims.append(rim)
            w_rims.append((n_rim, n_rim + rim.size))
            n_rim += rim.size
    return ShapeArrays(
        segments=np.ascontiguousarray(np.concatenate(segs) if segs else np.zeros((0, 5))),
        polygons=np.array(polys, dtype=np.int64).reshape(-1, 2),
        world_polygons=np.array(w_polys, dtype=np.int64).reshape(-1, 2),
        world_walls=np.array(w_walls, dtype=np.int64).reshape(-1, 2),
        cells=np.concatenate(cells) if cells else np.zeros(0, dtype=np.uint8),
        grids=np.array(grids, dtype=np.int64).reshape(-1, 3),
        grid_frames=np.array(frames, dtype=np.float64).reshape(-1, 4),
        rim_cells=np.concatenate(rims).astype(np.int64) if rims else np.zeros(0, np.int64),
        world_rims=np.array(w_rims, dtype=np.int64).reshape(-1, 2),
    )


@dataclass(frozen=True, eq=False)
class Mover:
    """A circle moving along a path at a constant speed, SPEC §9's ``[[movers]]``.

    It starts at the path's first point at t = 0. ``loop`` runs the path closed (from the
    last point back to the first) round and round; ``bounce`` runs it to its end and back.

    Parameters
    ----------
    radius : float
        Radius of the circle [m], > 0.
    path : array_like, shape (k, 2)
        Waypoints [m], ``k >= 2``, consecutive ones distinct.
    speed : float
        Speed along the path [m/s], >= 0.
    mode : str
        ``"loop"`` or ``"bounce"``.

    Examples
    --------
    >>> m = Mover(0.3, [[0.0, 0.0], [2.0, 0.0]], 1.0, "bounce")
    >>> m.circle(3.0).tolist()  # 3 m along a 2 m path and back
    [1.0, 0.0, 0.3]
    """

    radius: float
    path: NDArray[np.float64]
    speed: float
    mode: str = "loop"

    def __post_init__(self) -> None:
        radius = _number(self.radius, "mover radius", "finite and > 0 [m]")
        if not 0 < radius <= MAX_EXTENT:
            raise ValueError(f"mover radius must be finite and > 0 [m], got {self.radius!r}")
        speed = _number(self.speed, "mover speed", "finite and >= 0 [m/s]")
        if speed < 0:
            raise ValueError(f"mover speed must be finite and >= 0 [m/s], got {self.speed!r}")
        if self.mode not in ("loop", "bounce"):
            raise ValueError(f"mover mode must be 'loop' or 'bounce', got {self.mode!r}")
        path = _finite_array(self.path, "mover path", "a list of at least 2 points [x, y]", 2)
        if path.shape[0] < 2:
            raise ValueError(f"mover path must hold at least 2 points, got {path.shape[0]}")
        if np.any(np.all(np.diff(path, axis=0) == 0, axis=1)):
            raise ValueError("mover path must not repeat a point twice in a row")
        path.setflags(write=False)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "path", path)

    def _legs(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The points of the run (closed for a loop) and the arc length at each."""
        pts = np.vstack([self.path, self.path[:1]]) if self.mode == "loop" else self.path
        if self.mode == "loop" and np.array_equal(self.path[0], self.path[-1]):
            pts = self.path  # given closed already
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        return pts, arc

    def circle(self, t: float) -> NDArray[np.float64]:
        """The circle ``[x, y, radius]`` at time ``t`` [s], shape (3,).

        Parameters
        ----------
        t : float
            Time [s], >= 0.

        Returns
        -------
        ndarray, shape (3,)
            Its centre [m] and radius [m].
        """
        pts, arc = self._legs()
        length = arc[-1]
        s = self.speed * t
        if self.mode == "loop":
            s = s % length
        else:
            s = s % (2 * length)
            s = 2 * length - s if s > length else s
        x = np.interp(s, arc, pts[:, 0])
        y = np.interp(s, arc, pts[:, 1])
        return np.array([x, y, self.radius])

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values; ``Mover(**m.to_dict())`` rebuilds ``m``.

        Returns
        -------
        dict
            ``radius``, ``path`` as nested lists, ``speed`` and ``mode``.
        """
        return {
            "radius": self.radius,
            "path": self.path.tolist(),
            "speed": self.speed,
            "mode": self.mode,
        }


def mover_circles(movers: Sequence[Mover], t: float) -> NDArray[np.float64]:
    """The circles of ``movers`` at time ``t`` [s], shape (len(movers), 3).

    Parameters
    ----------
    movers : sequence of Mover
        The moving circles.
    t : float
        Time [s].

    Returns
    -------
    ndarray, shape (m, 3)
        ``[x, y, radius]`` per mover.

    Examples
    --------
    >>> mover_circles([Mover(0.2, [[0, 0], [1, 0], [1, 1]], 0.5, "loop")], 2.5).round(6).tolist()
    [[1.0, 0.25, 0.2]]
    """
    return np.array([m.circle(t) for m in movers]).reshape(-1, 3)
