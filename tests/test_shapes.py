"""Polygons, walls and map_server maps (SPEC §9): the LiDAR and the collision distance.

The references are independent of the kernels: shapely for polygons and lines, a ray march
with bisection on shapely's distance for thick walls, the slab test of every solid cell and a
ray march with bisection on a cell lookup for maps, and a dense field of sample points for
the collision distance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from toolbox.kernels import shape_clearances
from toolbox.params import LidarParams
from toolbox.sensors import lidar_scan
from toolbox.shapes import (
    OccupancyGrid,
    check_polygon,
    check_walls,
    load_map,
    map_cells,
    pack_shapes,
    read_pgm,
)

LIDAR = LidarParams()
TOL = 1e-9


def star_polygon(rng, centre, n, r_lo, r_hi):
    """A random simple polygon, not convex: radii at sorted angles about a centre."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = rng.uniform(r_lo, r_hi, n)
    return np.column_stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)])


def ray_directions(pose):
    th = pose[2] + LIDAR.angles
    return np.cos(th), np.sin(th)


def expected_scan(hits):
    """Ranges and no-return flags from exact nearest hit distances (SPEC §5 decisions)."""
    hits = np.asarray(hits)
    no_return = hits > LIDAR.range_max
    return np.where(no_return, LIDAR.range_max, np.maximum(hits, LIDAR.range_min)), no_return


def shapely_first_hit(pose, ux, uy, geoms):
    """Nearest intersection of the ray (to range_max + 1) with the geometries' boundaries."""
    far = LIDAR.range_max + 1.0
    ray = LineString([(pose[0], pose[1]), (pose[0] + far * ux, pose[1] + far * uy)])
    best = math.inf
    for g in geoms:
        line = g.boundary if isinstance(g, Polygon) else g
        pts = shapely.get_coordinates(ray.intersection(line))
        if len(pts):
            best = min(best, float(np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]).min()))
    return best


def test_lidar_against_shapely_for_polygons_and_line_walls():
    rng = np.random.default_rng(7)
    polygons = [
        check_polygon(star_polygon(rng, (3.0, 1.0), 9, 0.4, 1.5)),
        check_polygon(star_polygon(rng, (-2.0, -3.0), 14, 0.3, 2.0)),
        check_polygon([[6, -4], [9, -4], [9, 4], [8, 4], [8, -3], [6, -3]]),  # an L, concave
    ]
    walls = check_walls(np.c_[rng.uniform(-8, 8, (6, 4)), np.zeros(6)])
    geoms = [Polygon(p) for p in polygons] + [LineString([w[:2], w[2:4]]) for w in walls]
    shapes = pack_shapes([(polygons, walls, None)])
    poses = []
    while len(poses) < 12:
        p = np.array([*rng.uniform(-7, 7, 2), rng.uniform(-np.pi, np.pi)])
        if all(not g.intersects(Point(p[:2]).buffer(1e-6)) for g in geoms):
            poses.append(p)
    poses = np.array(poses)
    scan = lidar_scan(poses, np.zeros((0, 3)), shapes=shapes)
    hits = 0
    for i, pose in enumerate(poses):
        ux, uy = ray_directions(pose)
        ref = [shapely_first_hit(pose, ux[r], uy[r], geoms) for r in range(LIDAR.n_rays)]
        ranges, no_return = expected_scan(ref)
        np.testing.assert_array_equal(scan.no_return[i], no_return)
        np.testing.assert_allclose(scan.ranges[i], ranges, rtol=0, atol=TOL)
        hits += int((~no_return).sum())
    assert hits > 200  # the worlds are seen, not missed


