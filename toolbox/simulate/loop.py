"""The closed loop, tick after tick, for a batch of robots in lockstep."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.avoidance.base import PassThrough, stale_stop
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

    acc = MetricAccumulator(
        b.start, b.goals, b.obstacles, b.radius, b.limits, b.sim.clamp_before_filter, b.sim.dt
    )
    if b.shapes is not None or b.movers is not None:  # every geometry's, as each tick's
        acc.totals[:, 1] = b.clearance(b.start, np.arange(b.size))
    return acc


#: Where each logged quantity lies in a log row (the law's memory follows from _MEMORY on).
_TARGET, _RAW, _FILTERED, _COMMAND = slice(0, 2), slice(2, 4), slice(4, 6), slice(6, 8)
_STATE, _INDEX, _MEMORY = slice(8, 13), 13, 14


def _run(b: _Batch, controller: Any, avoidance: Any, tick_fns: _TickFunctions) -> _Logs:
    """The closed loop of SPEC §7, one tick after another, for the whole batch.

    Each tick composes the same stages: the scan (:class:`~toolbox.simulate.scans._Scanner`),
    the target, the tick's Functions (:mod:`toolbox.simulate.tick`), the collision check on
    the new states (:meth:`~toolbox.simulate.batch._Batch.clearance`), divergence, the ends
    of the runs and the logs. The Functions are what the loop compiles when it can: with a
    CasADi law and the identity filter, one ``fused`` call is the whole tick (law, clamp,
    RK4 step); with a filter, ``pre`` (law and clamp), the filter's ``step`` and ``post``
    (clamp and RK4 step); a hand-written controller runs its own ``step`` in place of
    ``pre``.

    With a CasADi law and a filter whose memory is per-robot arrays (``compactable``, the
    default), the batch is compacted to the robots still running: the Functions run on
    buckets of live rows (:func:`~toolbox.simulate.tick._bucket`), the filter and the LiDAR
    on the live robots only, and a finished robot costs nothing. Otherwise (the MPC's and
    the safety filter's OSQP problems are one per robot row) every row is computed and a
    finished robot's rows are masked. Either way a finished robot's log rows keep its state
    and memory and zero commands.
    """
    size, ticks = b.size, b.ticks
    every = b.sim.log_every
    n_rows = _light_rows(ticks, every)  # state rows; a tick's logs go with the state after it
    symbolic = hasattr(controller, "law_key")
    fused = symbolic and isinstance(avoidance, PassThrough)
    m = controller.memory_size if symbolic else 0
    if symbolic:
        gains = np.ascontiguousarray(
            np.broadcast_to(controller.gain_matrix, (size, controller.gain_matrix.shape[-1]))
        )
        memory = controller.pack(controller.init(size), size)
        c_mem = None
    else:
        memory = np.zeros((size, 0))
        c_mem = controller.init(size)
    memory0 = memory.copy()
    state = b.start.copy()
    index = np.zeros(size, dtype=int)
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
    outcome, togo[0] = b.initial()
    acc = _accumulator(b)
    logged = [0]  # the tick of each state row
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
    has_obstacles = b.has_obstacles
    # A log row per robot and logged tick: target, raw, filtered and applied command, the
    # state after the tick, the look-ahead index, the law's memory.
    width, mem_slot = _MEMORY + m, slice(_MEMORY, _MEMORY + m)
    # Robot-major, so that a finished robot's frozen tail is a block copy; the result's
    # arrays are time-major views of it. Untouched pages cost nothing: it may reach to the
    # time limit.
    log = np.zeros((size, n_rows, width))
    log[:, 0, _STATE] = b.start
    # The working rows: the robots computed each tick, their state, memory, look-ahead
    # index and distances to go, and what is constant while they run.
    rows = np.flatnonzero(active) if compact else np.arange(size)
    live: dict[str, Any] = {}
    pre_fn: Any = None  # the law (and, fused, the whole tick)
    post_fn: Any = None  # after the filter
    f_live = f_mem  # the filter's memory of the rows computed

    def gather() -> None:
        nonlocal post_fn, pre_fn, f_live
        n_live = rows.size
        bucket = _bucket(n_live, size) if compact else size
        pad = np.concatenate([rows, np.full(bucket - n_live, rows[0])])
        constants = {"limits": b.limits, "p": b.p_model, "goal": b.goals, "target": b.goals}
        if symbolic:
            constants.update(gains=gains, memory=memory)
            pre_fn = tick_fns.mapped("fused" if fused else "pre", bucket)
        if not fused:
            post_fn = tick_fns.mapped("post", bucket)
        for fn in (pre_fn, post_fn):
            for name, buffer in [] if fn is None else fn.inputs.items():
                if name in constants:
                    buffer[...] = constants[name][pad]
        live.update(
            x=state[rows],
            memory=memory[rows],
            index=index[rows],
            togo=togo[:, rows],
            goals=b.goals[rows],
            tolerance=b.tolerance[rows],
            limit=b.limit_ticks[rows],
            lookahead=b.lookahead[rows],
        )
        if compact and n_live < size:
            f_live = _subset(f_mem, rows, size)
            b.scanner.rows(rows)
        live["row"] = np.empty((n_live, width))  # a logged tick's rows, then scattered

    def scatter() -> None:
        # The working rows back into the whole batch's arrays.
        state[rows], memory[rows], index[rows] = live["x"], live["memory"], live["index"]
        togo[:, rows] = live["togo"]

    k = 0
    if rows.size:
        gather()
    while k < ticks and active.any():
        t0 = time.perf_counter()
        n_live = rows.size
        full = n_live == size
        sel: Any = slice(None) if full else rows
        x, mem, ix, ring_live = live["x"], live["memory"], live["index"], live["togo"]
        if b.scanner.needed and not full:
            state[rows] = x  # the scanner reads the whole batch's state
        scan = b.scanner.at(k, x if full else state, None if full else rows)
        # Compacted, every row computed is live; otherwise a finished robot's rows are masked.
        running = active[sel]
        masked = not compact and not bool(running.all())
        run_col = running[:, None]
        if b.path is not None:
            ahead = lookahead_index(b.path, x, ix, live["lookahead"])
            ix = live["index"] = np.where(running, ahead, ix) if masked else ahead
            target = b.path[ix]
        else:
            target = live["goals"]
        if symbolic:
            law = pre_fn.outputs
            pre_fn.inputs["x"][:n_live] = x
            pre_fn.inputs["memory"][:n_live] = mem
            if b.path is not None:
                pre_fn.inputs["target"][:n_live] = target
            pre_fn.evaluate()
            raw, seen = law["raw"][:n_live], law["seen"][:n_live]
            mem_next = _kept(masked, run_col, law["memory_next"][:n_live], mem)
        else:
            raw, c_mem = controller.step(x, target, c_mem)
            # SPEC §2: every controller output goes through the clamp, so the filter works on
            # a command the robot can execute; SPEC §7: the filter's output is clamped again
            # (in the post Function).
            seen = clamp(raw, b.limits[:, 0], b.limits[:, 1]) if b.sim.clamp_before_filter else raw
            mem_next = mem
        if fused:  # the identity filter: the fused call ran the whole tick
            filtered, post = seen, pre_fn.outputs
        else:
            # A copy: the filter may keep what it is handed, and the buffer is the Function's.
            filtered, f_live = avoidance.step(np.array(seen), scan, x, target, f_live)
            if check_stale and scan is not None:
                filtered, _ = stale_stop(filtered, scan, k * b.sim.dt, b.sim.max_scan_age)
            post_fn.inputs["filtered"][:n_live], post_fn.inputs["x"][:n_live] = filtered, x
            post_fn.evaluate()
            post = post_fn.outputs
        command = _kept(masked, run_col, post["command"][:n_live], 0.0)
        new_x = _kept(masked, run_col, post["x_next"][:n_live], x)
        d_goal = post["d_goal"][:n_live, 0]
        k += 1
        # SPEC §7's collision check, on the new state.
        gaps = b.clearance(new_x, sel, k * b.sim.dt) if has_obstacles else None
        div = b.diverged(raw, None if fused else filtered, new_x, sel)
        if div is not None:
            # A diverged tick is not executed: the robot keeps its state and memory, its
            # commands read zero (no NaN reaches the logs or the metrics), and its run ends
            # here.
            bad = div[0] & running
            stage[rows[bad]] = div[1][bad]
            raw, filtered = np.where(bad[:, None], 0.0, raw), np.where(bad[:, None], 0.0, filtered)
            command = np.where(bad[:, None], 0.0, command)
            new_x = np.where(bad[:, None], x, new_x)
            mem_next = np.where(bad[:, None], mem, mem_next)
            if gaps is not None:
                gaps = np.where(bad, np.inf, gaps)
            div = (bad, div[1])
        who = np.flatnonzero(running) if masked else None
        if acc is not None:
            if who is None:
                acc.tick(rows, x, new_x, raw, filtered, command, gaps)
            else:
                gap = gaps[who] if gaps is not None else None
                acc.tick(rows[who], x[who], new_x[who], raw[who], filtered[who], command[who], gap)
        to_go = b.to_go(new_x, ix, d_goal)
        if masked:
            to_go = np.where(running, to_go, ring_live[(k - 1) % ring])
        ring_live[k % ring] = to_go
        past = ring_live[(k - b.window) % ring] if k >= b.window else None
        # A finished robot's row is its frozen state's, which `ended &= running` ignores.
        collided = gaps < 0 if gaps is not None else np.zeros(n_live, dtype=bool)
        ended, codes = b.ends(
            k,
            d_goal,
            to_go,
            past,
            collided,
            live["tolerance"],
            live["limit"],
            ix,
            None if div is None else div[0],
        )
        live["x"], live["memory"] = new_x, mem_next
        ran = rows if who is None else rows[who]
        if codes is not None:
            new = np.full(n_live, _RUNNING, dtype=np.int8)
            new[ended] = codes
            ended &= running  # a finished robot's rows are not checked again
            outcome[rows[ended]] = new[ended]
            end_tick[rows[ended]] = k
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
            row = live["row"]
            row[:, _TARGET] = _kept(masked, run_col, target, 0.0)
            row[:, _RAW] = _kept(masked, run_col, raw, 0.0)
            row[:, _FILTERED] = _kept(masked, run_col, filtered, 0.0)
            row[:, _COMMAND], row[:, _STATE], row[:, _INDEX], row[:, mem_slot] = (
                command,
                new_x,
                ix,
                mem_next,
            )
            if full:
                log[:, r] = row
            else:
                log[rows, r] = row
            if not symbolic:
                c_log.put(r - 1, c_mem)
            f_log.put(r - 1, f_mem)
        if regather:
            scatter()
            rows = np.flatnonzero(active)
            gather()
        tick_seconds[k - 1] = time.perf_counter() - t0
        if acc is not None:
            acc.tick_time(ran, tick_seconds[k - 1])
    if live:
        scatter()
    ticks_logged = np.array(logged)
    n_logged = ticks_logged.size
    log = log[:, :n_logged]
    # A finished robot's log rows after its end: its state, look-ahead index and memory at
    # its end, zero commands and targets (a robot that ended at k = 0: as it started).
    for i in range(size):
        e = int(end_tick[i])
        after = int(np.searchsorted(ticks_logged, e, side="right"))  # first row past its end
        if after < n_logged:
            tail = log[i, after:]
            tail[:, : _STATE.start] = 0.0
            tail[:, _STATE] = state[i] if e > 0 else b.start[i]
            tail[:, _INDEX] = index[i] if e > 0 else 0
            tail[:, mem_slot] = memory[i] if e > 0 else memory0[i]
    by_time = log.transpose(1, 0, 2)
    n = n_logged - 1
    commands = by_time[1:]
    memory_logs = (
        dict(controller.unpack(commands[:, :, mem_slot])._asdict())
        if symbolic
        else c_log.trimmed(n)
    )
    return _Logs(
        ticks=k,
        states=by_time[:, :, _STATE],
        targets=commands[:, :, _TARGET],
        raw=commands[:, :, _RAW],
        filtered=commands[:, :, _FILTERED],
        commands=commands[:, :, _COMMAND],
        controller_memory=memory_logs,
        filter_memory=f_log.trimmed(n),
        target_index=commands[:, :, _INDEX].astype(int),
        outcome=outcome,
        end_tick=end_tick,
        tick_seconds=tick_seconds[:k],
        logged=ticks_logged,
        stage=stage,
        accumulator=acc,
    )


def _kept(masked: bool, live: NDArray[np.bool_], value: Any, otherwise: Any) -> Any:
    """``value`` on the live rows and ``otherwise`` on the finished ones, as a new array.

    Without ``masked`` every row is live: ``value`` copied (it may be a Function's buffer,
    overwritten by the next tick).
    """
    if masked:
        return np.where(live, value, otherwise)
    return np.array(value)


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
