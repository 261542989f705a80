"""The closed loop, tick after tick, for a batch of robots in lockstep."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import stale_stop
from toolbox.controllers.base import clamp
from toolbox.simulate.batch import _Batch
from toolbox.simulate.result import _RUNNING, _light_rows
from toolbox.simulate.tick import _bucket, _TickFunctions
from toolbox.trajectories import lookahead_index


class _Log:
    """Preallocated time-major logs of NamedTuple memories."""

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self.arrays: dict[str, NDArray[Any]] = {}
        self._logged: list[int] = []  # positions of the logged fields in the memory

    def put(self, k: int, memory: Any) -> None:
        # A memory may carry fields that are not per-tick data (a solver's workspace); its
        # ``unlogged()`` names them.
        if not self.arrays:
            skip = memory.unlogged() if hasattr(memory, "unlogged") else ()
            for key, value in zip(memory._fields, memory, strict=True):
                if key not in skip:
                    value = np.asarray(value)
                    self.arrays[key] = np.zeros((self.ticks, *value.shape), dtype=value.dtype)
            self._logged = [i for i, key in enumerate(memory._fields) if key in self.arrays]
        for i, log in zip(self._logged, self.arrays.values(), strict=True):
            log[k] = memory[i]

    def trimmed(self, k: int) -> dict[str, NDArray[Any]]:
        return {key: v[:k] for key, v in self.arrays.items()}


@dataclass(frozen=True, eq=False)
class _Logs:
    """What a run loop hands back for :class:`RunResult`, trimmed to its ``ticks``."""

    ticks: int
    states: NDArray[np.float64]
    targets: NDArray[np.float64]
    raw: NDArray[np.float64]
    filtered: NDArray[np.float64]
    commands: NDArray[np.float64]
    controller_memory: dict[str, NDArray[Any]]
    filter_memory: dict[str, NDArray[Any]]
    target_index: NDArray[np.int_]
    outcome: NDArray[np.int8]
    end_tick: NDArray[np.int_]
    tick_seconds: NDArray[np.float64]
    logged: NDArray[np.int_]
    stage: NDArray[np.int8]
    accumulator: Any = None


def _accumulator(b: _Batch) -> Any:
    """The tick-by-tick metrics of a light-log run (None with full logs)."""
    if b.sim.log_every == 1:
        return None
    from toolbox.metrics import MetricAccumulator  # metrics imports this module

    return MetricAccumulator(
        b.start, b.goals, b.obstacles, b.radius, b.limits, b.sim.clamp_before_filter, b.sim.dt
    )


def _run_fused(b: _Batch, controller: Any, tick_fns: _TickFunctions) -> _Logs:
    """The loop with the identity filter: one fused Function call per tick, on live rows.

    The working rows live in the mapped Function's own buffers, padded to a bucket size
    (:func:`_bucket`). Each tick copies the live rows of its output, ``[raw, seen, command,
    x_next, memory_next, d_goal, clearance]``, into the chunk of the current set of live
    robots (one contiguous copy); at the end the chunks are scattered into one robot-major
    log, of which the result's time-major arrays are views. A robot that ends leaves the
    working rows; its log rows then hold its final state and memory and zero commands.
    """
    size, ticks, m = b.size, b.ticks, controller.memory_size
    every = b.sim.log_every
    n_rows = _light_rows(ticks, every)
    logged = [0]  # the tick of each state row
    acc = _accumulator(b)
    has_obstacles = b.obstacles.shape[-2] > 0
    width = 12 + m + has_obstacles
    x_slot, mem_slot, goal_slot, clear_slot = slice(6, 11), slice(11, 11 + m), 11 + m, 12 + m
    no_collision = np.zeros(size, dtype=bool)
    live_rows: dict[str, NDArray[Any]] = {}
    # The worlds as the fused Function's input: [x, y, r] of each circle, one row per robot.
    worlds = np.ascontiguousarray(
        np.broadcast_to(b.obstacles, (size, *b.obstacles.shape[-2:])).reshape(size, -1)
    )
    # (first log row, robots, rows written so far, array): one per set of live robots.
    chunks: list[tuple[int, NDArray[np.int_], list[int], NDArray[np.float64]]] = []
    gains = np.ascontiguousarray(
        np.broadcast_to(controller.gain_matrix, (size, controller.gain_matrix.shape[-1]))
    )
    memory = controller.pack(controller.init(size), size)
    memory0 = memory.copy()
    state = b.start.copy()
    is_path = b.path is not None
    index = np.zeros(size, dtype=int)
    index_log = np.zeros((n_rows - 1, size), dtype=int)
    targets = np.zeros((n_rows - 1, size, 2)) if is_path else None
    outcome, to_go0 = b.initial()
    # The distance still to go, kept for the stall window only: a ring of window + 1 rows.
    ring = b.window + 1
    togo = np.zeros((ring, size))
    togo[0] = to_go0
    end_tick = np.zeros(size, dtype=int)
    tick_seconds = np.zeros(ticks)
    b.scanner.first(state)
    stage = np.zeros(size, dtype=np.int8)  # codes into STAGES
    rows = np.flatnonzero(outcome == _RUNNING)
    work: list[NDArray[np.float64]] = []
    out = np.zeros((0, width))
    fn: Any = None

    def gather() -> None:
        nonlocal out, fn, work
        n_rows = _bucket(rows.size, size)
        pad = np.concatenate([rows, np.full(n_rows - rows.size, rows[0])])
        fn = tick_fns.mapped("fused", n_rows)
        sources = [state, b.goals, memory, gains, b.limits, b.p_model, b.goals]
        if has_obstacles:
            sources += [worlds, b.radius[:, None]]
        for buffer, full in zip(fn.inputs, sources, strict=True):
            buffer[...] = full[pad]
        live_rows["tolerance"] = b.tolerance[rows]
        live_rows["limit"] = b.limit_ticks[rows]
        work = fn.inputs
        out = fn.outputs[0]
        # Untouched pages cost nothing: the chunk may reach to the time limit.
        left = ticks - k if every == 1 else _light_rows(ticks - k, every)
        chunks.append((len(logged), rows, [0], np.empty((left, rows.size, width))))

    k = 0
    if rows.size:
        gather()
    while k < ticks and rows.size:
        t0 = time.perf_counter()
        n_live = rows.size
        who_ran = rows
        full = n_live == size
        sel: Any = slice(None) if full else rows
        if b.scanner.needed:
            state[sel] = work[0][:n_live]
            b.scanner.at(k, state)
        if is_path:
            assert b.path is not None
            live_x = work[0][:n_live]
            index[sel] = lookahead_index(b.path, live_x, index[sel], b.lookahead[sel])
            work[1][:n_live] = target_now = b.path[index[sel]]
        fn.evaluate()
        k += 1
        live = out[:n_live]
        div = b.diverged(live[:, 0:2], None, live[:, x_slot], sel)
        if div is not None:
            # A diverged tick is not executed: the robot keeps its state, its commands read
            # zero (no NaN reaches the logs or the metrics), and its run ends here.
            bad, codes_now = div
            stage[rows[bad]] = codes_now[bad]
            live[bad, 0:6] = 0.0
            live[bad, x_slot] = work[0][:n_live][bad]
            live[bad, mem_slot] = work[2][:n_live][bad]
            if has_obstacles:
                live[bad, clear_slot] = np.inf
        if acc is not None:
            gap = live[:, clear_slot] if has_obstacles else None
            acc.tick(
                rows,
                work[0][:n_live],
                live[:, x_slot],
                live[:, 0:2],
                live[:, 2:4],
                live[:, 4:6],
                gap,
            )
        work[0][...] = out[:, x_slot]
        work[2][...] = out[:, mem_slot]
        new_state, d_goal = live[:, x_slot], live[:, goal_slot]
        to_go = b.to_go(new_state, index[sel], d_goal) if is_path else d_goal
        togo[k % ring, sel] = to_go
        past = togo[(k - b.window) % ring, sel] if k >= b.window else None
        collided = live[:, clear_slot] < 0 if has_obstacles else no_collision[:n_live]
        ended, codes = b.ends(
            k,
            d_goal,
            to_go,
            past,
            collided,
            live_rows["tolerance"],
            live_rows["limit"],
            index[sel],
            None if div is None else div[0],
        )
        last = k >= ticks or (codes is not None and bool(ended.all()))
        # Full logs keep every tick; light logs every `every`-th and the last.
        if every == 1 or (every and k % every == 0) or last:
            r = len(logged)
            logged.append(k)
            written = chunks[-1][2]
            chunks[-1][3][written[0]] = live
            written[0] += 1
            if is_path:
                assert targets is not None
                targets[r - 1, sel] = target_now
                index_log[r - 1, sel] = index[sel]
        if codes is not None:
            who = rows[ended]
            outcome[who] = codes
            end_tick[who] = k
            state[rows] = work[0][:n_live]
            memory[rows] = work[2][:n_live]  # the live rows' memory, kept
            rows = rows[~ended]
            if rows.size:
                gather()
        tick_seconds[k - 1] = time.perf_counter() - t0
        if acc is not None:
            acc.tick_time(who_ran, tick_seconds[k - 1])

    # Robot-major, so that each robot's rows are contiguous (the scatter of the chunks and
    # the frozen tail are block copies); the result's arrays are time-major views of it.
    ticks_logged = np.array(logged)
    n_rows = ticks_logged.size
    log = np.zeros((size, n_rows, width))
    log[:, 0, x_slot] = b.start
    for first, who, written, chunk in chunks:
        log[who, first : first + written[0]] = chunk[: written[0]].transpose(1, 0, 2)
    # A finished robot's log rows: its state and memory at its end, zero commands. Point-to-
    # point runs log the goal as the target while the run lasts.
    held = slice(6, 11 + m)  # state and memory, side by side
    point_targets = np.zeros((size, n_rows - 1, 2)) if targets is None else None
    for i in range(size):
        e = int(end_tick[i])
        after = int(np.searchsorted(ticks_logged, e, side="right"))  # first row past its end
        if point_targets is not None:
            point_targets[i, : after - 1] = b.goals[i]
        if after < n_rows:
            log[i, after:, held] = (
                np.r_[state[i], memory[i]] if e > 0 else np.r_[b.start[i], memory0[i]]
            )
            if is_path:
                index_log[after - 1 :, i] = index[i] if e > 0 else 0
    if point_targets is not None:
        targets = point_targets.transpose(1, 0, 2)
    assert targets is not None
    by_time = log.transpose(1, 0, 2)
    return _Logs(
        ticks=k,
        states=by_time[:, :, x_slot],
        targets=targets[: n_rows - 1],
        raw=by_time[1:, :, 0:2],
        filtered=by_time[1:, :, 2:4],
        commands=by_time[1:, :, 4:6],
        controller_memory=dict(controller.unpack(by_time[1:, :, mem_slot])._asdict()),
        filter_memory={},
        target_index=index_log[: n_rows - 1],
        outcome=outcome,
        end_tick=end_tick,
        tick_seconds=tick_seconds[:k],
        logged=ticks_logged,
        stage=stage,
        accumulator=acc,
    )


def _per_robot(field: Any, n: int) -> bool:
    return isinstance(field, np.ndarray) and field.shape[:1] == (n,)


def _subset(memory: Any, rows: NDArray[np.int_], n: int) -> Any:
    """A filter memory (a NamedTuple) for the robots ``rows`` of ``n``.

    Its per-robot arrays are indexed; any other field (a solver cache) is shared.
    """
    return type(memory)(*(v[rows] if _per_robot(v, n) else v for v in memory))


def _scatter(full: Any, part: Any, rows: NDArray[np.int_], n: int) -> Any:
    """``full`` with the robots ``rows`` of ``n`` set from ``part``.

    Per-robot arrays are copied and written; any other field is taken from ``part``.
    """
    fields = []
    for whole, some in zip(full, part, strict=True):
        if _per_robot(whole, n):
            whole = np.array(whole)
            whole[rows] = some
            fields.append(whole)
        else:
            fields.append(some)
    return type(full)(*fields)


def _run_general(b: _Batch, controller: Any, avoidance: Any, tick_fns: _TickFunctions) -> _Logs:
    """The loop with a filter (or a hand-written controller).

    Controller and clamp in one Function (or the controller's own ``step``), the numeric
    filter, then clamp and RK4 in another. With a CasADi law and a filter whose memory is
    per-robot arrays (``compactable``, the default), the batch is compacted to the robots
    still running, as in :func:`_run_fused`: the Functions run on buckets of live rows
    (:func:`_bucket`), the filter and the LiDAR on the live robots only. Otherwise (the MPC's
    and the safety filter's OSQP problems are one per robot row) every row is computed and a
    finished robot's rows are masked. Either way a finished robot's log rows keep its state
    and memory and zero commands.
    """
    size, ticks = b.size, b.ticks
    every = b.sim.log_every
    n_rows = _light_rows(ticks, every)  # state rows; a tick's logs go with the state after it
    symbolic = hasattr(controller, "law_key")
    if symbolic:
        gains = np.ascontiguousarray(
            np.broadcast_to(controller.gain_matrix, (size, controller.gain_matrix.shape[-1]))
        )
        memory = controller.pack(controller.init(size), size)
        mem_log = np.zeros((n_rows - 1, size, controller.memory_size))
        c_mem = None
    else:
        c_mem = controller.init(size)
    state = b.start.copy()
    states = np.zeros((n_rows, size, 5))
    states[0] = state
    targets = np.zeros((n_rows - 1, size, 2))
    raw_log, filt_log, cmd_log = (np.zeros((n_rows - 1, size, 2)) for _ in range(3))
    index_log = np.zeros((n_rows - 1, size), dtype=int)
    # The distance still to go, kept for the stall window only: a ring of window + 1 rows.
    ring = b.window + 1
    togo = np.zeros((ring, size))
    tick_seconds = np.zeros(ticks)
    c_log, f_log = _Log(n_rows - 1), _Log(n_rows - 1)
    f_mem = avoidance.init(size)
    # Compacted when the law is CasADi's and the filter's memory is per-robot arrays (or the
    # filter says so with `compactable`): then a robot's rows can be dropped when it ends.
    per_robot = all(_per_robot(v, size) for v in f_mem)  # (a filter may say otherwise)
    compact = symbolic and bool(getattr(avoidance, "compactable", per_robot))
    index = np.zeros(size, dtype=int)
    outcome, togo[0] = b.initial()
    acc = _accumulator(b)
    logged = [0]
    end_tick = np.zeros(size, dtype=int)
    active = outcome == _RUNNING
    b.scanner.first(state)
    stage = np.zeros(size, dtype=np.int8)  # codes into STAGES
    # SPEC §8's stale-scan stop. A healthy scanner's scan is at most (every - 1) ticks old,
    # so the check only runs when a fault or the settings can make one older.
    faults = b.scanner.faults
    check_stale = getattr(avoidance, "needs_scan", True) and (
        faults.frozen_after is not None
        or faults.delay > 0
        or (b.scanner.every - 1) * b.sim.dt > b.sim.max_scan_age
    )
    has_obstacles = b.obstacles.shape[-2] > 0
    worlds = np.broadcast_to(b.obstacles, (size, *b.obstacles.shape[-2:])).reshape(size, -1)
    rows = np.flatnonzero(active)  # the robots computed each tick
    n_live = rows.size
    # The Functions' own buffers, for the rows of the current bucket: the constant inputs are
    # written when the rows change, the rest every tick.
    post_fn: Any = None
    pre_fn: Any = None
    f_live = f_mem  # the filter's memory of the rows computed

    def gather() -> None:
        nonlocal post_fn, pre_fn, f_live, n_live
        n_live = rows.size
        bucket = _bucket(n_live, size) if compact else size
        pad = np.concatenate([rows, np.full(bucket - n_live, rows[0])])
        post_fn = tick_fns.mapped("post", bucket)
        constants = [b.limits, None, b.p_model, b.goals]
        if has_obstacles:
            constants += [worlds, b.radius[:, None]]
        for buffer, value in zip(post_fn.inputs[1:], constants, strict=True):
            if value is not None:
                buffer[...] = value[pad]
        if symbolic:
            pre_fn = tick_fns.mapped("pre", bucket)
            pre_fn.inputs[3][...], pre_fn.inputs[4][...] = gains[pad], b.limits[pad]
            pre_fn.inputs[1][...] = b.goals[pad]
            pre_fn.inputs[2][...] = memory[pad]
        if compact and n_live < size:
            f_live = _subset(f_mem, rows, size)
            b.scanner.rows(rows)

    if not compact:
        rows = np.arange(size)  # every row, finished ones masked
    if rows.size:
        gather()
    no_collision = np.zeros(size, dtype=bool)
    k = 0
    while k < ticks and active.any():
        t0 = time.perf_counter()
        full = n_live == size
        sel: Any = slice(None) if full else rows
        scan = b.scanner.at(k, state, None if full else rows)
        x = state if full else state[sel]
        if b.path is not None:
            index[sel] = np.where(
                active[sel], lookahead_index(b.path, x, index[sel], b.lookahead[sel]), index[sel]
            )
            target = b.path[index[sel]]
        else:
            target = b.goals if full else b.goals[sel]
        live = active[sel][:, None]
        if symbolic:
            pre = pre_fn.outputs[0]
            pre_fn.inputs[0][:n_live] = x
            pre_fn.inputs[2][:n_live] = memory[sel]
            if b.path is not None:
                pre_fn.inputs[1][:n_live] = target
            pre_fn.evaluate()
            raw, seen = pre[:n_live, 0:2], pre[:n_live, 2:4]
            memory[sel] = np.where(live, pre[:n_live, 4:], memory[sel])
        else:
            raw, c_mem = controller.step(state, target, c_mem)
            # SPEC §2: every controller output goes through the clamp, so the filter works on
            # a command the robot can execute; SPEC §7: the filter's output is clamped again
            # (in the post Function).
            seen = clamp(raw, b.limits[:, 0], b.limits[:, 1]) if b.sim.clamp_before_filter else raw
        filtered, f_live = avoidance.step(np.ascontiguousarray(seen), scan, x, target, f_live)
        if check_stale and scan is not None:
            filtered, _ = stale_stop(filtered, scan, k * b.sim.dt, b.sim.max_scan_age)
        post = post_fn.outputs[0]
        post_fn.inputs[0][:n_live], post_fn.inputs[2][:n_live] = filtered, x
        post_fn.evaluate()
        command = np.where(live, post[:n_live, 0:2], 0.0)
        new_x = np.where(live, post[:n_live, 2:7], x)
        k += 1
        gaps = post[:n_live, 8] if has_obstacles else None
        div = b.diverged(raw, filtered, new_x, sel)
        if div is not None:
            # A diverged tick is not executed: the robot keeps its state, its commands read
            # zero (no NaN reaches the logs or the metrics), and its run ends here.
            bad = div[0] & active[sel]
            who_bad = np.flatnonzero(bad) if full else rows[bad]
            stage[who_bad] = div[1][bad]
            raw, filtered = np.where(bad[:, None], 0.0, raw), np.where(bad[:, None], 0.0, filtered)
            command = np.where(bad[:, None], 0.0, command)
            new_x = np.where(bad[:, None], x, new_x)
            if gaps is not None:
                gaps = np.where(bad, np.inf, gaps)
            div = (bad, div[1])
        if acc is not None:
            who = np.flatnonzero(active[sel])
            ran = who if full else rows[who]
            gap = gaps[who] if gaps is not None else None
            acc.tick(ran, x[who], new_x[who], raw[who], filtered[who], command[who], gap)
        d_goal = post[:n_live, 7]
        to_go = np.where(active[sel], b.to_go(new_x, index[sel], d_goal), togo[(k - 1) % ring, sel])
        togo[k % ring, sel] = to_go
        past = togo[(k - b.window) % ring, sel] if k >= b.window else None
        # The clearance of the new state, from the post Function (a finished robot's row is
        # its frozen state's, which `ended &= active` below ignores).
        collided = gaps < 0 if gaps is not None else no_collision[:n_live]
        ended, codes = b.ends(
            k,
            d_goal,
            to_go,
            past,
            collided,
            b.tolerance[sel],
            b.limit_ticks[sel],
            index[sel],
            None if div is None else div[0],
        )
        if full:
            state = new_x
        else:
            state[sel] = new_x
        was_active = active
        if codes is not None:
            new = np.full(n_live, _RUNNING, dtype=np.int8)
            new[ended] = codes
            ended &= active[sel]  # a finished robot's rows are not checked again
            who_ended = np.flatnonzero(ended) if full else rows[ended]
            outcome[who_ended] = new[ended]
            end_tick[who_ended] = k
            active = outcome == _RUNNING
        # Full logs keep every tick; light logs every `every`-th and the last.
        last = k >= ticks or not active.any()
        logging = every == 1 or (every and k % every == 0) or last
        regather = compact and codes is not None and not last
        if logging or regather:  # the whole batch's filter memory, current
            f_mem = f_live if full else _scatter(f_mem, f_live, rows, size)
        if logging:
            r = len(logged)
            logged.append(k)
            states[r] = state
            targets[r - 1, sel] = np.where(live, target, 0.0)
            raw_log[r - 1, sel] = np.where(live, raw, 0.0)
            filt_log[r - 1, sel] = np.where(live, filtered, 0.0)
            cmd_log[r - 1, sel] = command
            index_log[r - 1] = index
            if symbolic:
                mem_log[r - 1] = memory
            else:
                c_log.put(r - 1, c_mem)
            f_log.put(r - 1, f_mem)
        if regather:
            rows = np.flatnonzero(active)
            gather()
        tick_seconds[k - 1] = time.perf_counter() - t0
        if acc is not None:
            acc.tick_time(np.flatnonzero(was_active), tick_seconds[k - 1])
    n = len(logged) - 1
    memory_logs = dict(controller.unpack(mem_log[:n])._asdict()) if symbolic else c_log.trimmed(n)
    return _Logs(
        ticks=k,
        states=states[: n + 1],
        targets=targets[:n],
        raw=raw_log[:n],
        filtered=filt_log[:n],
        commands=cmd_log[:n],
        controller_memory=memory_logs,
        filter_memory=f_log.trimmed(n),
        target_index=index_log[:n],
        outcome=outcome,
        end_tick=end_tick,
        tick_seconds=tick_seconds[:k],
        logged=np.array(logged),
        stage=stage,
        accumulator=acc,
    )