def march_first_hit(inside, ox, oy, ux, uy, step=1e-3):
    """First t where ``inside(x, y)`` holds along the ray: a march, then bisection."""
    t = np.arange(0.0, LIDAR.range_max + 0.5, step)
    hit = np.flatnonzero(inside(ox + t * ux, oy + t * uy))
    if not hit.size:
        return math.inf
    lo, hi = t[hit[0] - 1], t[hit[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if inside(np.array([ox + mid * ux]), np.array([oy + mid * uy]))[0]:
            hi = mid
        else:
            lo = mid
    return hi


def test_lidar_against_a_ray_march_for_thick_walls():
    rng = np.random.default_rng(11)
    raw = np.c_[rng.uniform(-6, 6, (5, 4)), rng.uniform(0.05, 0.6, 5)]
    walls = check_walls(raw)
    lines = [LineString([w[:2], w[2:4]]) for w in walls]

    def inside(x, y):
        pts = shapely.points(x, y)
        return np.any(
            [shapely.distance(pts, ln) <= w[4] / 2 for ln, w in zip(lines, walls, strict=True)], 0
        )

    shapes = pack_shapes([((), walls, None)])
    poses = []
    while len(poses) < 4:
        p = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi)])
        if not inside(p[:1], p[1:2])[0]:
            poses.append(p)
    scan = lidar_scan(np.array(poses), np.zeros((0, 3)), shapes=shapes)
    for i, pose in enumerate(poses):
        ux, uy = ray_directions(pose)
        ref = [march_first_hit(inside, pose[0], pose[1], ux[r], uy[r]) for r in range(72)]
        ranges, no_return = expected_scan(ref)
        np.testing.assert_array_equal(scan.no_return[i], no_return)
        np.testing.assert_allclose(scan.ranges[i], ranges, rtol=0, atol=TOL)
    assert (~scan.no_return).sum() > 40


def test_thick_wall_by_hand_side_and_round_end_cap():
    # A wall from (2, -1) to (2, 1), 0.4 m thick: its face is at x = 1.8; its end cap is a
    # half disc of radius 0.2 about (2, 1), met along the wall's axis at y = 1.2.
    shapes = pack_shapes([((), check_walls([[2.0, -1.0, 2.0, 1.0, 0.4]]), None)])
    scan = lidar_scan([[0.0, 0.0, 0.0], [2.0, 3.0, -math.pi / 2]], np.zeros((0, 3)), shapes=shapes)
    assert scan.ranges[0, 36] == pytest.approx(1.8, abs=1e-12)
    assert scan.ranges[1, 36] == pytest.approx(3.0 - 1.2, abs=1e-12)
    # Rotating the second sensor by 5°: the cap is met at the root of |p + t u - c| = 0.2.
    u = np.array(
        [math.cos(-math.pi / 2 + math.radians(5)), math.sin(-math.pi / 2 + math.radians(5))]
    )
    w = np.array([2.0, 1.0]) - [2.0, 3.0]
    t = u @ w - math.sqrt(0.2**2 - (w[0] * u[1] - w[1] * u[0]) ** 2)
    assert scan.ranges[1, 37] == pytest.approx(t, abs=1e-12)


def slab_first_hit(u0, v0, du, dv, solid):
    """Exact entry t [cells] of the ray into the nearest solid cell: every cell's slabs."""
    j, i = np.nonzero(solid)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx1, tx2 = (i - u0) / du, (i + 1 - u0) / du
        ty1, ty2 = (j - v0) / dv, (j + 1 - v0) / dv
    if du == 0:
        tx1, tx2 = np.where((i <= u0) & (u0 <= i + 1), -np.inf, np.inf), np.full(i.shape, np.inf)
    if dv == 0:
        ty1, ty2 = np.where((j <= v0) & (v0 <= j + 1), -np.inf, np.inf), np.full(j.shape, np.inf)
    t_in = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
    t_out = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
    ok = (t_in <= t_out) & (t_out >= 0)
    if not ok.any():
        return math.inf, 0.0
    k = np.argmin(np.where(ok, t_in, np.inf))
    return float(t_in[k]), float(t_out[k] - t_in[k])


def random_grid(rng, rows, cols, res, origin):
    cells = rng.choice([0, 0, 0, 0, 0, 1, -1], size=(rows, cols))
    return OccupancyGrid(cells, res, origin)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.0, math.pi / 2])
