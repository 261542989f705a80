"""The one symbolic model of the robot, its integrators and its linearisations.

The dynamics of SPEC (1)-(5) are written here, once, in CasADi. The RK4 and Euler steps,
the batched stepping of the simulator and the linearisations of the stability analysis are
all derived from :func:`build_model`; no other file writes ``v cos θ`` again.

Examples
--------
>>> model = build_model()
>>> step = rk4(model, dt=0.02)
>>> x = step([0, 0, 0, 1.0, 0], [1.0, 0], RobotParams().model_parameters)
>>> round(float(x[0]), 6)  # 1 m/s for 20 ms, the speed decaying slightly by drag
0.019981
"""

from __future__ import annotations

import functools
import hashlib
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import casadi as ca
import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.geometry import Input, State
from toolbox.params import RobotParams, check_dt

__all__ = [
    "BatchStep",
    "MappedFunction",
    "Model",
    "build_model",
    "check_model",
    "default_model",
    "euler",
    "linearize",
    "linearize_discrete",
    "model_key",
    "rk4",
    "step_size",
]

STATE_NAMES = ("x", "y", "theta", "v", "omega")
INPUT_NAMES = ("v_cmd", "omega_cmd")
PARAM_NAMES = ("k_act", "beta_lin", "beta_ang")


