"""Navigation controllers of SPEC §3 and their registry by name."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from toolbox.controllers.base import Controller, NoMemory, batch_gains, clamp
from toolbox.controllers.mpc import MPC_STATUSES, MPCController, MPCMemory
from toolbox.controllers.p import PController
from toolbox.controllers.pid import PIDController, PIDMemory
from toolbox.controllers.pure_pursuit import PurePursuit
from toolbox.controllers.state_machine import Mode, StateMachine, StateMachineMemory
from toolbox.params import (
    DT,
    ControllerParams,
    MPCParams,
    PIDParams,
    PParams,
    PurePursuitParams,
    StateMachineParams,
)

__all__ = [
    "CONTROLLERS",
    "MPC_STATUSES",
    "SEED_CONTROLLERS",
    "Controller",
    "MPCController",
    "MPCMemory",
    "Mode",
    "NoMemory",
    "PController",
    "PIDController",
    "PIDMemory",
    "PurePursuit",
    "StateMachine",
    "StateMachineMemory",
    "batch_gains",
    "clamp",
    "make_controller",
]

#: Registry: name -> (controller class, its parameter class).
CONTROLLERS: dict[str, tuple[Callable[..., Any], type[ControllerParams]]] = {
    "p": (PController, PParams),
    "pid": (PIDController, PIDParams),
    "pp": (PurePursuit, PurePursuitParams),
    "sm": (StateMachine, StateMachineParams),
    "mpc": (MPCController, MPCParams),
}
#: The seed's four navigation controllers of SPEC §3 (the registry less the MPC).
SEED_CONTROLLERS: tuple[str, ...] = ("p", "pid", "pp", "sm")


def make_controller(
    name: str, params: ControllerParams | Sequence[ControllerParams] | None = None, dt: float = DT
) -> Any:
    """Build a controller from the registry.

    Parameters
    ----------
    name : {"p", "pid", "pp", "sm", "mpc"}
        Registry key.
    params : ControllerParams or sequence of them, optional
        Gains (SPEC defaults when omitted), or one set per robot.
    dt : float
        Sample time [s].

    Returns
    -------
    Controller
        The controller. ``"mpc"`` is built without a path: on a scenario with one,
        :func:`toolbox.simulate.simulate` hands it the path
        (:meth:`~toolbox.controllers.MPCController.with_path`), so it tracks the path with
        its speed profile, not the look-ahead point.

    Examples
    --------
    >>> make_controller("pid").name
    'pid'
    """
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    cls, _ = CONTROLLERS[name]
    return cls(params, dt=dt)