def test_lidar_against_the_cells_of_a_map_exactly(yaw):
    rng = np.random.default_rng(3)
    grid = random_grid(rng, 30, 40, 0.25, [-4.0, -3.0, yaw])
    solid = grid.blocked
    c, s = math.cos(yaw), math.sin(yaw)

    def to_grid(x, y):
        rx, ry = x - grid.origin[0], y - grid.origin[1]
        return (c * rx + s * ry) / grid.resolution, (-s * rx + c * ry) / grid.resolution

    def inside(x, y):
        u, v = to_grid(x, y)
        fu, fv = np.floor(u).astype(int), np.floor(v).astype(int)
        ok = (fu >= 0) & (fu < 40) & (fv >= 0) & (fv < 30)
        out = np.zeros(np.shape(x), dtype=bool)
        out[ok] = solid[fv[ok], fu[ok]]
        return out

    poses = []
    while len(poses) < 5:  # about the map, wherever its yaw turns it
        u, v = rng.uniform(-8, 48), rng.uniform(-8, 38)  # cells
        x, y = grid.origin[0] + 0.25 * (c * u - s * v), grid.origin[1] + 0.25 * (s * u + c * v)
        if not inside(np.array([x]), np.array([y]))[0]:
            poses.append(np.array([x, y, rng.uniform(-np.pi, np.pi)]))
    shapes = pack_shapes([((), np.zeros((0, 5)), grid)])
    scan = lidar_scan(np.array(poses), np.zeros((0, 3)), shapes=shapes)
    marched = 0
    for i, pose in enumerate(poses):
        ux, uy = ray_directions(pose)
        u0, v0 = to_grid(pose[0], pose[1])
        exact, chord = [], []
        for r in range(72):
            t, ch = slab_first_hit(u0, v0, c * ux[r] + s * uy[r], -s * ux[r] + c * uy[r], solid)
            exact.append(t * grid.resolution)
            chord.append(ch * grid.resolution)
        ranges, no_return = expected_scan(exact)
        np.testing.assert_array_equal(scan.no_return[i], no_return)
        np.testing.assert_allclose(scan.ranges[i], ranges, rtol=0, atol=TOL)
        for r in range(72):
            if chord[r] > 2e-3 or not exact[r] < math.inf:  # a march steps over a grazed corner
                m = march_first_hit(inside, pose[0], pose[1], ux[r], uy[r])
                assert m == pytest.approx(exact[r], abs=TOL) or (exact[r] > 10 and m > 10)
                marched += 1
    assert marched > 300 and (~scan.no_return).sum() > 100


def write_pgm(path, pixels, maxval=255, plain=False):
    h, w = pixels.shape
    head = f"{'P2' if plain else 'P5'}\n# made by the tests\n{w} {h}\n{maxval}\n".encode()
    if plain:
        body = "\n".join(" ".join(str(int(p)) for p in row) for row in pixels).encode() + b"\n"
    else:
        body = pixels.astype(np.uint8 if maxval < 256 else ">u2").tobytes()
    path.write_bytes(head + body)


def write_map(tmp_path, pixels, *, name="m", origin=(0.0, 0.0, 0.0), negate=0, res=1.0,
              occ=0.65, free=0.196, maxval=255, plain=False, extra=""):  # fmt: skip
    write_pgm(tmp_path / f"{name}.pgm", np.asarray(pixels), maxval, plain)
    (tmp_path / f"{name}.yaml").write_text(
        f"image: {name}.pgm\nresolution: {res}\norigin: {list(origin)}\nnegate: {negate}\n"
        f"occupied_thresh: {occ}\nfree_thresh: {free}\n{extra}"
    )
    return tmp_path / f"{name}.yaml"


def test_map_orientation_first_row_at_the_top_origin_at_the_lower_left(tmp_path):
    # 3 rows × 4 columns, one black (occupied) pixel: the image's first row, first column.
    pixels = np.full((3, 4), 255)
    pixels[0, 0] = 0
    grid = load_map(write_map(tmp_path, pixels, origin=(10.0, 20.0, 0.0)))
    assert grid.shape == (3, 4) and grid.cells[2, 0] == 1 and grid.cells.sum() == 1
    # The cell is the square [10, 11] × [22, 23]: seen from x = 8 at y = 22.5, not at 20.5.
    shapes = pack_shapes([((), np.zeros((0, 5)), grid)])
    scan = lidar_scan([[8.0, 22.5, 0.0], [8.0, 20.5, 0.0]], np.zeros((0, 3)), shapes=shapes)
    assert scan.ranges[0, 36] == pytest.approx(2.0, abs=1e-12)
    assert scan.no_return[1, 36]
    d = shape_clearances(np.array([[10.5, 24.0], [12.0, 21.0]]), np.zeros(2, np.int64), shapes)
    np.testing.assert_allclose(d, [1.0, math.hypot(1.0, 1.0)], atol=1e-12)