@dataclass(frozen=True, eq=False)
class Model:
    """The continuous-time model ``ẋ = f(x, u, p)`` of SPEC (1)-(5).

    Attributes
    ----------
    x, u, p : casadi.SX
        State (5), input (2) and parameter (3) symbols.
    xdot : casadi.SX
        The right-hand side, shape (5, 1).
    f : casadi.Function
        ``f(x, u, p) -> xdot``.
    state_names, input_names, param_names : tuple of str
        Names of the entries of ``x``, ``u`` and ``p``.
    """

    x: ca.SX
    u: ca.SX
    p: ca.SX
    xdot: ca.SX
    f: ca.Function
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    param_names: tuple[str, ...] = PARAM_NAMES

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickle through CasADi's serialisation (SX symbols do not pickle by themselves).

        A controller or a filter that holds its model crosses to worker processes; there
        the default model comes back as that process's :func:`default_model`.
        """
        return _restore_model, (
            self.f.serialize(),
            self.state_names,
            self.input_names,
            self.param_names,
        )


def _restore_model(
    f_text: str,
    state_names: tuple[str, ...],
    input_names: tuple[str, ...],
    param_names: tuple[str, ...],
) -> Model:
    """The model :meth:`Model.__reduce__` pickled: ``f`` deserialised, its symbols its own."""
    f = ca.Function.deserialize(f_text)
    names = (state_names, input_names, param_names)
    x, u, p = (ca.SX.sym(n, f.numel_in(i)) for i, n in enumerate(("x", "u", "p")))
    model = Model(x, u, p, f(x, u, p), f, *names)
    default = default_model()
    same_names = names == (default.state_names, default.input_names, default.param_names)
    if same_names and model_key(model) == model_key(default):
        return default
    return model


def _check_model(model: object, who: str) -> Model:
    """``model`` itself, or a TypeError naming ``who``'s parameter, the value and what fits.

    A name such as ``"unicycle"`` is the usual slip: a model is a :class:`Model` object, from
    :func:`build_model` or built alike, and there is no registry of them by name.
    """
    if not isinstance(model, Model):
        raise TypeError(
            f"{who}: model must be a toolbox.model.Model from build_model(), got "
            f"{type(model).__name__} {model!r:.60}"
        )
    return model


def check_model(model: object, who: str) -> Model:
    """The model an entry point runs on: ``model`` checked, or :func:`default_model` for None.

    The toolbox's laws, filters and analyses assume the state ``[x, y, θ, v, ω]``, the input
    ``[v_cmd, ω_cmd]`` and the parameters ``[k_act, β_lin, β_ang]``; a model of other sizes
    is refused here, before anything is built from it. The right-hand side itself may be any
    (another drag law, an extra lag folded into the same states, ...).

    Parameters
    ----------
    model : Model or None
        A user's model, or None for SPEC's (:func:`default_model`).
    who : str
        The entry point, named in the error (``"simulate"``, ...).

    Returns
    -------
    Model
        ``model``, or the default one.

    Raises
    ------
    TypeError
        When ``model`` is neither None nor a :class:`Model`.
    ValueError
        When its state, input or parameter sizes are not 5, 2 and 3, or its ``f`` does not
        map ``(x, u, p)`` to a 5-vector.

    Examples
    --------
    >>> check_model(None, "doc") is default_model()
    True
    """
    if model is None:
        return default_model()
    checked = _check_model(model, who)
    sizes = (checked.x.numel(), checked.u.numel(), checked.p.numel())
    expected = (len(STATE_NAMES), len(INPUT_NAMES), len(PARAM_NAMES))
    f = checked.f
    f_sizes = tuple(f.numel_in(i) for i in range(f.n_in())) if isinstance(f, ca.Function) else None
    f_out = f.numel_out(0) if isinstance(f, ca.Function) and f.n_out() >= 1 else None
    if sizes != expected or f_sizes != expected or f_out != expected[0]:
        raise ValueError(
            f"{who}: model must have 5 states [x, y, theta, v, omega], 2 inputs "
            f"[v_cmd, omega_cmd] and 3 parameters [k_act, beta_lin, beta_ang] (f(x, u, p) -> "
            f"xdot[5]), got x[{sizes[0]}], u[{sizes[1]}], p[{sizes[2]}], f inputs {f_sizes} "
            f"and output {f_out}"
        )
    return checked


@functools.lru_cache(maxsize=1)
def default_model() -> Model:
    """SPEC's model, :func:`build_model`, built once per process.

    The default of every entry point that takes a ``model``: a call without one runs on this
    very object, so its cached Functions are shared by every default caller.

    Returns
    -------
    Model
        The same object on every call.

    Examples
    --------
    >>> default_model() is default_model()
    True
    """
    return build_model()


#: Each model's digest, computed once and dropped with the model (a Model hashes by identity).
_DIGESTS: weakref.WeakKeyDictionary[Model, str] = weakref.WeakKeyDictionary()


def model_key(model: Model) -> str:
    """A key for caches of Functions built from ``model``: the digest of its ``f`` and ``xdot``.

    Two models with the same right-hand side (two calls of :func:`build_model`) share a key,
    two that differ in any operation of ``f`` never do, so a compiled step of one is never
    handed to the other.

    Parameters
    ----------
    model : Model
        Checked by :func:`check_model`.

    Returns
    -------
    str
        SHA-256 of the serialisations of ``model.f`` and of ``(x, u, p) -> xdot``, hexadecimal.

    Examples
    --------
    >>> model_key(build_model()) == model_key(default_model())
    True
    """
    digest = _DIGESTS.get(model)
    if digest is None:
        # f and the symbolic right-hand side both: the steps integrate f, the continuous
        # linearisation differentiates xdot.
        rhs = ca.Function("xdot", [model.x, model.u, model.p], [model.xdot])
        text = model.f.serialize() + "\n" + rhs.serialize()
        digest = _DIGESTS[model] = hashlib.sha256(text.encode()).hexdigest()
    return digest


def _check_function(
    function: object, who: str, what: str, kind: str = "a step from rk4() or euler()"
) -> ca.Function:
    """``function`` itself, or a TypeError naming ``who``'s parameter ``what`` and the value."""
    if not isinstance(function, ca.Function):
        raise TypeError(
            f"{who}: {what} must be a casadi.Function ({kind}), got "
            f"{type(function).__name__} {function!r:.60}"
        )
    return function


