"""The numpy references of the compiled kernels (:mod:`toolbox.kernels`).

Each function here has the signature and the results of the kernel of the same name: the
numpy lines that the library ran before its loops were compiled, kept as the reference the
tests hold the kernels to. :func:`install` puts every one in place of its kernel in the
modules that call it (``monkeypatch``), so a whole run can be made with the references and
compared with the run the library makes.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.vfh import find_gap
from toolbox.geometry import Input, State, tracking_errors, wheel_speeds
from toolbox.world import clearance

#: A padding return row ``(0, 0, FAR)`` of the distance product never wins (finite: BLAS may
#: multiply a padding value by 0).
FAR = 1e300
#: Elements of the distance matrix computed at once (2 MB), to stay in cache.
DISTANCE_CHUNK = 1 << 18


def install(monkeypatch: Any) -> None:
    """Run the numpy references in place of every kernel (for one test)."""
    import importlib

    this = globals()
    for module, names in (
        ("toolbox.sensors", ["nearest_hits", "shape_hits"]),
        ("toolbox.avoidance.dwa_classic", ["rollout_distances"]),
        ("toolbox.simulate.batch", ["clearances", "shape_clearances"]),
        ("toolbox.metrics", ["accumulate_tick", "shape_clearances"]),
        ("toolbox.world", ["shape_clearances"]),
        ("toolbox.avoidance.base", ["emergency_stop_kernel"]),
        ("toolbox.avoidance.vfh", ["vfh_step"]),
        (
            "toolbox.avoidance.safety_filter",
            ["qp_pairs", "qp_rows", "qp_compiled_rows", "qp_binding", "qp_symmetry", "qp_tail"],
        ),
    ):
        loaded = importlib.import_module(module)
        for name in names:
            assert hasattr(loaded, name), (module, name)
            monkeypatch.setattr(loaded, name, this[name])


def nearest_hits(
    pose: NDArray[np.float64],
    obs: NDArray[np.float64],
    angles: NDArray[np.float64],
    range_max: float,
) -> NDArray[np.float64]:
    """Nearest intersection distance per ray, ``inf`` for no hit, shape (n, n_rays).

    Only the rays that can touch a circle are intersected with it: a circle of radius R at
    distance D subtends ``±asin(R / D)`` about its bearing, so each (robot, circle) pair gets
    the few rays of that window (widened by one ray either side; the exact discriminant test
    decides). Circles beyond ``range_max`` are skipped. For a batch this is several times
    cheaper than intersecting every ray with every circle, with identical results.
    """
    n, k = pose.shape[0], angles.size
    step = 2.0 * np.pi / k
    wx = obs[..., 0] - pose[:, 0, None]  # circle centres relative to the sensor, (n, m)
    wy = obs[..., 1] - pose[:, 1, None]
    radius = np.broadcast_to(obs[..., 2], wx.shape)
    dist2 = wx * wx + wy * wy
    real = radius > 0  # radius 0 is padding
    inside = real & (dist2 <= radius * radius)
    dist = np.sqrt(dist2)
    robot, circle = np.nonzero(real & ~inside & (dist - radius <= range_max))
    bearing = np.arctan2(wy[robot, circle], wx[robot, circle]) - pose[robot, 2]
    half = np.arcsin(np.minimum(radius[robot, circle] / dist[robot, circle], 1.0))
    first = np.floor((bearing - half + np.pi) / step).astype(np.int64)
    last = np.ceil((bearing + half + np.pi) / step).astype(np.int64)
    count = np.minimum(last - first + 1, k)
    pair = np.repeat(np.arange(robot.size), count)  # one entry per (pair, candidate ray)
    offset = np.arange(pair.size) - np.repeat(np.cumsum(count) - count, count)
    ray = (first[pair] + offset) % k
    r_of, c_of = robot[pair], circle[pair]
    # The ray's direction, cos and sin of θ + φ by the sum formulas (no trigonometry per ray).
    cos_th, sin_th = np.cos(pose[:, 2])[r_of], np.sin(pose[:, 2])[r_of]
    cos_phi, sin_phi = np.cos(angles)[ray], np.sin(angles)[ray]
    ux = cos_th * cos_phi - sin_th * sin_phi
    uy = sin_th * cos_phi + cos_th * sin_phi
    cx, cy = wx[r_of, c_of], wy[r_of, c_of]
    along = cx * ux + cy * uy  # distance along the ray to the point nearest the centre
    across = cx * uy - cy * ux  # perpendicular miss distance (no cancellation for far circles)
    disc = radius[r_of, c_of] ** 2 - across**2
    t_near = along - np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0) & (t_near >= 0)  # outside the circle, t_near >= 0 means ahead
    nearest = np.full(n * k, np.inf)
    np.minimum.at(nearest, (r_of * k + ray)[hit], t_near[hit])
    nearest = nearest.reshape(n, k)
    # Inside a circle: the solid surrounds the sensor, distance 0 on every ray.
    nearest[inside.any(axis=1)] = 0.0
    return nearest


def rollout_distances(
    rollouts: NDArray[np.float64],
    k: int,
    x0: NDArray[np.float64],
    y0: NDArray[np.float64],
    qx: NDArray[np.float64],
    qy: NDArray[np.float64],
    has_return: NDArray[np.bool_],
    pad: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`toolbox.kernels.rollout_distances`."""
    n, s = rollouts.shape[:2]
    # Rows [p_x, p_y, 1] per robot, the right factor of the distance product.
    p_aug = np.empty((n, 3, s * k))
    px, py = p_aug[:, 0].reshape(n, s, k), p_aug[:, 1].reshape(n, s, k)
    np.subtract(rollouts[:, :, :k], x0[:, None, None], out=px)
    np.subtract(rollouts[:, :, k : 2 * k], y0[:, None, None], out=py)
    p_aug[:, 2] = 1.0
    p_sq = px * px + py * py
    extent = np.sqrt(np.max(p_sq, axis=(1, 2)))
    keep = has_return & (qx * qx + qy * qy <= ((extent + pad) ** 2)[:, None])
    d_sq = _min_sq_distance(p_aug, p_sq.reshape(n, -1), qx, qy, keep).reshape(n, s, k)
    d_sq[~keep.any(axis=1)] = np.inf  # not FAR, the padding, for a robot without returns
    return np.min(d_sq[:, :, :-1], axis=2), d_sq[:, :, -1], d_sq[:, 0, 0], extent