def test_map_yaw_rotates_about_the_lower_left_corner(tmp_path):
    pixels = np.full((3, 4), 255)
    pixels[0, 0] = 0  # local square [0, 1] × [2, 3]
    grid = load_map(write_map(tmp_path, pixels, origin=(10.0, 20.0, math.pi / 2)))
    # Rotated by 90° about (10, 20): world x in [7, 8], y in [20, 21].
    shapes = pack_shapes([((), np.zeros((0, 5)), grid)])
    scan = lidar_scan(
        [[7.5, 23.0, -math.pi / 2], [5.0, 20.5, 0.0]], np.zeros((0, 3)), shapes=shapes
    )
    assert scan.ranges[0, 36] == pytest.approx(2.0, abs=1e-9)
    assert scan.ranges[1, 36] == pytest.approx(2.0, abs=1e-9)
    d = shape_clearances(np.array([[7.5, 20.5], [9.0, 20.5]]), np.zeros(2, np.int64), shapes)
    assert d[0] < 0 and d[1] == pytest.approx(1.0, abs=1e-9)


def test_map_negate_thresholds_and_unknown_cells(tmp_path):
    # Black, ROS's grey for unknown (205), white, mid grey: occ = (255 - p) / 255 is 1,
    # 0.196.., 0 and 0.498..; negated, occ = p / 255 is 0, 0.804.., 1 and 0.502...
    pixels = np.array([[0, 205, 255, 128]])
    plain = load_map(write_map(tmp_path, pixels, name="a"))
    assert plain.cells.tolist() == [[1, -1, 0, -1]]
    negated = load_map(write_map(tmp_path, pixels, name="b", negate=1))
    assert negated.cells.tolist() == [[0, 1, 1, -1]]
    # occ = (255 - p) / 255 against the thresholds, strictly: occ = 0.5 is unknown when
    # free_thresh = 0.5 (not below it) and occupied_thresh = 0.9.
    cells = map_cells(
        [[0, 127.5, 128, 127]], 255, negate=False, occupied_thresh=0.9, free_thresh=0.5
    )
    assert cells.tolist() == [[1, -1, 0, -1]]
    # Unknown cells are obstacles for the LiDAR and the collision check.
    shapes = pack_shapes([((), np.zeros((0, 5)), plain)])
    scan = lidar_scan([[-2.0, 0.5, 0.0], [1.5, -2.0, math.pi / 2]], np.zeros((0, 3)), shapes=shapes)
    assert scan.ranges[0, 36] == pytest.approx(2.0)  # the black cell at x in [0, 1]
    assert scan.ranges[1, 36] == pytest.approx(2.0)  # the unknown cell at x in [1, 2]
    d = shape_clearances(np.array([[1.5, 0.5], [2.5, 0.5]]), np.zeros(2, np.int64), shapes)
    assert d[0] < 0 and d[1] == pytest.approx(0.5)  # inside the unknown cell; beside it


def test_pgm_p5_p2_and_16_bit_read_alike(tmp_path):
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, (5, 7))
    a = load_map(write_map(tmp_path, pixels, name="p5"))
    b = load_map(write_map(tmp_path, pixels, name="p2", plain=True))
    c = load_map(write_map(tmp_path, pixels * 257, name="p16", maxval=65535))
    assert np.array_equal(a.cells, b.cells) and np.array_equal(a.cells, c.cells)
    assert np.array_equal(a.cells, map_cells(pixels, 255, negate=False, occupied_thresh=0.65,
                                             free_thresh=0.196))  # fmt: skip
    assert read_pgm(b"P5 2 1 255\n\x00\xff")[0].tolist() == [[0, 255]]
    # A greyscale PNG (through Pillow) reads as the PGM of the same pixels.
    from PIL import Image

    Image.fromarray(pixels.astype(np.uint8), mode="L").save(tmp_path / "png.png")
    (tmp_path / "png.yaml").write_text(
        (tmp_path / "p5.yaml").read_text().replace("image: p5.pgm", "image: png.png")
    )
    assert np.array_equal(load_map(tmp_path / "png.yaml").cells, a.cells)