def build_model() -> Model:
    """Build the CasADi model of the differential-drive robot, SPEC (1)-(5).

    Unicycle kinematics with first-order velocity dynamics and linear drag::

        ẋ = v cos θ,  ẏ = v sin θ,  θ̇ = ω,
        v̇ = k_act (v_cmd - v) - β_lin v,  ω̇ = k_act (ω_cmd - ω) - β_ang ω.

    Returns
    -------
    Model
        Symbols, right-hand side and the function ``f(x, u, p) -> xdot`` with
        ``x = [x, y, θ, v, ω]``, ``u = [v_cmd, ω_cmd]``, ``p = [k_act, β_lin, β_ang]``.

    Examples
    --------
    >>> model = build_model()
    >>> model.f([0, 0, 0, 0, 0], [1.0, 0.0], [5.0, 0.1, 0.1])  # v̇ = k_act v_cmd at rest
    DM([0, 0, 0, 5, 0])
    """
    x = ca.SX.sym("x", len(STATE_NAMES))
    u = ca.SX.sym("u", len(INPUT_NAMES))
    p = ca.SX.sym("p", len(PARAM_NAMES))
    k_act, beta_lin, beta_ang = p[0], p[1], p[2]
    theta, v, omega = x[State.THETA], x[State.V], x[State.OMEGA]
    xdot = ca.vertcat(
        v * ca.cos(theta),  # (1)
        v * ca.sin(theta),  # (2)
        omega,  # (3)
        k_act * (u[Input.V_CMD] - v) - beta_lin * v,  # (4)
        k_act * (u[Input.OMEGA_CMD] - omega) - beta_ang * omega,  # (5)
    )
    f = ca.Function("f", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])
    return Model(x=x, u=u, p=p, xdot=xdot, f=f)


def rk4(model: Model, dt: float) -> ca.Function:
    """Classic fourth-order Runge-Kutta step with zero-order-hold input, SPEC (6).

    Parameters
    ----------
    model : Model
        From :func:`build_model`.
    dt : float
        Step [s] (SPEC: 0.02).

    Returns
    -------
    casadi.Function
        ``rk4(x, u, p) -> x_next``, ``u`` held constant over the step.

    Raises
    ------
    TypeError
        When ``model`` is not a :class:`Model` (a name such as ``"unicycle"`` is refused).
    ValueError
        When ``dt`` is not finite and > 0.

    Examples
    --------
    >>> step = rk4(build_model(), 0.02)
    >>> step.name(), step.name_in(), step.name_out()
    ('rk4', ['x', 'u', 'p'], ['x_next'])
    """
    _check_model(model, "rk4")
    h = check_dt(dt)
    x, u, p, f = model.x, model.u, model.p, model.f
    k1 = f(x, u, p)
    k2 = f(x + h / 2 * k1, u, p)
    k3 = f(x + h / 2 * k2, u, p)
    k4 = f(x + h * k3, u, p)
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"])


