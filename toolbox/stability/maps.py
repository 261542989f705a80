"""Stability maps over two parameters: a PID channel's gains, a law's gains, the plant.

Data for heat maps (:class:`StabilityMap`): the spectral abscissa or the approach eigenvalue
over a grid, the classifier's verdict as the boundary, and the defaults to mark.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from toolbox.controllers import analysed_law
from toolbox.linear import APPROACH_LAWS, CHANNELS, Channel, approach_model, channel_gain_arrays
from toolbox.model import Model, check_model
from toolbox.params import DT, RobotParams, gain_box
from toolbox.stability.approach import approach_equilibrium
from toolbox.stability.channels import pid_measure, pid_stable

__all__ = [
    "DRAG_RANGE",
    "K_ACT_RANGE",
    "LABELS",
    "StabilityMap",
    "approach_map",
    "law_map",
    "pid_map",
    "robustness_map",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StabilityMap:
    """A stability measure over a 2-D grid of two parameters, for a heat map.

    Attributes
    ----------
    x_name, y_name : str
        Parameter names (with units in ``x_label``, ``y_label``).
    x, y : ndarray
        Grid axes.
    measure : ndarray, shape (len(y), len(x))
        Spectral abscissa [1/s] (negative where stable), or for approach maps the largest
        real part of the approach eigenvalues.
    stable : ndarray of bool, shape (len(y), len(x))
        The classifier's verdict (Routh-Hurwitz / Jury / approach), drawn as the boundary.
    title : str
        What the map shows.
    x_label, y_label : str
        Axis labels with units.
    marker : tuple of float or None
        A point to mark (the defaults).
    exists : ndarray of bool or None
        For approach maps: where an approach equilibrium exists.
    measure_label : str
        What ``measure`` is, with its unit (the colour bar's label).
    """

    x_name: str
    y_name: str
    x: Array
    y: Array
    measure: Array
    stable: NDArray[np.bool_]
    title: str
    x_label: str
    y_label: str
    marker: tuple[float, float] | None = None
    exists: NDArray[np.bool_] | None = None
    measure_label: str = "slowest mode Re λ [1/s]"

    @property
    def unstable_share(self) -> float:
        """Share of the grid points that are unstable [-].

        For approach maps, the points where an equilibrium exists but is unstable (points
        without one are :attr:`no_equilibrium_share`).
        """
        if self.exists is None:
            return float(np.mean(~self.stable))
        return float(np.mean(self.exists & ~self.stable))

    @property
    def no_equilibrium_share(self) -> float | None:
        """Share of the grid points without an approach equilibrium [-]; None for loop maps."""
        return None if self.exists is None else float(np.mean(~self.exists))


#: Axis labels with units of the gains and parameters the maps use.
LABELS = {
    "kp_lin": "Kp_lin [1/s]",
    "ki_lin": "Ki_lin [1/s²]",
    "kd_lin": "Kd_lin [-]",
    "kp_ang": "Kp_ang [1/s]",
    "ki_ang": "Ki_ang [1/s²]",
    "kd_ang": "Kd_ang [-]",
    "lookahead": "look-ahead L_d [m]",
    "kp": "pure-pursuit Kp [1/s]",
    "k_act": "actuator gain k_act [1/s]",
    "drag": "drag β [1/s]",
    "k_drive_lin": "k_drive_lin [1/s]",
    "k_drive_ang": "k_drive_ang [1/s]",
}


def pid_map(
    channel: Channel,
    x_name: str,
    y_name: str,
    *,
    dt: float | None = None,
    n: int = 121,
    robot: RobotParams | None = None,
    model: Model | None = None,
) -> StabilityMap:
    """Stability of a PID channel over two of its gains, the third at its SPEC default.

    Parameters
    ----------
    channel : {"linear", "angular"}
        Which loop.
    x_name, y_name : str
        Two of the channel's gains (``kp_lin``, ``ki_lin``, ``kd_lin`` or the ``_ang``
        ones), spanning their SPEC ranges.
    dt : float, optional
        Sample time [s]: the loop as implemented (Schur-Cohn-Jury); continuous
        (Routh-Hurwitz) when omitted.
    n : int
        Grid points per axis.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    model : Model, optional
        The plant's dynamics (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    StabilityMap
        The spectral abscissa [1/s] over the grid, ``(n, n)``, and the classifier's verdict.

    Examples
    --------
    >>> m = pid_map("linear", "kp_lin", "ki_lin", n=11)
    >>> m.measure.shape, bool(m.stable[-1, -1])
    ((11, 11), True)
    """
    from toolbox.params import PIDParams, gain_box

    defaults = PIDParams()
    box = gain_box(PIDParams)
    suffix = "lin" if channel == "linear" else "ang"
    names = [f"kp_{suffix}", f"ki_{suffix}", f"kd_{suffix}"]
    if x_name not in names or y_name not in names or x_name == y_name:
        raise ValueError(f"x_name and y_name must be two of {', '.join(names)}")
    x = np.linspace(*box[x_name], n)
    y = np.linspace(*box[y_name], n)
    xx, yy = np.meshgrid(x, y)
    g = {k: np.full(xx.shape, getattr(defaults, k)) for k in names}
    g[x_name], g[y_name] = xx, yy
    args = (g[names[0]], g[names[1]], g[names[2]])
    checked = check_model(model, "pid_map")
    measure = pid_measure(channel, *args, dt=dt, robot=robot, model=checked)
    stable = pid_stable(channel, *args, dt=dt, robot=robot, model=checked)
    domain = "continuous" if dt is None else f"discrete, dt = {dt:g} s"
    third = next(k for k in names if k not in (x_name, y_name))
    return StabilityMap(
        x_name,
        y_name,
        x,
        y,
        measure,
        stable,
        f"PID {channel} channel ({domain}), {third} = {getattr(defaults, third):g}",
        LABELS[x_name],
        LABELS[y_name],
        (getattr(defaults, x_name), getattr(defaults, y_name)),
    )


def approach_map(
    law: str,
    *,
    n: int = 121,
    robot: RobotParams | None = None,
    distance: float | None = None,
    model: Model | None = None,
) -> StabilityMap:
    """Approach equilibrium and its stability over a controller's 2-D SPEC gain box.

    Parameters
    ----------
    law : {"p", "pp_seed", "pp_curvature"} or str
        The approach law; its two gains span the map (:data:`APPROACH_LAWS`: what the
        controllers' classes declare, a controller registered at run time among them). They
        must be SPEC-ranged gains (not the state machine's ``sm_drive``).
    n : int
        Grid points per axis.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    distance : float, optional
        Distance to the goal [m] for laws whose scaled model depends on it (pure pursuit
        with curvature steering); the limit at the goal when omitted.
    model : Model, optional
        The robot's dynamics (a user's model of the same state and input layout, affine in
        ``v`` so that ``ṡ`` stays quadratic in ``s``); :func:`toolbox.model.build_model`
        when omitted.

    Returns
    -------
    StabilityMap
        The largest real part of the approach eigenvalues, the verdict, and where an
        equilibrium exists (``exists``).

    Examples
    --------
    >>> m = approach_map("p", n=11)
    >>> bool(m.exists[0, 0]), bool(m.exists[0, -1])  # Kp_lin = 0.1 yes, 5.0 no (underdamped)
    (True, False)
    """
    checked = check_model(model, "approach_map")
    names = approach_model(law, checked).gain_names  # refuses a law with no approach
    analysed = analysed_law(APPROACH_LAWS[law][0])
    params_type: Any = analysed.cls.params_type
    ranged = gain_box(params_type)
    if not all(k in ranged for k in names):
        raise ValueError(
            f"approach_map: the gains {', '.join(names)} of law {law!r} are not all SPEC-ranged "
            f"gains of {params_type.__name__} (ranged: {', '.join(ranged)}), so they span no box"
        )
    box = gain_box(params_type, *names)
    x = np.linspace(*box[names[0]], n)
    y = np.linspace(*box[names[1]], n)
    xx, yy = np.meshgrid(x, y)
    res = approach_equilibrium(law, {names[0]: xx, names[1]: yy}, robot, distance, model=checked)
    measure = np.where(res.exists, np.max(res.eigenvalues.real, axis=-1), np.nan)
    defaults = analysed.params()
    where = "at the goal" if distance is None else f"at d = {distance:g} m"
    return StabilityMap(
        names[0],
        names[1],
        x,
        y,
        measure,
        res.stable,
        f"approach phase, {law} ({where})",
        LABELS.get(names[0], names[0]),
        LABELS.get(names[1], names[1]),
        (getattr(defaults, names[0]), getattr(defaults, names[1])),
        exists=res.exists,
    )


def law_map(
    controller: str,
    x_name: str,
    y_name: str,
    *,
    dt: float | None = DT,
    n: int = 121,
    robot: RobotParams | None = None,
    model: Model | None = None,
) -> StabilityMap:
    """Stability of a law's decoupled channel loops over two of its gains, the rest at SPEC's.

    For any analysed law, a controller registered at run time among them: its channel gains
    are read off the Jacobians of its CasADi law at its operating point
    (:func:`toolbox.linear.channel_gain_arrays`), each channel closed around its plant; a
    point is stable when every channel the law declares is.

    Parameters
    ----------
    controller : str
        An analysed law (:func:`toolbox.controllers.analysed_laws`).
    x_name, y_name : str
        Two different SPEC-ranged gains of its parameter class, spanning their ranges.
    dt : float or None
        Sample time [s]: the loops as implemented (Schur-Cohn-Jury), the default; continuous
        (Routh-Hurwitz) when None.
    n : int
        Grid points per axis, >= 2.
    robot : RobotParams, optional
        Model parameters; SPEC defaults when omitted.
    model : Model, optional
        The plant's dynamics (a user's model of the same state and input layout);
        :func:`toolbox.model.build_model` when omitted.

    Returns
    -------
    StabilityMap
        The slowest mode of the channel loops (the largest spectral abscissa) [1/s] over
        the grid, and the verdict.

    Raises
    ------
    ValueError
        Naming the controller and what it lacks: a registered controller whose law is not
        written in CasADi (the MPC), gains that are not SPEC-ranged, a memory not of PID form.

    Examples
    --------
    >>> m = law_map("p", "kp_lin", "kp_ang", n=5)
    >>> m.measure.shape, bool(m.stable.all())
    ((5, 5), True)
    """
    checked = check_model(model, "law_map")
    law = analysed_law(controller)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ValueError(f"law_map: n must be an integer >= 2, got {n!r}")
    if x_name == y_name:
        raise ValueError(f"law_map: x_name and y_name must differ, got {x_name!r} twice")
    box = gain_box(law.cls.params_type, x_name, y_name)
    x = np.linspace(*box[x_name], n)
    y = np.linspace(*box[y_name], n)
    xx, yy = np.meshgrid(x, y)
    points = {x_name: xx.reshape(-1), y_name: yy.reshape(-1)}
    h = DT if dt is None else dt
    measure = np.full(xx.size, -np.inf)
    stable = np.ones(xx.size, dtype=bool)
    for channel in CHANNELS:
        if channel not in law.cls.channels:
            continue
        kp, ki, kd = channel_gain_arrays(controller, points, channel, mode=law.mode, dt=h)
        measure = np.maximum(
            measure, pid_measure(channel, kp, ki, kd, dt=dt, robot=robot, model=checked)
        )
        stable &= pid_stable(channel, kp, ki, kd, dt=dt, robot=robot, model=checked)
    defaults = law.params()
    domain = "continuous" if dt is None else f"discrete, dt = {dt:g} s"
    return StabilityMap(
        x_name,
        y_name,
        x,
        y,
        measure.reshape(xx.shape),
        stable.reshape(xx.shape),
        f"{controller}: channel loops ({domain})",
        LABELS.get(x_name, x_name),
        LABELS.get(y_name, y_name),
        (getattr(defaults, x_name), getattr(defaults, y_name)),
    )


#: Robustness ranges of SPEC's guessed plant (issue): actuator gain and drag [1/s].
K_ACT_RANGE = (1.0, 20.0)
#: Range of the drag ``β`` (linear and angular alike) of the robustness maps [1/s].
DRAG_RANGE = (0.0, 1.0)


def robustness_map(
    loop: str,
    *,
    dt: float | None = None,
    n: int = 81,
    k_act: tuple[float, float] = K_ACT_RANGE,
    drag: tuple[float, float] = DRAG_RANGE,
    model: Model | None = None,
    robot: RobotParams | None = None,
) -> StabilityMap:
    """Stability at the default gains over the actuator gain and drag of the plant.

    Both drags (``β_lin = β_ang``) take the map's value; each loop sees only its own.

    Parameters
    ----------
    loop : str
        ``"pid_linear"``, ``"pid_angular"`` (decoupled PID channels, continuous or discrete),
        or an approach law of :data:`~toolbox.linear.APPROACH_LAWS` (``"p"``, ``"pp_seed"``,
        ``"sm_drive"``, ...: the continuous approach phase at the goal).
    dt : float, optional
        Sample time for the PID channels.
    n : int
        Grid points per axis.
    k_act, drag : tuple of float
        Ranges [1/s].
    model : Model, optional
        The plant's dynamics, its parameters swept over the map (a user's model of the same
        state and input layout); :func:`toolbox.model.build_model` when omitted.
    robot : RobotParams, optional
        The robot marked on the map (its ``k_act`` and ``beta_lin``); SPEC's when omitted.
        The map itself sweeps the plant's parameters and does not depend on it.

    Returns
    -------
    StabilityMap
        The measure over ``(k_act, drag)`` and the verdict.

    Examples
    --------
    >>> m = robustness_map("sm_drive", n=5)
    >>> m.x_name, m.y_name, m.stable.shape
    ('k_act', 'drag', (5, 5))
    """
    from toolbox.params import PIDParams

    checked = check_model(model, "robustness_map")
    x = np.linspace(*k_act, n)
    y = np.linspace(*drag, n)
    if x[0] <= 0 or y[0] < 0:
        raise ValueError(f"k_act must be > 0 and drag >= 0, got ranges {k_act!r}, {drag!r}")
    kk, bb = np.meshgrid(x, y)
    pm = np.stack([kk, bb, bb], axis=-1)
    exists = None
    if loop in ("pid_linear", "pid_angular"):
        ch: Channel = "linear" if loop == "pid_linear" else "angular"
        pid = PIDParams()
        suffix = "lin" if ch == "linear" else "ang"
        g = [getattr(pid, f"{k}_{suffix}") for k in ("kp", "ki", "kd")]
        measure = pid_measure(ch, *g, dt=dt, parameters=pm, model=checked)
        stable = measure < 0
        domain = "continuous" if dt is None else f"discrete, dt = {dt:g} s"
        title = f"PID {ch} channel at default gains ({domain})"
    elif loop in APPROACH_LAWS:
        law, _, names = APPROACH_LAWS[loop]
        defaults = analysed_law(law).params()
        gains = {k: getattr(defaults, k) for k in names}
        res = approach_equilibrium(loop, gains, parameters=pm, model=checked)
        measure = np.where(res.exists, np.max(res.eigenvalues.real, axis=-1), np.nan)
        stable = res.stable
        exists = res.exists
        title = f"approach phase, {loop}, default gains"
    else:
        loops = ["pid_linear", "pid_angular", *APPROACH_LAWS]
        raise ValueError(f"loop must be one of {', '.join(map(repr, loops))}, got {loop!r}")
    marked = robot or RobotParams()
    marker = (marked.k_act, marked.beta_lin)
    return StabilityMap(
        "k_act",
        "drag",
        x,
        y,
        measure,
        stable,
        title,
        LABELS["k_act"],
        LABELS["drag"],
        marker,
        exists=exists,
    )