@pytest.mark.parametrize(
    ("extra", "yaml_edit", "match"),
    [
        ("", {"resolution": "0"}, "resolution must be finite and > 0 .* got 0"),
        ("", {"resolution": "-0.05"}, "resolution must be finite and > 0"),
        ("", {"resolution": ".nan"}, "resolution must be finite and > 0"),
        ("", {"occupied_thresh": "0.1"}, "0 <= free_thresh < occupied_thresh <= 1"),
        ("", {"free_thresh": "-0.1"}, "0 <= free_thresh < occupied_thresh <= 1"),
        ("", {"occupied_thresh": "1.5"}, "0 <= free_thresh < occupied_thresh <= 1"),
        ("", {"negate": "2"}, "negate must be 0 or 1, got 2"),
        ("", {"origin": "[0, 0]"}, r"origin must be \[x, y, yaw\]"),
        ("", {"origin": "[0, .inf, 0]"}, "origin must be"),
        ("", {"image": "missing.pgm"}, "missing.pgm' does not exist"),
        ("mode: scale\n", {}, "mode must be 'trinary'"),
        ("colour: 3\n", {}, "unknown key 'colour'"),
    ],
)
def test_bad_maps_are_refused_naming_the_file_and_key(tmp_path, extra, yaml_edit, match):
    path = write_map(tmp_path, np.zeros((2, 2)), extra=extra)
    text = path.read_text()
    for key, value in yaml_edit.items():
        text = "\n".join(
            f"{key}: {value}" if line.startswith(f"{key}:") else line for line in text.splitlines()
        )
    path.write_text(text)
    with pytest.raises(ValueError, match=r"map file 'm\.yaml'") as err:
        load_map(path)
    assert err.match(match)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"not an image", "must be a PGM"),
        (b"P5\n2 2\n255\n\x00", "need 4 bytes after the header, got 1"),
        (b"P5\n2 2\n0\n", r"maxval must be in \[1, 65535\]"),
        (b"P2\n2 1\n10\n3 11\n", "above maxval 10"),
        (b"P2\n2 1\n10\n3\n", "need 2 numbers, got 1"),
        (b"P5\n99999 99999\n255\n", "at most"),
    ],
)
def test_unreadable_images_are_refused(tmp_path, content, match):
    path = write_map(tmp_path, np.zeros((2, 2)))
    (tmp_path / "m.pgm").write_bytes(content)
    with pytest.raises(ValueError, match=match):
        load_map(path)


@pytest.mark.parametrize(
    ("points", "match"),
    [
        ([[0, 0], [1, 0]], "at least 3 points"),
        ([[0, 0], [1, 1], [1, 0], [0, 1]], "must not intersect itself: edges 0 and 2 meet"),
        ([[0, 0], [2, 0], [2, 2], [1, 0], [0, 2]], "must not intersect itself"),  # touches
        ([[0, 0], [1, 0], [2, 0]], "must not intersect itself"),  # folds back
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "must not repeat a point"),
        ([[0, 0], [1, float("nan")], [0, 1]], "finite"),
        ([[0, 0], [1, float("inf")], [0, 1]], "finite"),
        ("abc", "list of at least 3 points"),
    ],
)
def test_bad_polygons_are_refused(points, match):
    with pytest.raises(ValueError, match=match):
        check_polygon(points, "polygons[0].points")


def test_bad_walls_are_refused():
    with pytest.raises(ValueError, match=r"walls\[0\].thickness must be >= 0"):
        check_walls([[0, 0, 1, 0, -0.1]])
    with pytest.raises(ValueError, match="a and b must differ"):
        check_walls([[1, 1, 1, 1, 0.1]])
    with pytest.raises(ValueError, match="finite"):
        check_walls([[0, 0, float("nan"), 0, 0.1]])


