"""The tick's CasADi Functions: law, clamp and RK4 step, built and compiled once per key.

The Functions hold no geometry: the collision check runs on the new states afterwards, with
the obstacles as arrays (:func:`toolbox.kernels.clearances`), so one build serves every
world. Their inputs and outputs are named (CasADi's ``name_in`` and ``name_out``, listed in
:data:`INPUTS` and :data:`OUTPUTS`); :class:`Mapped` hands them over by those names, so no
caller counts positions in a row.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.cache import cached
from toolbox.codegen import compile_function, find_compiler
from toolbox.controllers.law import clamp_expression
from toolbox.model import MappedFunction, Model, default_model, model_key, rk4

#: Each tick Function's inputs, in order.
INPUTS: dict[str, tuple[str, ...]] = {
    "fused": ("x", "target", "memory", "gains", "limits", "p", "goal"),
    "pre": ("x", "target", "memory", "gains", "limits"),
    "post": ("filtered", "limits", "x", "p", "goal"),
}
#: Each tick Function's outputs, in order.
OUTPUTS: dict[str, tuple[str, ...]] = {
    "fused": ("raw", "seen", "command", "x_next", "memory_next", "d_goal"),
    "pre": ("raw", "seen", "memory_next"),
    "post": ("command", "x_next", "d_goal"),
}


class Mapped:
    """A tick Function mapped over a bucket of robots, its buffers by name.

    ``inputs["x"]`` is the ``(rows, 5)`` array the Function reads its states from,
    ``outputs["x_next"]`` the one it writes the new states to; :meth:`evaluate` runs it in
    place.

    Parameters
    ----------
    function : casadi.Function
        One of the tick Functions, its inputs and outputs named.
    rows : int
        Rows it is mapped over.
    """

    def __init__(self, function: ca.Function, rows: int) -> None:
        self.rows = rows
        self._mapped = MappedFunction(function, rows)
        self.inputs: dict[str, NDArray[np.float64]] = dict(
            zip(function.name_in(), self._mapped.inputs, strict=True)
        )
        self.outputs: dict[str, NDArray[np.float64]] = dict(
            zip(function.name_out(), self._mapped.outputs, strict=True)
        )

    def evaluate(self) -> None:
        """Evaluate in place: read :attr:`inputs`, write :attr:`outputs`."""
        self._mapped.evaluate()


class _TickFunctions:
    """The tick's CasADi Functions for one controller law, sample time and backend.

    ``fused`` is the whole tick when no filter sits in the loop: law and clamp, the identity
    filter, the clamp again and the RK4 step, and the distance to the goal from the new state,
    in one call: ``(x, target, memory, gains, limits, p, goal) -> (raw, seen, command,
    x_next, memory_next, d_goal)``. With a filter the tick is split around it: ``pre``
    ``(x, target, memory, gains, limits) -> (raw, seen, memory_next)`` and ``post``
    ``(filtered, limits, x, p, goal) -> (command, x_next, d_goal)``. ``seen`` is the command
    the filter is handed: the clamped law output, or the raw one when
    ``SimParams.clamp_before_filter`` is off.
    """

    def __init__(
        self,
        law: ca.Function | None,
        memory_size: int,
        dt: float,
        clamp_first: bool,
        backend: str,
        model: Model,
    ) -> None:
        step = rk4(model, dt)
        x, target = ca.SX.sym("x", 5), ca.SX.sym("target", 2)
        limits, p, goal = ca.SX.sym("limits", 2), ca.SX.sym("p", 3), ca.SX.sym("goal", 2)
        filtered = ca.SX.sym("filtered", 2)
        symbols = {"x": x, "target": target, "limits": limits, "p": p, "goal": goal}
        symbols["filtered"] = filtered

        def after_filter(cmd: ca.SX) -> dict[str, ca.SX]:
            # SPEC §7 after the filter: the clamp, the RK4 step, the distance to the goal.
            clamped_cmd = clamp_expression(cmd, limits)
            nxt = step(x, clamped_cmd, p)
            d_goal = ca.hypot(goal[0] - nxt[0], goal[1] - nxt[1])
            return {"command": clamped_cmd, "x_next": nxt, "d_goal": d_goal}

        def function(kind: str, values: dict[str, ca.SX]) -> ca.Function:
            return ca.Function(
                f"tick_{kind}",
                [symbols[name] for name in INPUTS[kind]],
                [ca.densify(values[name]) for name in OUTPUTS[kind]],
                list(INPUTS[kind]),
                list(OUTPUTS[kind]),
            )

        functions = {"post": function("post", after_filter(filtered))}
        if law is not None:  # a controller written in CasADi; a hand-written one runs as is
            symbols["memory"] = memory = ca.SX.sym("memory", memory_size)
            symbols["gains"] = gains = ca.SX.sym("gains", law.size1_in(3))
            raw, clamped, memory_next = law(x, target, memory, gains, limits)
            seen = clamped if clamp_first else raw
            law_out = {"raw": raw, "seen": seen, "memory_next": memory_next}
            # The identity filter: the law's output goes straight to the clamp and the step.
            functions["fused"] = function("fused", {**law_out, **after_filter(seen)})
            functions["pre"] = function("pre", law_out)
        # Compiled to C on first use, each kind alone: a run without a filter compiles the
        # fused Function only, a run with one the pre and post Functions.
        self.path = "vm"
        if backend != "vm":
            if find_compiler() is not None:
                self.path = "c"
            elif backend == "c":
                raise ValueError("SimParams.backend = 'c' needs a C compiler; none was found")
        self._symbolic = functions
        self._functions: dict[str, ca.Function] = {}
        self._mapped: dict[tuple[str, int], Mapped] = {}

    def function(self, kind: str) -> ca.Function:
        """The Function ``kind`` (``fused``, ``pre`` or ``post``), compiled when it runs C."""
        if kind not in self._functions:
            function = self._symbolic[kind]
            if self.path == "c":
                function = compile_function(function) or function
            self._functions[kind] = function
        return self._functions[kind]

    def mapped(self, kind: str, n: int) -> Mapped:
        """``kind`` mapped over ``n`` robots (built once per size)."""
        key = (kind, n)
        if key not in self._mapped:
            self._mapped[key] = Mapped(self.function(kind), n)
        return self._mapped[key]


def _tick_functions(
    controller: Any, dt: float, clamp_first: bool, backend: str, model: Model | None = None
) -> _TickFunctions:
    # Building and compiling the Functions costs milliseconds to a second; sweeps reuse them.
    # Nothing of the world is in them: one build serves every world. The model's digest is in
    # the key: two models never share a compiled step.
    model = default_model() if model is None else model
    law_key = None if controller is None else controller.law_key
    key = ("tick", law_key, dt, clamp_first, backend, model_key(model))
    if controller is None:
        return cached(key, lambda: _TickFunctions(None, 0, dt, clamp_first, backend, model))
    law, size = controller.law, controller.memory_size
    return cached(key, lambda: _TickFunctions(law, size, dt, clamp_first, backend, model))


def _bucket(n: int, size: int) -> int:
    """Rows a compacted batch of ``n`` live robots is computed on.

    ``n`` rounded up to a multiple of an eighth of its power of two (at most 12.5 % of the
    rows are padding), and at most ``size``: a sweep builds a few dozen mapped Functions,
    not one per count of live robots.
    """
    grain = max(1 << max(n.bit_length() - 4, 0), 1)
    return min(size, -(-n // grain) * grain)
