"""Every controller law written once, as a CasADi Function, and run through it.

A navigation controller of SPEC §3 is a discrete-time system::

    (raw, memory_next) = law(x, target, memory, gains)          command = clamp(raw)

Each controller class writes :meth:`SymbolicController.expressions` once, in CasADi; this
module turns it into the Function ``(x[5], target[2], memory[m], gains[g], limits[2]) ->
(raw[2], command[2], memory_next[m])`` (SPEC §2's clamp included, ``limits`` being
``[v_max, ω_max]``), which

* the simulator maps over the batch, gains per robot as inputs (:mod:`toolbox.simulate`);
* ``step`` evaluates for users of the controller objects, packing the NamedTuple memory into
  the Function's memory vector and back;
* the stability analysis differentiates (:mod:`toolbox.linear`): the loop is the Jacobian of
  the code that runs.

The memory vector is the NamedTuple's fields, flattened in order (a boolean or integer field
is carried as a float of the same value).

The errors (7)-(8) are written here in CasADi exactly as :func:`toolbox.geometry.tracking_errors`
computes them in NumPy (``hypot``, ``atan2``, the same wrap), so a law's result matches a
NumPy evaluation of it to the last bit except where libm's ``atan2`` and ``sin`` differ from
NumPy's vectorised ones (by one unit in the last place, for a few per cent of arguments).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from toolbox.cache import cached
from toolbox.codegen import compile_function
from toolbox.controllers.base import batch_gains, check_batch
from toolbox.geometry import State
from toolbox.model import MappedFunction
from toolbox.params import DT, ControllerParams, check_dt, gain_box

__all__ = [
    "LAW_INPUTS",
    "LAW_OUTPUTS",
    "ApproachLaw",
    "SymbolicController",
    "clamp_expression",
    "error_expressions",
    "wrap_expression",
]

#: Inputs and outputs of every law Function, in order.
LAW_INPUTS = ("x", "target", "memory", "gains", "limits")
LAW_OUTPUTS = ("raw", "command", "memory_next")


def wrap_expression(angle: ca.SX) -> ca.SX:
    """Wrap to ``[-π, π)`` as :func:`toolbox.geometry.wrap_angle` does, in CasADi.

    An angle already in range is returned exactly; otherwise NumPy's floored modulo,
    ``fmod`` shifted into ``[0, 2π)``, is reproduced operation for operation. The derivative
    is 1 everywhere but at the wrap itself.
    """
    two_pi = 2.0 * math.pi
    m = ca.fmod(angle + math.pi, two_pi)
    m = ca.if_else(m < 0, m + two_pi, m)
    inside = ca.logic_and(angle >= -math.pi, angle < math.pi)
    return ca.if_else(inside, angle, m - math.pi)


def error_expressions(x: ca.SX, target: ca.SX | ca.DM) -> tuple[ca.SX, ca.SX]:
    """Distance and heading error of SPEC (7)-(8), ``d = hypot(Δx, Δy)``, ``α = wrap(...)``.

    Parameters
    ----------
    x : casadi.SX, shape (5, 1)
        ``[x, y, θ, v, ω]``.
    target : casadi.SX or casadi.DM, shape (2, 1)
        ``[x_t, y_t]`` [m].

    Returns
    -------
    d, alpha : casadi.SX
        [m] and [rad].

    Examples
    --------
    >>> x, t = ca.SX.sym("x", 5), ca.SX.sym("t", 2)
    >>> f = ca.Function("e", [x, t], [*error_expressions(x, t)])
    >>> [round(float(v), 4) for v in f([0, 0, 0, 0, 0], [1, 1])]
    [1.4142, 0.7854]
    """
    dx = target[0] - x[State.X]
    dy = target[1] - x[State.Y]
    return ca.hypot(dx, dy), wrap_expression(ca.atan2(dy, dx) - x[State.THETA])


def clamp_expression(raw: ca.SX, limits: ca.SX) -> ca.SX:
    """SPEC §2's clamp ``|v| <= v_max``, ``|ω| <= ω_max``, as :func:`~toolbox.controllers.clamp`.

    A NaN reads as 0, the stop: C's ``fmax(NaN, -v_max)`` is ``-v_max``, so the bare clamp
    would turn a NaN command into full reverse. ``x <= inf`` is false only for NaN (CasADi
    does not simplify it away, as it does ``x == x``).
    """
    return ca.vertcat(
        *(
            ca.if_else(raw[i] <= ca.inf, ca.fmin(ca.fmax(raw[i], -limits[i]), limits[i]), 0.0)
            for i in range(2)
        )
    )


@dataclass(frozen=True)
class ApproachLaw:
    """What the coupled approach analysis (:mod:`toolbox.linear.approach`) needs of a law.

    Attributes
    ----------
    gains : tuple of str
        The two gains the analysis varies (the axes of its maps), the others at SPEC's
        defaults.
    memory : tuple of float
        The law's memory vector near the goal (empty for a static law).
    suffix : str
        Appended to the law's name to name the approach law (``"_drive"``: the state
        machine's ``sm_drive``).
    """

    gains: tuple[str, ...]
    memory: tuple[float, ...] = ()
    suffix: str = ""


class SymbolicController(ABC):
    """Base of the controllers: gains, memory protocol and batch semantics around one law.

    Subclasses set :attr:`name`, :attr:`params_type`, :attr:`memory_type` and
    :attr:`memory_widths`, and write :meth:`expressions` once.

    Parameters
    ----------
    params : ControllerParams or sequence of them, optional
        One gain set for every robot, or one per robot (string fields, which choose a variant
        of the law, must agree across the batch); SPEC defaults when omitted.
    dt : float
        Sample time [s] the law is discretised for.
    """

    name: ClassVar[str]
    params_type: ClassVar[type[ControllerParams]]
    memory_type: ClassVar[type[Any]]
    #: Width of each memory field in the packed vector, in field order.
    memory_widths: ClassVar[tuple[int, ...]] = ()

    # ------------------------------------------------ what the analysis and budget read
    # Declared here, where the law is written, and read through the registry
    # (:func:`toolbox.controllers.analysed_laws`): nothing else lists the controllers.
    #: The laws the analysis reads: suffix of the law's name (``""``: the registry name
    #: itself) -> the string fields of the parameter set that choose it (pure pursuit:
    #: ``{"_seed": {"steering": "seed"}, "_curvature": {"steering": "curvature"}}``).
    analysed_variants: ClassVar[dict[str, dict[str, str]]] = {"": {}}
    #: The channels the law closes around the operating point (``"linear"``, ``"angular"``).
    channels: ClassVar[tuple[str, ...]] = ("linear", "angular")
    #: Modes of the operating point, the first the one the prediction reads (the state
    #: machine: ``("drive", "turn")``); empty for a law without modes.
    modes: ClassVar[tuple[str, ...]] = ()
    #: The near-goal law of the coupled approach analysis, or None when it has none.
    approach: ClassVar[ApproachLaw | None] = None
    #: Whether the validation also samples points near the predicted class boundaries (not
    #: where the prediction cannot vary over the box).
    validation_boundary: ClassVar[bool] = True
    #: Wall time per robot and tick [s] and memory per robot besides the logs [bytes], for
    #: :mod:`toolbox.budget`; None: taken at the dearest registered controller.
    tick_seconds: ClassVar[float | None] = None
    robot_bytes: ClassVar[int | None] = None

    @classmethod
    def validation_box(cls) -> dict[str, tuple[float, float]]:
        """The gain box the nonlinear validation samples: SPEC's ranges of the parameters.

        Returns
        -------
        dict of str to (float, float)
            Each ranged gain's ``(low, high)``, in field order.
        """
        return gain_box(cls.params_type)

    @classmethod
    def operating_point(
        cls,
        n: int,
        gains: dict[str, NDArray[np.float64]],
        mode: str | None,
        distance: float | None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Distance and heading error of the channels' operating point, per gain point.

        The robot at rest, the target ``d`` straight ahead (heading error ``α``); by default
        ``d = 1`` m and ``α = 0``. A law whose small-signal loop depends on where it is read
        (pure pursuit's near-goal region, the state machine's mode) overrides this.

        Parameters
        ----------
        n : int
            Number of gain points ``N``.
        gains : dict of str to ndarray, shape (N,)
            The numeric gains by name, one entry per point.
        mode : str or None
            One of :attr:`modes`, or None.
        distance : float or None
            A distance asked for [m], where the law reads one.

        Returns
        -------
        d, alpha : ndarray, shape (N,)
            [m] and [rad].
        """
        return np.ones(n), np.zeros(n)

    def __init__(
        self, params: ControllerParams | Sequence[ControllerParams] | None = None, dt: float = DT
    ) -> None:
        self.params, self.batch_size, self.gains = batch_gains(
            self.params_type() if params is None else params, self.params_type
        )
        self.dt = check_dt(dt, f"{type(self).__name__} dt")
        names = [f.name for f in fields(self.params_type)]  # type: ignore[arg-type]
        #: Numeric gains, the law's ``gains`` input, in this order.
        self.gain_names: tuple[str, ...] = tuple(
            n for n in names if not isinstance(self.gains[n], str)
        )
        #: String fields: which variant of the law (for example pure pursuit's steering).
        self.variant: tuple[str, ...] = tuple(
            str(self.gains[n]) for n in names if isinstance(self.gains[n], str)
        )
        columns = [np.asarray(self.gains[n], dtype=float) for n in self.gain_names]
        matrix = np.stack(np.broadcast_arrays(*columns), axis=-1)
        #: Gains per robot ``(n, g)``, or shared ``(g,)``.
        self.gain_matrix: NDArray[np.float64] = np.ascontiguousarray(matrix)

    # ---------------------------------------------------------------- the one definition
    @classmethod
    @abstractmethod
    def expressions(
        cls,
        x: ca.SX,
        target: ca.SX,
        memory: ca.SX,
        gains: dict[str, ca.SX],
        dt: float,
        variant: tuple[str, ...],
    ) -> tuple[ca.SX, ca.SX]:
        """The law: ``(raw command[2], next memory[m])`` as CasADi expressions.

        Parameters
        ----------
        x : casadi.SX, shape (5,)
            State ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : casadi.SX, shape (2,)
            Target point [m].
        memory : casadi.SX, shape (m,)
            The packed memory vector (``m = memory_size``).
        gains : dict of str to casadi.SX
            The gains by name (``gain_names``), symbols of the batched Function.
        dt : float
            Sample time the law is discretised for [s].
        variant : tuple of str
            Static choices of the parameter set (``steering``, say) that shape the law.

        Returns
        -------
        raw : casadi.SX, shape (2,)
            The command ``[v_cmd, ω_cmd]`` before the clamp [m/s, rad/s].
        memory : casadi.SX, shape (m,)
            The next memory.
        """

    # ---------------------------------------------------------------- derived
    @property
    def memory_size(self) -> int:
        """Length ``m`` of the packed memory vector."""
        return sum(self.memory_widths)

    @property
    def law_key(self) -> tuple[Any, ...]:
        """What identifies the law Function: class, sample time and variant."""
        # The class itself, not its name: a class redefined under the same name (a notebook
        # cell run again, a subclass that keeps the name) has a law of its own.
        return (type(self), self.dt, self.variant)

    @property
    def law(self) -> ca.Function:
        """``(x, target, memory, gains, limits) -> (raw, command, memory_next)``, CasADi VM."""
        return cached(("law", *self.law_key), self._build_law)

    def _build_law(self) -> ca.Function:
        x = ca.SX.sym("x", 5)
        target = ca.SX.sym("target", 2)
        memory = ca.SX.sym("memory", self.memory_size)
        g = ca.SX.sym("gains", len(self.gain_names))
        limits = ca.SX.sym("limits", 2)
        named = {n: g[i] for i, n in enumerate(self.gain_names)}
        raw, nxt = self.expressions(x, target, memory, named, self.dt, self.variant)
        raw = ca.densify(ca.vertcat(raw[0], raw[1]))
        nxt = ca.densify(ca.vertcat(*[nxt[i] for i in range(self.memory_size)]))
        return ca.Function(
            f"law_{self.name}",
            [x, target, memory, g, limits],
            [raw, ca.densify(clamp_expression(raw, limits)), nxt],
            list(LAW_INPUTS),
            list(LAW_OUTPUTS),
        )

    def compiled_law(self, backend: str = "auto") -> tuple[ca.Function, str]:
        """The law as C where a compiler is found (``backend="auto"``), else the VM.

        Parameters
        ----------
        backend : {"auto", "c", "vm"}
            As ``SimParams.backend``: C when a compiler is found, C or fail, the VM.

        Returns
        -------
        function : casadi.Function
            The law, compiled or as CasADi's virtual machine runs it.
        path : {"c", "vm"}
            Which one ran.
        """
        if backend not in ("auto", "c", "vm"):
            raise ValueError(f"backend must be 'auto', 'c' or 'vm', got {backend!r}")
        if backend == "vm":
            return self.law, "vm"
        law = self.law
        fast = cached(("compiled_law", *self.law_key), lambda: compile_function(law))
        if fast is None:
            if backend == "c":
                raise ValueError("backend 'c' needs a C compiler; none was found (set $CC)")
            return self.law, "vm"
        return fast, "c"

    @abstractmethod
    def init(self, n: int) -> Any:
        """Memory for a batch of ``n`` robots before their first tick.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        memory_type
            The controller's memory, one row per robot.
        """

    def pack(self, memory: Any, n: int) -> NDArray[np.float64]:
        """The NamedTuple memory of ``n`` robots as the law's memory matrix ``(n, m)``.

        Parameters
        ----------
        memory : memory_type
            The memory, each field with the batch on its first axis.
        n : int
            Number of robots.

        Returns
        -------
        ndarray, shape (n, m)
            The fields side by side, as floats, ``m = memory_size``.
        """
        if self.memory_size == 0:
            return np.zeros((n, 0))
        cols = [np.asarray(v, dtype=float).reshape(n, -1) for v in memory]
        return np.ascontiguousarray(np.concatenate(cols, axis=1))

    def unpack(self, packed: NDArray[np.float64]) -> Any:
        """The law's memory matrix ``(..., m)`` as the NamedTuple (original dtypes).

        Parameters
        ----------
        packed : ndarray, shape (..., m)
            Memory matrices as :meth:`pack` makes them (or as the simulator logs them).

        Returns
        -------
        memory_type
            The memory, each field in its own dtype.
        """
        out = []
        start = 0
        defaults = self.init(1)
        for width, template in zip(self.memory_widths, defaults, strict=True):
            part = packed[..., start : start + width]
            start += width
            if np.asarray(template).ndim == 1:
                part = part[..., 0]
            out.append(part.astype(np.asarray(template).dtype, copy=False))
        return self.memory_type(*out)

    def step(
        self, state: NDArray[np.float64], target: NDArray[np.float64], memory: Any
    ) -> tuple[NDArray[np.float64], Any]:
        """Commands ``(n, 2)``, before the clamp, for states ``(n, 5)`` and targets ``(n, 2)``.

        Parameters
        ----------
        state : ndarray, shape (n, 5)
            ``[x, y, θ, v, ω]``.
        target : ndarray, shape (n, 2) or (2,)
            Goal or look-ahead point [m].
        memory : NamedTuple
            From :meth:`init` or the previous step.

        Returns
        -------
        command : ndarray, shape (n, 2)
            ``[v_cmd, ω_cmd]``, the law's raw output (the simulator clamps it).
        memory : NamedTuple
            The next memory.
        """
        who = type(self).__name__
        state = np.asarray(state, dtype=float)
        if state.ndim != 2 or state.shape[1] != 5:
            raise ValueError(f"{who}.step: state must have shape (n, 5), got {state.shape}")
        n = state.shape[0]
        tgt = np.asarray(target, dtype=float)
        if tgt.shape not in ((n, 2), (2,)):
            raise ValueError(
                f"{who}.step: target must have shape ({n}, 2) or (2,), got {tgt.shape}"
            )
        for name, value in zip(self.memory_type._fields, memory, strict=True):
            rows = np.shape(value)[:1]
            if rows != (n,):
                raise ValueError(
                    f"{who}.step: memory.{name} is for {rows[0] if rows else 'no'} robots, the "
                    f"state for {n}; call init({n}) for this batch"
                )
        check_batch(self.batch_size, n, who)
        law = self.law
        fn = cached(("mapped_law", *self.law_key, n), lambda: MappedFunction(law, n))
        packed = self.pack(memory, n)
        raw, _, nxt = fn(
            state,
            np.broadcast_to(tgt, (n, 2)),
            packed,
            self.gain_matrix,
            np.array([np.inf, np.inf]),
        )
        return raw, (self.unpack(nxt) if self.memory_size else memory)