def test_collision_distance_against_a_dense_field():
    rng = np.random.default_rng(5)
    ring = check_polygon(star_polygon(rng, (0.0, 0.0), 11, 0.5, 2.0))
    walls = check_walls([[3.0, -3.0, 3.5, 2.0, 0.3], [-4.0, 3.0, -1.0, 3.5, 0.0]])
    grid = random_grid(rng, 12, 10, 0.3, [-4.0, -4.5, 0.4])
    shapes = pack_shapes([((ring,), walls, grid)])
    xs = np.linspace(-6.0, 6.0, 121)
    pts = np.array(np.meshgrid(xs, xs)).reshape(2, -1).T + 1e-7  # off the lattice's lines
    got = shape_clearances(pts, np.zeros(len(pts), np.int64), shapes)
    # Reference: shapely distances to the polygon, the walls (less their half thickness) and
    # every solid cell's square, each placed by the map's origin and yaw.
    sp = shapely.points(pts[:, 0], pts[:, 1])
    poly = Polygon(ring)
    inside_poly = shapely.contains(poly, sp)
    d_poly = np.where(inside_poly, -shapely.distance(poly.exterior, sp), shapely.distance(poly, sp))
    d_walls = [shapely.distance(LineString([w[:2], w[2:4]]), sp) - w[4] / 2 for w in walls]
    j, i = np.nonzero(grid.blocked)
    cells = [
        affinity.translate(
            affinity.rotate(
                box(a * 0.3, b * 0.3, (a + 1) * 0.3, (b + 1) * 0.3),
                0.4,
                origin=(0, 0),
                use_radians=True,
            ),
            -4.0,
            -4.5,
        )
        for a, b in zip(i, j, strict=True)
    ]
    solid = shapely.union_all(cells)
    in_cell = shapely.contains(solid, sp)
    d_grid = shapely.distance(solid, sp)
    ref = np.min([d_poly, *d_walls, d_grid], axis=0)
    ref = np.where(in_cell, np.minimum(ref, -shapely.distance(solid.boundary, sp)), ref)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    assert np.all(got[in_cell] < 0)  # inside a solid cell: negative (a collision)
    # The collision verdict for a disc of 0.2 m, everywhere in the field.
    np.testing.assert_array_equal(got < 0.2, ref < 0.2)
    assert inside_poly.sum() > 100 and in_cell.sum() > 50


def test_the_kernels_match_their_numpy_references(monkeypatch):
    from tests import references

    rng = np.random.default_rng(9)
    worlds = [
        ((check_polygon(star_polygon(rng, (2.0, 0.0), 8, 0.3, 1.2)),),
         check_walls([[0.0, 3.0, 4.0, 3.0, 0.2]]), random_grid(rng, 8, 9, 0.5, [-5, -5, 0.2])),
        ((), check_walls([[-1.0, -1.0, 1.0, 2.0, 0.0]]), None),
    ]  # fmt: skip
    shapes = pack_shapes(worlds)
    poses = np.c_[rng.uniform(-6, 6, (40, 2)), rng.uniform(-3, 3, 40)]
    world = rng.integers(0, 2, 40)
    got = lidar_scan(poses, np.zeros((0, 3)), shapes=shapes, world=world)
    dist = shape_clearances(poses, world, shapes)
    with monkeypatch.context() as m:
        references.install(m)
        import toolbox.sensors

        want = toolbox.sensors.lidar_scan(poses, np.zeros((0, 3)), shapes=shapes, world=world)
        want_d = references.shape_clearances(poses, world, shapes)
    np.testing.assert_array_equal(got.no_return, want.no_return)
    np.testing.assert_allclose(got.ranges, want.ranges, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dist, want_d, rtol=0, atol=1e-12)


def test_collision_distance_far_from_the_walls_of_a_large_room():
    # A 60 x 60-cell room of 0.1 m with a one-cell border: its free inside is [0.1, 5.9]^2.
    # Points tens of cells from the border (beyond the rings searched about a point, so the
    # rim of the solid cells is scanned) and outside the map.
    cells = np.zeros((60, 60), dtype=np.int8)
    cells[[0, -1], :] = cells[:, [0, -1]] = 1
    shapes = pack_shapes([((), np.zeros((0, 5)), OccupancyGrid(cells, 0.1, np.zeros(3)))])
    pts = np.array([[3.0, 2.0], [3.0, 3.0], [5.0, 4.2], [-2.0, 3.0], [-3.0, -4.0], [3.0, 5.95]])
    want = [1.9, 2.9, 0.9, 2.0, 5.0, -0.05]
    got = shape_clearances(pts, np.zeros(len(pts), np.int64), shapes)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