def euler(model: Model, dt: float) -> ca.Function:
    """Explicit Euler step ``x + dt f(x, u, p)``, for comparison with :func:`rk4`.

    Parameters
    ----------
    model : Model
        From :func:`build_model`.
    dt : float
        Step [s].

    Returns
    -------
    casadi.Function
        ``euler(x, u, p) -> x_next``.

    Raises
    ------
    TypeError
        When ``model`` is not a :class:`Model` (a name such as ``"unicycle"`` is refused).
    ValueError
        When ``dt`` is not finite and > 0.

    Examples
    --------
    >>> step = euler(build_model(), 0.5)
    >>> step([0, 0, 0, 1.0, 0], [1.0, 0], [5.0, 0.0, 0.0])
    DM([0.5, 0, 0, 1, 0])
    """
    _check_model(model, "euler")
    h = check_dt(dt)
    x, u, p = model.x, model.u, model.p
    x_next = x + h * model.f(x, u, p)
    return ca.Function("euler", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"])


class MappedFunction:
    """Evaluate a CasADi function on a batch of columns without copies through CasADi matrices.

    CasADi's ``Function.map(n)`` evaluates ``n`` instances in one call; its buffer interface
    reads and writes NumPy memory directly, which removes the DM conversions that otherwise
    dominate the cost of a small batched call. CasADi buffers are column-major, so a C-ordered
    ``(n, k)`` array is exactly the ``(k, n)`` matrix the mapped function expects. Every input
    and output of ``function`` must be a column vector, and every output dense.

    Parameters
    ----------
    function : casadi.Function
        Column-vector inputs and outputs.
    n : int
        Batch size.

    Examples
    --------
    >>> import casadi as ca
    >>> a = ca.SX.sym("a", 2)
    >>> norm = MappedFunction(ca.Function("norm", [a], [ca.norm_2(a)]), n=2)
    >>> norm(np.array([[3.0, 4.0], [6.0, 8.0]]))[0]
    array([[ 5.],
           [10.]])
    """

    def __init__(self, function: ca.Function, n: int) -> None:
        _check_function(function, type(self).__name__, "function", "of column vectors")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"{type(self).__name__} n must be an integer >= 1, got {n!r}")
        for i in range(function.n_in()):
            if function.size2_in(i) != 1:
                raise ValueError(
                    f"input {function.name_in(i)!r} of {function.name()} must be a column"
                )
        for i in range(function.n_out()):
            # The buffer interface writes structural nonzeros only: a sparse output would land
            # in the wrong places of a dense array.
            if not function.sparsity_out(i).is_dense():
                raise ValueError(
                    f"output {function.name_out(i)!r} of {function.name()} must be dense "
                    "(wrap it in casadi.densify)"
                )
        self.n = int(n)
        self.function = function.map(self.n)
        self._in = [np.zeros((self.n, function.size1_in(i))) for i in range(function.n_in())]
        self._out = [np.zeros((self.n, function.numel_out(i))) for i in range(function.n_out())]
        # CasADi's stubs declare a ``size`` argument that the binding itself does not accept
        # (it reads the size off the buffer), hence the untyped handle.
        buffer: Any
        buffer, self._evaluate = self.function.buffer()
        for i, array in enumerate(self._in):
            buffer.set_arg(i, memoryview(cast(Any, array)))
        for i, array in enumerate(self._out):
            buffer.set_res(i, memoryview(cast(Any, array)))
        self._buffer = buffer

    def __call__(self, *args: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """Evaluate every column once.

        Parameters
        ----------
        *args : ndarray, shape (n, k_i) or (k_i,)
            One array per input; a 1-D array is shared by the whole batch.

        Returns
        -------
        list of ndarray, shape (n, m_j)
            One new array per output (a matrix output is flattened column-major).
        """
        if len(args) != len(self._in):
            raise ValueError(
                f"{self.function.name()} takes {len(self._in)} inputs, got {len(args)}"
            )
        for i, (buf, arg) in enumerate(zip(self._in, args, strict=True)):
            a = np.asarray(arg, dtype=float)
            if a.shape not in (buf.shape, buf.shape[1:]):
                raise ValueError(
                    f"{self.function.name()}: input {self.function.name_in(i)!r} must have "
                    f"shape {buf.shape} (or {buf.shape[1:]}, shared by the batch), got {a.shape}"
                )
            buf[...] = a
        self._evaluate()
        return [out.copy() for out in self._out]

    @property
    def inputs(self) -> list[NDArray[np.float64]]:
        """The function's own input arrays ``(n, k_i)``: write into them, then :meth:`evaluate`."""
        return self._in

    @property
    def outputs(self) -> list[NDArray[np.float64]]:
        """The function's own output arrays ``(n, m_j)``, overwritten by :meth:`evaluate`."""
        return self._out

    def evaluate(self) -> None:
        """Evaluate in place: read :attr:`inputs`, write :attr:`outputs`, nothing copied.

        The cheapest call, for a loop that keeps its working arrays in the function's own
        buffers (the simulator's tick).
        """
        self._evaluate()

    def into(self, out: NDArray[np.float64], *args: NDArray[np.float64]) -> None:
        """Evaluate reading ``args`` and writing the first output in place, without copies.

        For large batches, where copying into and out of the function's own buffers costs
        more than binding the caller's arrays. The arrays must be C-ordered float64 of the
        exact shapes ``(n, k_i)`` and ``(n, m_0)``; the function must have one output.

        Parameters
        ----------
        out : ndarray, shape (n, m_0)
            Receives the output.
        *args : ndarray, shape (n, k_i)
            One array per input.
        """
        arrays = [*args, out]
        shapes = [buf.shape for buf in self._in] + [self._out[0].shape]
        if len(self._out) != 1 or len(args) != len(self._in):
            raise ValueError(f"{self.function.name()}.into needs one output and every input")
        for array, shape in zip(arrays, shapes, strict=True):
            if array.shape != shape or array.dtype != np.float64 or not array.flags.c_contiguous:
                raise ValueError(
                    f"{self.function.name()}.into: arrays must be C-ordered float64 of shape "
                    f"{shape}, got {array.shape} {array.dtype}"
                )
        for i, array in enumerate(args):
            self._buffer.set_arg(i, memoryview(cast(Any, array)))
        self._buffer.set_res(0, memoryview(cast(Any, out)))
        try:
            self._evaluate()
        finally:  # rebind the own buffers, so that __call__ keeps working
            for i, array in enumerate(self._in):
                self._buffer.set_arg(i, memoryview(cast(Any, array)))
            self._buffer.set_res(0, memoryview(cast(Any, self._out[0])))


class BatchStep(MappedFunction):
    """A step function ``(x, u, p) -> x_next`` mapped over a batch of robots.

    Parameters
    ----------
    step : casadi.Function
        ``(x, u, p) -> x_next`` as from :func:`rk4` or :func:`euler`.
    n : int
        Batch size.

    Examples
    --------
    >>> model = build_model()
    >>> batch = BatchStep(rk4(model, 0.02), n=2)
    >>> x = np.zeros((2, 5))
    >>> u = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> p = np.tile(RobotParams().model_parameters, (2, 1))
    >>> batch(x, u, p).shape
    (2, 5)
    """

    def __init__(self, step: ca.Function, n: int) -> None:
        super().__init__(_check_function(step, "BatchStep", "step"), n)

    def __call__(  # type: ignore[override]
        self, x: NDArray[np.float64], u: NDArray[np.float64], p: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Step every robot once.

        Parameters
        ----------
        x : ndarray, shape (n, 5)
            States.
        u : ndarray, shape (n, 2)
            Inputs, held over the step.
        p : ndarray, shape (n, 3) or (3,)
            Model parameters ``[k_act, β_lin, β_ang]`` per robot or shared.

        Returns
        -------
        ndarray, shape (n, 5)
            The next states (a new array).
        """
        return super().__call__(x, u, p)[0]


def _operating_point(
    x0: ArrayLike, u0: ArrayLike, robot: RobotParams
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    x = np.asarray(x0, dtype=float).reshape(-1)
    u = np.asarray(u0, dtype=float).reshape(-1)
    if x.shape != (len(STATE_NAMES),) or not np.all(np.isfinite(x)):
        raise ValueError(f"x0 must be 5 finite numbers [x, y, theta, v, omega], got {x0!r}")
    if u.shape != (len(INPUT_NAMES),) or not np.all(np.isfinite(u)):
        raise ValueError(f"u0 must be 2 finite numbers [v_cmd, omega_cmd], got {u0!r}")
    return x, u, robot.model_parameters


def _state_space(
    a: ca.DM, b: ca.DM, dt: float | None, names: Sequence[str], inputs: Sequence[str]
) -> control.StateSpace:
    n = len(names)
    kwargs = {"states": list(names), "inputs": list(inputs), "outputs": list(names)}
    if dt is None:
        return control.ss(
            np.asarray(a), np.asarray(b), np.eye(n), np.zeros((n, len(inputs))), **kwargs
        )
    return control.ss(
        np.asarray(a), np.asarray(b), np.eye(n), np.zeros((n, len(inputs))), dt, **kwargs
    )


def linearize(
    model: Model, x0: ArrayLike, u0: ArrayLike, robot: RobotParams | None = None
) -> control.StateSpace:
    """Continuous-time linearisation ``δẋ = A δx + B δu`` from CasADi Jacobians.

    Parameters
    ----------
    model : Model
        From :func:`build_model`.
    x0 : array_like, shape (5,)
        Operating state ``[x, y, θ, v, ω]``.
    u0 : array_like, shape (2,)
        Operating input ``[v_cmd, ω_cmd]``.
    robot : RobotParams, optional
        Supplies ``k_act``, ``β_lin`` and ``β_ang``; SPEC defaults when omitted.

    Returns
    -------
    control.StateSpace
        ``A = ∂f/∂x``, ``B = ∂f/∂u``, ``C = I``, ``D = 0``, with named states and inputs.

    Raises
    ------
    TypeError
        When ``model`` is not a :class:`Model`.
    ValueError
        When ``x0`` or ``u0`` is not finite numbers of the right count.

    Examples
    --------
    >>> sys = linearize(build_model(), [0, 0, 0, 0, 0], [0, 0])
    >>> float(sys.A[3, 3])  # -(k_act + beta_lin)
    -5.1
    """
    _check_model(model, "linearize")
    x, u, p = _operating_point(x0, u0, robot or RobotParams())
    jac = ca.Function(
        "jac_f",
        [model.x, model.u, model.p],
        [ca.jacobian(model.xdot, model.x), ca.jacobian(model.xdot, model.u)],
    )
    a, b = jac(x, u, p)
    return _state_space(a, b, None, model.state_names, model.input_names)


def step_size(step: ca.Function) -> float:
    """The sample time a discrete step of this model advances, measured from the step [s].

    With every model parameter 0 the velocity state ``v`` is constant, so ``x_next =
    x + dt v cos θ`` exactly for any consistent one-step method (RK4, Euler): at ``θ = 0``,
    ``v = 1`` the new ``x`` is ``dt``.

    Parameters
    ----------
    step : casadi.Function
        ``(x, u, p) -> x_next`` from :func:`rk4` or :func:`euler`.

    Returns
    -------
    float
        The step's ``dt`` [s].

    Examples
    --------
    >>> round(step_size(rk4(build_model(), 0.02)), 12)
    0.02
    """
    _check_function(step, "step_size", "step")
    x = np.zeros(len(STATE_NAMES))
    x[3] = 1.0  # v
    out = step(x, np.zeros(len(INPUT_NAMES)), np.zeros(len(PARAM_NAMES)))
    return float(np.asarray(out).ravel()[0])


def linearize_discrete(
    step: ca.Function,
    x0: ArrayLike,
    u0: ArrayLike,
    robot: RobotParams | None = None,
    *,
    dt: float | None = None,
) -> control.StateSpace:
    """Discrete-time linearisation of the very step that the simulator uses.

    Parameters
    ----------
    step : casadi.Function
        ``(x, u, p) -> x_next`` from :func:`rk4` or :func:`euler`.
    x0 : array_like, shape (5,)
        Operating state.
    u0 : array_like, shape (2,)
        Operating input.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    dt : float, optional
        The step's sample time [s], recorded in the returned system. A CasADi Function does
        not carry it, so it is measured from the step itself: with every model parameter 0
        the velocity state is constant and ``x_next = x + dt v`` exactly for RK4 and Euler.
        When given it must match that measurement; omitted, the measurement is used.

    Returns
    -------
    control.StateSpace
        ``A_d = ∂step/∂x``, ``B_d = ∂step/∂u``, ``C = I``, ``D = 0``, sample time ``dt``.

    Examples
    --------
    >>> model = build_model()
    >>> sys = linearize_discrete(rk4(model, 0.02), [0] * 5, [0, 0], dt=0.02)
    >>> sys.dt, round(float(sys.A[3, 3]), 6)  # ≈ exp(-(k_act + beta_lin) dt)
    (0.02, 0.90303)
    """
    x, u, p = _operating_point(x0, u0, robot or RobotParams())
    if not isinstance(step, ca.Function):
        raise TypeError(f"step must be a casadi.Function from rk4() or euler(), got {step!r:.60}")
    sizes = tuple(step.size1_in(i) for i in range(step.n_in()))
    if sizes != (len(STATE_NAMES), len(INPUT_NAMES), len(PARAM_NAMES)):
        raise ValueError(f"step must take (x[5], u[2], p[3]), got input sizes {sizes}")
    measured = step_size(step)
    h = measured if dt is None else check_dt(dt)
    if abs(h - measured) > 1e-9 * max(measured, 1.0):
        raise ValueError(
            f"dt = {h!r} s does not match the step, which advances {measured:.6g} s: the "
            "Jacobians are those of the step, so the system must carry its sample time"
        )
    xs, us, ps = (ca.SX.sym(n, step.size1_in(i)) for i, n in enumerate(("x", "u", "p")))
    out = step(xs, us, ps)
    jac = ca.Function("jac_step", [xs, us, ps], [ca.jacobian(out, xs), ca.jacobian(out, us)])
    a, b = jac(x, u, p)
    return _state_space(a, b, h, STATE_NAMES, INPUT_NAMES)