def _min_sq_distance(
    p_aug: NDArray[np.float64],
    p_sq: NDArray[np.float64],
    qx: NDArray[np.float64],
    qy: NDArray[np.float64],
    keep: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """Squared distance from each point to the nearest kept return (``FAR`` or ``inf`` without).

    Parameters
    ----------
    p_aug : ndarray, shape (n, 3, P)
        Points per robot as rows ``[p_x, p_y, 1]`` [m].
    p_sq : ndarray, shape (n, P)
        Their squared norms [m²].
    qx, qy : ndarray, shape (n, R)
        Returns per robot [m].
    keep : ndarray of bool, shape (n, R)
        The returns that count.

    Returns
    -------
    ndarray, shape (n, P)
    """
    n, n_points = p_sq.shape
    out = np.full((n, n_points), np.inf)
    m = int(keep.sum(axis=1).max(initial=0))
    if m == 0:
        return out
    # The kept returns first (stable: in ray order), padded with rows that never win.
    # [-2 q_x, -2 q_y, |q|²] against [p_x, p_y, 1] gives |q|² - 2 p·q.
    order = np.argsort(~keep, axis=1, kind="stable")[:, :m]
    rows = np.arange(n)[:, None]
    used, ox, oy = keep[rows, order], qx[rows, order], qy[rows, order]
    q_aug = np.empty((n, m, 3))
    q_aug[..., 0], q_aug[..., 1], q_aug[..., 2] = -2.0 * ox, -2.0 * oy, ox * ox + oy * oy
    q_aug[~used] = (0.0, 0.0, FAR)
    per_chunk = max(1, DISTANCE_CHUNK // (m * n_points))
    for start in range(0, n, per_chunk):
        stop = min(start + per_chunk, n)
        g = np.matmul(q_aug[start:stop], p_aug[start:stop])  # (c, m, P)
        out[start:stop] = np.maximum(g.min(axis=1) + p_sq[start:stop], 0.0)
    return out


def clearances(
    x: NDArray[np.float64], obs: NDArray[np.float64], world: NDArray[np.int64], radius: Any
) -> NDArray[np.float64]:
    """:func:`toolbox.kernels.clearances`: :func:`toolbox.world.clearance` of each robot's world."""
    own = obs[0] if obs.shape[0] == 1 else obs[world]
    return clearance(x, own, radius)


def accumulate_tick(
    who: Any, before: Any, after: Any, raw: Any, filtered: Any, command: Any, gap: Any,
    limits: Any, clamp_before_filter: bool, dt: float, b: float, tol: float, totals: Any,
    ticks: Any,
) -> None:  # fmt: skip
    """:func:`toolbox.kernels.accumulate_tick`: one tick of the metric sums, in place."""
    t = totals
    t[who, 0] += np.hypot(after[:, 0] - before[:, 0], after[:, 1] - before[:, 1])
    t[who, 1] = np.minimum(t[who, 1], gap)
    acc = np.abs((after[:, State.OMEGA] - before[:, State.OMEGA]) / dt)
    t[who, 5] += acc
    t[who, 6] = np.maximum(t[who, 6], acc)
    v0, v1, v2 = t[who, 2], before[:, State.V], after[:, State.V]
    counts = ticks[who] >= 1  # a triple needs the state before `before`
    second = np.where(counts, np.abs((v2 - 2.0 * v1 + v0) / dt**2), 0.0)
    t[who, 3] += second
    t[who, 4] = np.maximum(t[who, 4], second)
    t[who, 2] = v1
    left, right = wheel_speeds(command[:, Input.V_CMD], command[:, Input.OMEGA_CMD], b)
    t[who, 7] += 0.5 * (left**2 + right**2)
    seen = raw
    if clamp_before_filter:
        seen = np.clip(raw, -limits[who], limits[who])
    t[who, 8] += np.any(np.abs(filtered - seen) > tol, axis=1)
    ticks[who] += 1


def emergency_stop_kernel(
    command: Any, ranges: Any, no_return: Any, angles: Any, *, r_crit: float,
    ahead_to: float, behind_from: float, blind: bool,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:  # fmt: skip
    """:func:`toolbox.kernels.emergency_stop_kernel`: SPEC §4's stop."""
    cmd = np.array(command, dtype=float)
    # SPEC §8: a command that is not a number stops the robot; it never passes on.
    bad = ~np.isfinite(cmd)
    if bad.any():
        cmd[bad] = 0.0
    close = (~no_return) & (ranges < r_crit)  # (n, n_rays)
    phi = np.abs(angles)
    ahead, behind = phi <= ahead_to, phi >= behind_from
    v = cmd[:, Input.V_CMD]
    stopped = ((v > 0) & np.any(close & ahead, axis=1)) | ((v < 0) & np.any(close & behind, axis=1))
    stopped |= bad[:, Input.V_CMD]
    if blind:
        stopped = v != 0
    cmd[:, Input.V_CMD] = np.where(stopped, 0.0, v)
    return cmd, stopped


def vfh_step(
    ranges: Any, no_return: Any, bin_of_ray: Any, state: Any, target: Any, command: Any,
    front: Any, *, n_bins: int, h_free: float, r_det: float, widest: bool,
    speed_factor: float, k_gap: float,
) -> tuple[NDArray[Any], ...]:  # fmt: skip
    """:func:`toolbox.kernels.vfh_step`: SPEC (16), the gap (:func:`find_gap`) and (17)."""
    near = (~no_return) & (ranges < r_det)
    weight = np.where(near, 1.0 / np.where(near, ranges, 1.0), 0.0)  # (n, n_rays)
    onehot = bin_of_ray[:, None] == np.arange(n_bins)[None, :]  # (n_rays, n_bins)
    hist = np.asarray(weight @ onehot)
    free = hist < h_free
    active = np.any(~free & front[None, :], axis=1)
    _, beta = tracking_errors(np.asarray(state, dtype=float), np.asarray(target, dtype=float))
    gaps = find_gap(free, beta, "widest" if widest else "nearest_to_target")
    cmd = np.asarray(command, dtype=float)
    v = cmd[:, Input.V_CMD]
    v_avoid = np.where(gaps.found, speed_factor * v, 0.0)
    w_avoid = np.where(gaps.found, k_gap * gaps.angle, cmd[:, Input.OMEGA_CMD])
    out = np.stack(
        [np.where(active, v_avoid, v), np.where(active, w_avoid, cmd[:, Input.OMEGA_CMD])],
        axis=1,
    )
    return out, hist, active, gaps.start, gaps.width, gaps.angle


def qp_pairs(
    cmd: Any, state: Any, poses: Any, use: Any, lost_who: Any, lost_col: Any, lost_xy: Any,
    reach: float, source: Any, shadow_from: int,
) -> tuple[Any, ...]:  # fmt: skip
    """:func:`toolbox.kernels.qp_pairs`: the valid robots and their (robot, point) pairs."""
    n = cmd.shape[0]
    valid = np.all(np.isfinite(np.hstack([cmd, state[:, :5], poses[:, :3]])), axis=1)
    st = np.where(valid[:, None], state[:, :5], 0.0)
    use = use.copy()
    pts = np.asarray(lost_xy, dtype=float).reshape(-1, 2)
    if lost_who.size:
        near = np.hypot(pts[:, 0] - st[lost_who, 0], pts[:, 1] - st[lost_who, 1])
        use[lost_who, lost_col] = near < reach
    use &= valid[:, None]
    robot, ray = np.nonzero(use)
    points = source[robot, ray]
    part = np.ones((robot.size, 2), dtype=bool)
    part[:, 1] = ray < shadow_from
    assert valid.shape == (n,)
    return valid, bool(valid.all()), robot, ray, points, part


def qp_binding(
    h0: Any, h1: Any, g: Any, keep: Any, robot: Any, ref: Any, gamma: float, relief: float,
    box: Any,
) -> tuple[Any, ...]:  # fmt: skip
    """:func:`toolbox.kernels.qp_binding`: the rows that can bind, normalised, and the broken."""
    n = ref.shape[0]
    # A row below zero gets no relief: h(x⁺) >= min((1 - γ) h(x), h(x⁺(0))) to first order.
    b = np.minimum((1.0 - gamma) * h0 - h1, np.where(h0 < 0, 0.0, -relief))
    bind = (-(np.abs(g) @ box) < b) & keep
    norm = np.hypot(g[bind, 0], g[bind, 1])
    g_n, b_n = g[bind] / norm[:, None], b[bind] / norm
    rb = np.repeat(robot, 2)[bind]  # sorted by robot, as np.nonzero returns them
    # How far the nominal command breaks each row; > 0 breaks it.
    violation = b_n - np.einsum("mj,mj->m", g_n, ref[rb])
    broken = np.zeros(n, dtype=bool)
    broken[rb[violation > 0]] = True
    bounds = np.searchsorted(rb, np.arange(n + 1))
    return rb, g_n, b_n, violation, broken, bounds


def qp_rows(
    h0: Any, h1: Any, g: Any, part: Any, robot: Any, points: Any, state: Any, radius: float,
    ref: Any, gamma: float, relief: float, box: Any,
) -> tuple[Any, ...]:  # fmt: skip
    """:func:`toolbox.kernels.qp_rows`: the lowest rows, then the binding ones (or None)."""
    n = ref.shape[0]
    h_low = np.where(part, h0, np.inf).min(axis=1)
    min_h = np.full(n, np.inf)
    np.minimum.at(min_h, robot, h_low)
    inside = np.flatnonzero((h_low < 0) & part[:, 1])
    if inside.size:
        off = points[inside] - state[robot[inside], :2]
        inside = inside[np.hypot(off[:, 0], off[:, 1]) >= radius]
    if inside.size:
        return h_low, min_h, inside, None
    binding = qp_binding(
        h0.ravel(), h1.ravel(), g.reshape(-1, 2), part.ravel(), robot, ref, gamma, relief, box
    )
    return h_low, min_h, inside, binding


def _call_entry(entry: Any, inputs: list[Any], outputs: list[Any]) -> None:
    """One call of a compiled CasADi function through its C entry point, from Python."""
    arg = (ctypes.c_void_p * max(entry.sz_arg, 1))(*[a.ctypes.data for a in inputs])
    res = (ctypes.c_void_p * max(entry.sz_res, 1))(*[r.ctypes.data for r in outputs])
    iw = np.zeros(max(entry.sz_iw, 1), dtype=np.int64)
    w = np.zeros(max(entry.sz_w, 1))
    status = entry.function(
        ctypes.addressof(arg), ctypes.addressof(res), iw.ctypes.data, w.ctypes.data, 0
    )
    assert status == 0, status


def qp_compiled_rows(
    sweeps: Any, rows: Any, width: int, state: Any, p: Any, c: Any, points: Any, robot: Any,
    part: Any, radius: float, ref: Any, gamma: float, relief: float, box: Any,
) -> tuple[Any, ...]:  # fmt: skip
    """:func:`toolbox.kernels.qp_compiled_rows`: the two functions called from Python, then
    :func:`qp_rows`."""
    n, m = state.shape[0], robot.size
    state = np.ascontiguousarray(state, dtype=float)
    p = np.ascontiguousarray(np.broadcast_to(p, (n, 3)), dtype=float)
    c = np.ascontiguousarray(c, dtype=float)
    caps = np.zeros((n, width))
    for i in range(n):
        _call_entry(sweeps, [state[i], p[i], c], [caps[i]])
    h0, h1, g = np.zeros((m, 2)), np.zeros((m, 2)), np.zeros((m, 2, 2))
    points = np.ascontiguousarray(points, dtype=float)
    for j in range(m):
        _call_entry(rows, [points[j], caps[robot[j]], c], [h0[j], h1[j], g[j]])
    return (
        h0,
        h1,
        g,
        *qp_rows(h0, h1, g, part, robot, points, state, radius, ref, gamma, relief, box),
    )


def qp_symmetry(
    cmd: Any, held: Any, side: Any, side_ticks: Any, held_ticks: Any, back_ticks: Any,
    freer: Any, *, turn_rate: float, back_off_speed: float, keep_side: int, stuck: int,
    back_for: int, box: Any,
) -> tuple[Any, ...]:  # fmt: skip
    """:func:`toolbox.kernels.qp_symmetry`: the symmetry rule's reference command and state."""
    ref = np.array(cmd, dtype=float)
    # A side is chosen when the robot is first held and kept while it is held again within
    # side_memory; otherwise it lapses.
    side = np.where(side_ticks > 0, side, 0).astype(np.int8)
    choose = held & (side == 0)
    if choose.any():
        side = np.where(choose, freer(), side).astype(np.int8)
    side_ticks = np.where(held, keep_side, np.maximum(side_ticks - 1, 0))
    back = np.where(held_ticks >= stuck, back_for, back_ticks)
    turning = held | (back > 0)
    ref[:, Input.OMEGA_CMD] = np.where(turning, side * turn_rate, ref[:, Input.OMEGA_CMD])
    ref[:, Input.V_CMD] = np.where(back > 0, -back_off_speed, ref[:, Input.V_CMD])
    return np.clip(ref, -box, box), side, side_ticks, back


def qp_tail(
    out: Any, given: Any, v_nom: Any, valid: Any, back_ticks: Any, held_ticks: Any,
    held_ratio: float,
) -> tuple[Any, ...]:  # fmt: skip
    """:func:`toolbox.kernels.qp_tail`: held, the counts and the intervention."""
    backing = back_ticks > 0
    held = valid & ~backing & (v_nom > 0) & (out[:, Input.V_CMD] < held_ratio * v_nom)
    new_held = np.where(held, held_ticks + 1, 0)
    back_after = np.maximum(back_ticks - 1, 0)
    intervention = np.hypot(*(out - given).T)
    return held, new_held, back_after, intervention


def _world_parts(shapes: Any, w: int) -> tuple[Any, list[Any], Any, Any]:
    """World ``w`` of packed shapes: its segments, polygon rings, solid cells and frame."""
    p0, p1 = shapes.world_polygons[w]
    w0, w1 = shapes.world_walls[w]
    rings = [shapes.segments[a:b] for a, b in shapes.polygons[p0:p1]]
    segs = np.concatenate([*rings, shapes.segments[w0:w1]]).reshape(-1, 5)
    off, cols, rows = shapes.grids[w]
    solid = shapes.cells[off : off + cols * rows].reshape(rows, cols).astype(bool)
    return segs, rings, solid, shapes.grid_frames[w]


def _to_grid(frame: Any, x: Any, y: Any) -> tuple[Any, Any]:
    c, s = np.cos(frame[2]), np.sin(frame[2])
    rx, ry = x - frame[0], y - frame[1]
    return (c * rx + s * ry) / frame[3], (-s * rx + c * ry) / frame[3]


def _segment_distance(px: Any, py: Any, segs: Any) -> Any:
    """Distance from points (q,) to segments (s, 5), shape (q, s)."""
    ax, ay, bx, by = (segs[None, :, c] for c in range(4))
    ex, ey = bx - ax, by - ay
    s = np.clip(((px[:, None] - ax) * ex + (py[:, None] - ay) * ey) / (ex * ex + ey * ey), 0, 1)
    return np.hypot(ax + s * ex - px[:, None], ay + s * ey - py[:, None])


def _inside_rings(px: Any, py: Any, rings: list[Any]) -> Any:
    """(q, P) whether each point is inside each ring (crossing number)."""
    out = np.zeros((px.size, len(rings)), dtype=bool)
    for k, ring in enumerate(rings):
        ax, ay, bx, by = (ring[None, :, c] for c in range(4))
        straddle = (ay > py[:, None]) != (by > py[:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = (bx - ax) * (py[:, None] - ay) / (by - ay) + ax
        out[:, k] = np.sum(straddle & (px[:, None] < x_cross), axis=1) % 2 == 1
    return out


def _grid_lines_hit(u0: float, v0: float, du: float, dv: float, solid: Any) -> float:
    """First t [cells] at which the ray meets a solid cell: every grid line it crosses."""
    rows, cols = solid.shape
    best = np.inf
    for d, o, n_lines, other_o, other_d, along_axis in (
        (du, u0, cols, v0, dv, 0),
        (dv, v0, rows, u0, du, 1),
    ):
        if d == 0:
            continue
        lines = np.arange(n_lines + 1)
        t = (lines - o) / d
        q = other_o + t * other_d  # the other coordinate at each crossing
        for side in (lines - 1, lines):  # the cells on either side of the line
            for qq in (np.floor(q), np.ceil(q) - 1):  # both, where q is a cell corner
                ok = (t >= 0) & (side >= 0) & (side < n_lines) & (qq >= 0)
                ok &= qq < (rows if along_axis == 0 else cols)
                i = np.where(ok, side, 0).astype(int)
                j = np.where(ok, qq, 0).astype(int)
                hit = ok & (solid[j, i] if along_axis == 0 else solid[i, j])
                if hit.any():
                    best = min(best, float(t[hit].min()))
    return best


def shape_hits(
    pose: Any, world: Any, shapes: Any, angles: Any, range_max: float, nearest: Any
) -> Any:
    """:func:`toolbox.kernels.shape_hits`: every ray against every segment and grid line."""
    for i in range(pose.shape[0]):
        segs, rings, solid, frame = _world_parts(shapes, int(world[i]))
        px, py = np.array([pose[i, 0]]), np.array([pose[i, 1]])
        u, v = _to_grid(frame, px[0], py[0])
        rows, cols = solid.shape
        in_cell = bool(cols and 0 <= u < cols and 0 <= v < rows and solid[int(v), int(u)])
        dist = _segment_distance(px, py, segs)[0] if segs.size else np.zeros(0)
        on_edge = bool(np.any(dist[: sum(r.shape[0] for r in rings)] == 0))
        if (
            in_cell
            or on_edge
            or bool(_inside_rings(px, py, rings).any())
            or bool(np.any(dist <= segs[:, 4]))
        ):
            nearest[i] = 0.0
            continue
        th = pose[i, 2] + angles
        ux, uy = np.cos(th), np.sin(th)
        for r in range(angles.size):
            best = nearest[i, r]
            for ax, ay, bx, by, h in segs:
                best = min(best, _ray_capsule(px[0], py[0], ux[r], uy[r], ax, ay, bx, by, h))
            if cols:
                c, s = np.cos(frame[2]), np.sin(frame[2])
                du, dv = c * ux[r] + s * uy[r], -s * ux[r] + c * uy[r]
                best = min(best, _grid_lines_hit(u, v, du, dv, solid) * frame[3])
            nearest[i, r] = best
    return nearest


def _ray_capsule(
    px: float, py: float, ux: float, uy: float, ax: float, ay: float, bx: float, by: float,
    h: float,
) -> float:  # fmt: skip
    """Ray against a capsule in plain floats: the sides' line crossings and the caps' roots."""
    best = np.inf
    e = np.array([bx - ax, by - ay])
    n = np.array([-e[1], e[0]]) / np.hypot(*e)
    m = np.array([[ux, -e[0]], [uy, -e[1]]])
    if np.linalg.det(m) != 0:
        for off in {h, -h}:
            t, s = np.linalg.solve(m, np.array([ax, ay]) + off * n - [px, py])
            if t >= 0 and 0 <= s <= 1:
                best = min(best, t)
    for cx, cy in ((ax, ay), (bx, by)):
        # |p + t u - c|^2 = h^2: t^2 - 2 t (u . w) + |w|^2 - h^2 = 0
        wx, wy = cx - px, cy - py
        b = ux * wx + uy * wy
        disc = b * b - (wx * wx + wy * wy - h * h)
        if disc >= 0:
            t = b - np.sqrt(disc)
            if t >= 0:
                best = min(best, t)
    return best


def shape_clearances(positions: Any, world: Any, shapes: Any, bound: Any = None) -> Any:
    """:func:`toolbox.kernels.shape_clearances`: distances to every segment and solid cell."""
    pos = np.asarray(positions, dtype=float)
    out = np.full(pos.shape[0], np.inf) if bound is None else np.array(bound, dtype=float)
    for w in np.unique(world):
        sel = np.flatnonzero(world == w)
        px, py = pos[sel, 0], pos[sel, 1]
        segs, rings, solid, frame = _world_parts(shapes, int(w))
        n_edges = sum(r.shape[0] for r in rings)
        best = out[sel]
        if segs.size:
            d = _segment_distance(px, py, segs) - segs[None, :, 4]
            inside = _inside_rings(px, py, rings)
            start = 0
            for k, ring in enumerate(rings):
                dk = d[:, start : start + ring.shape[0]].min(axis=1)
                best = np.minimum(best, np.where(inside[:, k], -dk, dk))
                start += ring.shape[0]
            if segs.shape[0] > n_edges:
                best = np.minimum(best, d[:, n_edges:].min(axis=1))
        if solid.size:
            u, v = _to_grid(frame, px, py)
            j, i = np.nonzero(solid)
            dx = np.maximum.reduce(
                [i[None] - u[:, None], 0 * u[:, None] + 0 * i, u[:, None] - i - 1]
            )
            dy = np.maximum.reduce(
                [j[None] - v[:, None], 0 * v[:, None] + 0 * j, v[:, None] - j - 1]
            )
            dg = np.hypot(dx, dy).min(axis=1, initial=np.inf) * frame[3]
            fu, fv = np.floor(u), np.floor(v)
            rows, cols = solid.shape
            ok = (fu >= 0) & (fu < cols) & (fv >= 0) & (fv < rows)
            cell = np.zeros(u.shape, dtype=bool)
            cell[ok] = solid[fv[ok].astype(int), fu[ok].astype(int)]
            # Inside: the distance to the free cells, or to the map's edge.
            fj, fi = np.nonzero(~solid)
            fx = np.maximum.reduce(
                [fi[None] - u[:, None], 0 * u[:, None] + 0 * fi, u[:, None] - fi - 1]
            )
            fy = np.maximum.reduce(
                [fj[None] - v[:, None], 0 * v[:, None] + 0 * fj, v[:, None] - fj - 1]
            )
            edge = np.minimum.reduce([u, cols - u, v, rows - v])
            depth = np.minimum(np.hypot(fx, fy).min(axis=1, initial=np.inf), edge) * frame[3]
            best = np.minimum(best, np.where(cell, -depth, dg))
        out[sel] = best
    return out
