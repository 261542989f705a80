"""Navigation controllers of SPEC §3 and their registry by name."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from toolbox.controllers.base import Controller, NoMemory, batch_gains, clamp
from toolbox.controllers.law import ApproachLaw, SymbolicController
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
    RobotParams,
    StateMachineParams,
)

__all__ = [
    "CONTROLLERS",
    "MPC_STATUSES",
    "SEED_CONTROLLERS",
    "AnalysedLaw",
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
    "analysed_law",
    "analysed_laws",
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
    name: str,
    params: ControllerParams | Sequence[ControllerParams] | None = None,
    dt: float = DT,
    *,
    robot: RobotParams | None = None,
    model: Any = None,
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
    robot : RobotParams, optional
        The robot it runs on, handed to a controller whose class takes a ``robot`` keyword
        (the MPC predicts with its parameters and limits); the laws of SPEC §3 do not use
        one. SPEC's robot when omitted.
    model : Model, optional
        The dynamics (:mod:`toolbox.model`), handed to a controller whose class takes a
        ``model`` keyword (the MPC); the laws of SPEC §3 predict nothing. SPEC's model when
        omitted.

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
    if robot is not None and not isinstance(robot, RobotParams):
        raise ValueError(
            f"make_controller: robot must be a RobotParams or None, got {type(robot).__name__}"
        )
    takes = inspect.signature(cls).parameters
    extra = {
        key: value
        for key, value in (("robot", robot), ("model", model))
        if value is not None and key in takes
    }
    return cls(params, dt=dt, **extra)


@dataclass(frozen=True)
class AnalysedLaw:
    """One law of a registered controller as the stability analysis reads it.

    Built from the registry and what the controller's class declares
    (:class:`~toolbox.controllers.law.SymbolicController`'s ``analysed_variants``,
    ``channels``, ``modes``, ``approach``, ``validation_box``), never from a table of its own.

    Attributes
    ----------
    name : str
        The law's name: the registry name and the variant's suffix (``"pp_seed"``).
    controller : str
        The registry name (``"pp"``).
    cls : type
        The controller class.
    fixed : mapping of str to str
        The string fields of the parameter set that choose the variant.
    """

    name: str
    controller: str
    cls: type[SymbolicController]
    fixed: Mapping[str, str] = field(default_factory=dict)

    @property
    def variant(self) -> tuple[str, ...]:
        """The string fields' values in field order, as the controller's ``variant``."""
        p = self.params()
        return tuple(
            str(getattr(p, f.name))
            for f in fields(p)  # type: ignore[arg-type]
            if isinstance(getattr(p, f.name), str)
        )

    @property
    def mode(self) -> str | None:
        """The mode the prediction reads (the first of the class's ``modes``), or None."""
        return self.cls.modes[0] if self.cls.modes else None

    @property
    def approach(self) -> ApproachLaw | None:
        """The declared near-goal law, or None."""
        return self.cls.approach

    @property
    def approach_name(self) -> str | None:
        """Name of the approach law (``"sm_drive"``), or None when none is declared."""
        return None if self.cls.approach is None else self.name + self.cls.approach.suffix

    def params(self, **gains: float) -> ControllerParams:
        """A parameter set of this law: the variant's fields, ``gains``, SPEC defaults.

        Parameters
        ----------
        **gains : float
            Gains by name.

        Returns
        -------
        ControllerParams
            The parameter set.
        """
        return self.cls.params_type(**self.fixed, **gains)

    def instance(self, dt: float = DT) -> SymbolicController:
        """The controller at SPEC's defaults, this variant, sample time ``dt``.

        Parameters
        ----------
        dt : float
            Sample time [s].

        Returns
        -------
        SymbolicController
            The controller.
        """
        return self.cls(self.params(), dt=dt)


def _not_analysed(name: str, cls: Any) -> str:
    return (
        f"controller {name!r} ({getattr(cls, '__name__', cls)!s}) is not analysed: the "
        "stability analysis differentiates a law written once in CasADi, a "
        "toolbox.controllers.law.SymbolicController, and it is none"
    )


def analysed_laws() -> dict[str, AnalysedLaw]:
    """Every law the stability analysis reads, from the registry as it is now.

    A registered :class:`~toolbox.controllers.law.SymbolicController` gives one law per
    entry of its ``analysed_variants`` (the registry name, or the name and a suffix such as
    pure pursuit's ``pp_seed``); any other registered controller (the MPC) gives none.

    Returns
    -------
    dict of str to AnalysedLaw
        By law name, in registry order.

    Examples
    --------
    >>> list(analysed_laws())
    ['p', 'pid', 'pp_seed', 'pp_curvature', 'sm']
    """
    out: dict[str, AnalysedLaw] = {}
    for key, (cls, _) in CONTROLLERS.items():
        if isinstance(cls, type) and issubclass(cls, SymbolicController):
            for suffix, fixed in cls.analysed_variants.items():
                out[key + suffix] = AnalysedLaw(key + suffix, key, cls, dict(fixed))
    return out


def analysed_law(name: str) -> AnalysedLaw:
    """The analysed law of that name, or a clear refusal.

    Parameters
    ----------
    name : str
        A key of :func:`analysed_laws` (``"p"``, ``"pp_seed"``, ...).

    Returns
    -------
    AnalysedLaw
        The law.

    Raises
    ------
    ValueError
        Naming the controller and why it is not analysed (a registered controller whose law
        is not a CasADi ``SymbolicController``), or the laws there are.

    Examples
    --------
    >>> analysed_law("pp_curvature").fixed
    {'steering': 'curvature'}
    """
    laws = analysed_laws()
    if name in laws:
        return laws[name]
    if name in CONTROLLERS:
        cls = CONTROLLERS[name][0]
        if isinstance(cls, type) and issubclass(cls, SymbolicController):
            raise ValueError(
                f"controller {name!r} is analysed as its variants "
                f"{', '.join(name + s for s in cls.analysed_variants)}; name one of them"
            )
        raise ValueError(_not_analysed(name, cls))
    raise ValueError(f"controller must be one of {', '.join(laws)}, got {name!r}")
