"""What every navigation controller shares: the protocol, batched gains, the clamp."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import Any, NamedTuple, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.params import ControllerParams

__all__ = ["Controller", "NoMemory", "batch_gains", "clamp"]

M = TypeVar("M")
P = TypeVar("P", bound=ControllerParams)


class NoMemory(NamedTuple):
    """Memory of a controller that remembers nothing between ticks."""


class Controller(Protocol[M]):
    """A navigation controller: parameters only; its memory is passed in and returned.

    Attributes
    ----------
    name : str
        Registry key (``"p"``, ``"pid"``, ``"pp"``, ``"sm"``).
    dt : float
        Sample time the controller is discretised for [s].
    batch_size : int or None
        Number of robots its gains describe, or None when one gain set serves any batch.
    """

    name: str
    dt: float
    batch_size: int | None

    def init(self, n: int) -> M:
        """Memory for a batch of ``n`` robots before their first tick.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        M
            The controller's memory, one row per robot.
        """
        ...

    def step(
        self, state: NDArray[np.float64], target: NDArray[np.float64], memory: M
    ) -> tuple[NDArray[np.float64], M]:
        """Commands ``(n, 2)``, ``[v_cmd, ω_cmd]``, for states ``(n, 5)``, targets ``(n, 2)``.

        Parameters
        ----------
        state : ndarray, shape (n, 5)
            Robot states ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : ndarray, shape (n, 2)
            Targets (goal or look-ahead point) [m].
        memory : M
            The controller's memory from :meth:`init` or the previous tick.

        Returns
        -------
        command : ndarray, shape (n, 2)
            Commands ``[v_cmd, ω_cmd]`` [m/s, rad/s], before the clamp.
        memory : M
            The memory after this tick.
        """
        ...


def batch_gains(
    params: P | Sequence[P], params_type: type[P]
) -> tuple[tuple[P, ...], int | None, dict[str, Any]]:
    """Stack one or many gain sets into arrays with a leading robot axis.

    Parameters
    ----------
    params : ControllerParams or sequence of them
        One gain set for every robot, or one per robot (all of ``params_type``).
    params_type : type
        The expected parameter class.

    Returns
    -------
    params : tuple
        The gain sets.
    batch_size : int or None
        ``len(params)`` for a sequence, None for a single set.
    gains : dict
        ``{field: value}``; numeric fields are arrays of shape ``(n,)`` for a sequence and
        floats for a single set, so that either broadcasts against ``(n,)`` errors.
    """
    if isinstance(params, params_type):
        return (params,), None, {f.name: getattr(params, f.name) for f in fields(params)}  # type: ignore[arg-type]
    if isinstance(params, ControllerParams) or not isinstance(params, Sequence) or not params:
        raise ValueError(
            f"params must be a {params_type.__name__} or a non-empty sequence of them, "
            f"got {type(params).__name__}"
        )
    wrong = [p for p in params if not isinstance(p, params_type)]
    if wrong:
        raise ValueError(
            f"params must all be {params_type.__name__}, got {type(wrong[0]).__name__}"
        )
    seq = tuple(params)
    gains: dict[str, Any] = {}
    for f in fields(params_type):  # type: ignore[arg-type]
        values = [getattr(p, f.name) for p in seq]
        if isinstance(values[0], str):
            if len(set(values)) != 1:
                raise ValueError(
                    f"params.{f.name} must be the same for the whole batch, got {set(values)}"
                )
            gains[f.name] = values[0]
        else:
            gains[f.name] = np.asarray(values, dtype=float)
    return seq, len(seq), gains


def clamp(command: ArrayLike, v_max: ArrayLike, omega_max: ArrayLike) -> NDArray[np.float64]:
    """Clamp commands to ``|v| <= v_max`` and ``|ω| <= ω_max`` (SPEC §2).

    Parameters
    ----------
    command : array_like, shape (n, 2)
        ``[v_cmd, ω_cmd]`` [m/s, rad/s].
    v_max, omega_max : float or array_like, shape (n,)
        Symmetric limits [m/s, rad/s].

    Returns
    -------
    ndarray, shape (n, 2)
        The clamped commands.

    Examples
    --------
    >>> clamp([[1.5, -3.0], [0.2, 0.1], [float("nan"), float("inf")]], 1.0, 2.0)
    array([[ 1. , -2. ],
           [ 0.2,  0.1],
           [ 0. ,  2. ]])
    """
    cmd = np.asarray(command, dtype=float)
    v_lim = np.asarray(v_max, dtype=float)
    w_lim = np.asarray(omega_max, dtype=float)
    out = np.stack([np.clip(cmd[:, 0], -v_lim, v_lim), np.clip(cmd[:, 1], -w_lim, w_lim)], axis=1)
    # A NaN command is the stop, never passed on (SPEC §8); ±inf clip to the limits.
    return np.where(np.isnan(out), 0.0, out)


def check_batch(controller_batch: int | None, n: int, who: str) -> None:
    """Raise when a controller's gains were stacked for a different batch size."""
    if controller_batch is not None and controller_batch != n:
        raise ValueError(f"{who} holds gains for {controller_batch} robots, got a batch of {n}")
