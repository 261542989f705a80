"""The tick's CasADi Functions: law, clamp and RK4 step, built and compiled once per key."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca

from toolbox.codegen import compile_function
from toolbox.controllers.law import clamp_expression
from toolbox.model import MappedFunction, build_model, rk4


class _TickFunctions:
    """The tick's CasADi Functions for one controller law, sample time and backend.

    ``fused`` is the whole tick when no filter sits in the loop: law and clamp, the identity
    filter, the clamp again and the RK4 step, and the distance to the goal from the new state,
    in one call: ``(x, target, memory, gains, limits, p, goal) -> [raw, seen, command,
    x_next, memory_next, d_goal]`` stacked in one row per robot. With a filter the tick is
    split around it: ``pre`` ``(x, target, memory, gains, limits) -> [raw, seen,
    memory_next]`` and ``post`` ``(filtered, limits, x, p, goal) -> [command, x_next,
    d_goal]``. ``seen`` is the command the filter is handed: the clamped law output, or the
    raw one when ``SimParams.clamp_before_filter`` is off.
    """

    def __init__(
        self,
        law: ca.Function | None,
        memory_size: int,
        dt: float,
        clamp_first: bool,
        backend: str,
        n_obstacles: int = 0,
    ) -> None:
        step = rk4(build_model(), dt)
        x, target = ca.SX.sym("x", 5), ca.SX.sym("target", 2)
        limits, p, goal = ca.SX.sym("limits", 2), ca.SX.sym("p", 3), ca.SX.sym("goal", 2)
        filtered = ca.SX.sym("filtered", 2)

        def after_filter(cmd: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
            # SPEC §7 after the filter: the clamp, the RK4 step, the distance to the goal.
            clamped_cmd = clamp_expression(cmd, limits)
            nxt = step(x, clamped_cmd, p)
            return clamped_cmd, nxt, ca.hypot(goal[0] - nxt[0], goal[1] - nxt[1])

        world = ca.SX.sym("world", 3 * n_obstacles)
        radius = ca.SX.sym("radius")

        def gap(x_next: ca.SX) -> ca.SX:
            # The collision check: the clearance of SPEC §7, as toolbox.world computes it
            # (radius-0 circles are padding).
            c = ca.reshape(world, 3, n_obstacles)
            gaps = [
                ca.if_else(
                    c[2, j] > 0,
                    ca.hypot(c[0, j] - x_next[0], c[1, j] - x_next[1]) - c[2, j],
                    math.inf,
                )
                for j in range(n_obstacles)
            ]
            return ca.mmin(ca.vertcat(*gaps)) - radius

        post_in, post_out = [filtered, limits, x, p, goal], list(after_filter(filtered))
        if n_obstacles:
            post_in += [world, radius]
            post_out.append(gap(post_out[1]))
        functions = {
            "post": ca.Function("tick_post", post_in, [ca.densify(ca.vertcat(*post_out))]),
        }
        if law is not None:  # a controller written in CasADi; a hand-written one runs as is
            memory = ca.SX.sym("memory", memory_size)
            gains = ca.SX.sym("gains", law.size1_in(3))
            raw, clamped, memory_next = law(x, target, memory, gains, limits)
            seen = clamped if clamp_first else raw
            command, x_next, d_goal = after_filter(seen)  # the identity filter
            inputs = [x, target, memory, gains, limits, p, goal]
            outputs = [raw, seen, command, x_next, memory_next, d_goal]
            if n_obstacles:
                inputs += [world, radius]
                outputs.append(gap(x_next))
            functions["fused"] = ca.Function(
                "tick_fused", inputs, [ca.densify(ca.vertcat(*outputs))]
            )
            functions["pre"] = ca.Function(
                "tick_pre",
                [x, target, memory, gains, limits],
                [ca.densify(ca.vertcat(raw, seen, memory_next))],
            )
        self.path = "vm"
        if backend != "vm":
            compiled = {k: compile_function(f) for k, f in functions.items()}
            if all(f is not None for f in compiled.values()):
                functions = {k: f for k, f in compiled.items() if f is not None}
                self.path = "c"
            elif backend == "c":
                raise ValueError("SimParams.backend = 'c' needs a C compiler; none was found")
        self.functions = functions
        self._mapped: dict[tuple[str, int], MappedFunction] = {}

    def mapped(self, kind: str, n: int) -> MappedFunction:
        """``kind`` mapped over ``n`` robots (built once per size)."""
        key = (kind, n)
        if key not in self._mapped:
            self._mapped[key] = MappedFunction(self.functions[kind], n)
        return self._mapped[key]


_TICKS: dict[tuple[Any, ...], _TickFunctions] = {}
_FUSED_INPUTS = ("x", "target", "memory", "gains", "limits", "p", "goal")


def _tick_functions(
    controller: Any, dt: float, clamp_first: bool, backend: str, n_obstacles: int = 0
) -> _TickFunctions:
    # Building and compiling the Functions costs milliseconds to a second; sweeps reuse them.
    law_key = None if controller is None else controller.law_key
    key = (law_key, dt, clamp_first, backend, n_obstacles)
    if key not in _TICKS:
        if len(_TICKS) > 32:
            _TICKS.clear()
        _TICKS[key] = (
            _TickFunctions(None, 0, dt, clamp_first, backend, n_obstacles)
            if controller is None
            else _TickFunctions(
                controller.law, controller.memory_size, dt, clamp_first, backend, n_obstacles
            )
        )
    return _TICKS[key]


def _bucket(n: int, size: int) -> int:
    """Rows a compacted batch of ``n`` live robots is computed on.

    ``n`` rounded up to a multiple of an eighth of its power of two (at most 12.5 % of the
    rows are padding), and at most ``size``: a sweep builds a few dozen mapped Functions,
    not one per count of live robots.
    """
    grain = max(1 << max(n.bit_length() - 4, 0), 1)
    return min(size, -(-n // grain) * grain)
