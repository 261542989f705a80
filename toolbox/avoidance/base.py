"""What every obstacle-avoidance filter shares: the protocol, the step, the emergency stop.

Every filter of SPEC §4 ends with the same rule, :func:`emergency_stop`: inside the critical
zone, in the direction of travel, the linear command is zeroed while the angular one passes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, Generic, NamedTuple, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from toolbox.geometry import State, check_robots
from toolbox.kernels import emergency_stop_kernel
from toolbox.params import ZoneParams
from toolbox.sensors import Scan

__all__ = [
    "ANGLE_EPS",
    "Filter",
    "PassThrough",
    "PassThroughMemory",
    "ScanFilter",
    "Tick",
    "check_filter_inputs",
    "emergency_stop",
    "filter_params",
    "stale_stop",
    "unreadable_noise",
]

M = TypeVar("M")
P = TypeVar("P")

#: Slack on angle comparisons [rad]. Ray angles are ``-π + 2π k / n_rays`` in floating point,
#: so the ray SPEC puts exactly on a boundary (±30°, ±90°, a bin edge) can land 1e-16 rad on
#: either side of it; every boundary test gives it this much room so the boundary ray is
#: classified as SPEC says (closed ``|φ| <= 30°`` includes the ±30° rays).
ANGLE_EPS = 1e-9


class Filter(Protocol[M]):
    """A reactive filter between controller and clamp (SPEC §4).

    It holds parameters only; what it remembers or wants logged is the memory it takes and
    returns.

    Attributes
    ----------
    name : str
        Registry key.
    """

    name: str

    def init(self, n: int) -> M:
        """Memory for a batch of ``n`` robots before their first tick.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        M
            The filter's memory, one row per robot.
        """
        ...

    def step(
        self,
        command: NDArray[np.float64],
        scan: Scan,
        state: NDArray[np.float64],
        target: NDArray[np.float64],
        memory: M,
    ) -> tuple[NDArray[np.float64], M]:
        """Safe commands ``(n, 2)`` from commands, the latest scan, states and targets.

        Parameters
        ----------
        command : ndarray, shape (n, 2)
            The (clamped) controller commands ``[v_cmd, ω_cmd]`` [m/s, rad/s].
        scan : Scan
            The latest LiDAR scan, ranges ``(n, n_rays)`` [m], held between scans (SPEC §5).
        state : ndarray, shape (n, 5)
            Robot states ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : ndarray, shape (n, 2)
            The controller's targets (goal or look-ahead point) [m].
        memory : M
            The filter's memory from :meth:`init` or the previous tick.

        Returns
        -------
        command : ndarray, shape (n, 2)
            The safe commands ``[v_safe, ω_safe]`` [m/s, rad/s].
        memory : M
            The memory after this tick.
        """
        ...


class PassThroughMemory(NamedTuple):
    """The identity filter remembers nothing."""


class PassThrough:
    """The identity filter, registry name ``"none"``: the command passes unchanged.

    Parameters
    ----------
    params : None
        It has no parameters: anything but None is a ``ValueError`` (the registry hands
        every filter its optional parameter set).

    Examples
    --------
    >>> f = PassThrough()
    >>> cmd = np.array([[0.5, 0.1]])
    >>> f.step(cmd, None, np.zeros((1, 5)), np.zeros((1, 2)), f.init(1))[0]
    array([[0.5, 0.1]])
    """

    name = "none"
    #: The identity filter reads no scan, so the simulator takes none unless it records them.
    needs_scan = False
    #: Budget (:mod:`toolbox.budget`): it costs nothing per robot beyond the loop's tick.
    tick_seconds: ClassVar[float] = 0.0
    robot_bytes: ClassVar[int] = 0

    def __init__(self, params: None = None) -> None:
        if params is not None:
            raise ValueError(f"filter 'none' takes no parameters, got {type(params).__name__}")

    def init(self, n: int) -> PassThroughMemory:
        """Empty memory.

        Parameters
        ----------
        n : int
            Number of robots in the batch.

        Returns
        -------
        PassThroughMemory
            Empty.
        """
        check_robots(n, f"{type(self).__name__}.init")
        return PassThroughMemory()

    def step(
        self,
        command: NDArray[np.float64],
        scan: Scan | None,
        state: NDArray[np.float64],
        target: NDArray[np.float64],
        memory: PassThroughMemory,
    ) -> tuple[NDArray[np.float64], PassThroughMemory]:
        """Return the command unchanged.

        Parameters
        ----------
        command : ndarray, shape (n, 2)
            The (clamped) controller commands ``[v_cmd, ω_cmd]`` [m/s, rad/s].
        scan : Scan or None
            The latest LiDAR scan, ranges ``(n, n_rays)`` [m], held between scans (SPEC §5).
        state : ndarray, shape (n, 5)
            Robot states ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s].
        target : ndarray, shape (n, 2)
            The controller's targets (goal or look-ahead point) [m].
        memory : PassThroughMemory
            The filter's memory from :meth:`init` or the previous tick.

        Returns
        -------
        command : ndarray, shape (n, 2)
            The safe commands ``[v_safe, ω_safe]`` [m/s, rad/s].
        memory : PassThroughMemory
            The memory after this tick.
        """
        return command, memory


class Tick(NamedTuple):
    """What a filter's rule is handed in one step: its inputs, checked.

    Attributes
    ----------
    command : ndarray, shape (n, 2)
        The controller's commands ``[v_cmd, ω_cmd]`` as floats [m/s, rad/s].
    scan : Scan
        The conservative reading of the latest scan (:attr:`~toolbox.sensors.Scan.conservative`).
    state : ndarray, shape (n, 5)
        Robot states ``[x, y, θ, v, ω]``.
    target : ndarray, shape (n, 2)
        The controller's targets [m].
    memory : NamedTuple
        The filter's memory from the previous tick (or ``init``).
    """

    command: NDArray[np.float64]
    scan: Scan
    state: NDArray[np.float64]
    target: NDArray[np.float64]
    memory: Any


class ScanFilter(ABC, Generic[M]):
    """The base of the filters that read the LiDAR: what each does around its own rule.

    :meth:`step` is written once here. It checks the inputs' shapes
    (:func:`check_filter_inputs`), reads the scan conservatively (SPEC §8: a range that cannot
    be trusted is a return at ``range_min``, :attr:`~toolbox.sensors.Scan.conservative`),
    hands the filter's own rule the checked inputs (``_rule(tick)``, a :class:`Tick`; it
    returns the command and this tick's memory), applies the emergency stop of SPEC §4
    (:func:`emergency_stop`, where :attr:`stops`), whose flags join the memory's ``stopped``,
    and last ``_close(tick, out, memory)``: the books a filter keeps on the command as it
    leaves (none by default). A filter writes ``init`` and ``_rule`` (and ``_close`` where
    it keeps such books); its memory is a NamedTuple with a ``stopped`` field.

    Attributes
    ----------
    name : str
        Registry key.
    params : Any
        The filter's parameter set (with its ``zones``).

    Examples
    --------
    >>> from typing import NamedTuple
    >>> from toolbox.params import ZoneParams
    >>> from toolbox.sensors import scan_from_returns
    >>> class Seen(NamedTuple):
    ...     stopped: np.ndarray
    >>> class Ahead(ScanFilter[Seen]):  # full speed ahead, whatever it sees
    ...     name, params = "ahead", type("P", (), {"zones": ZoneParams()})()
    ...     def init(self, n):
    ...         return Seen(np.zeros(n, dtype=bool))
    ...     def _rule(self, tick):
    ...         return np.tile([1.0, 0.0], (tick.command.shape[0], 1)), tick.memory
    >>> f, wall = Ahead(), scan_from_returns({0.0: 0.2})  # a return 0.2 m dead ahead
    >>> f.step(np.array([[0.5, 0.3]]), wall, np.zeros((1, 5)), np.zeros((1, 2)), f.init(1))
    (array([[0., 0.]]), Seen(stopped=array([ True])))
    """

    name: ClassVar[str]
    #: A filter of this kind reads the scan, so the simulator takes one for it.
    needs_scan: ClassVar[bool] = True
    #: The name in error messages (the class's name where empty).
    label: ClassVar[str] = ""
    #: Whether :meth:`step` checks the memory's batch axis (a filter that checks its own
    #: memory, and would pay for the check every tick, says False).
    checks_memory: ClassVar[bool] = True
    #: Wall time per robot and tick [s] and memory per robot besides the logs [bytes], for
    #: :mod:`toolbox.budget`; None: taken at the dearest registered filter.
    tick_seconds: ClassVar[float | None] = None
    robot_bytes: ClassVar[int | None] = None
    params: Any

    @property
    def stops(self) -> bool:
        """Whether :meth:`step` ends with the emergency stop (every reactive filter's last rule).

        Returns
        -------
        bool
            True; a filter whose parameters can turn the stop off overrides it.
        """
        return True

    def step(
        self,
        command: NDArray[np.float64],
        scan: Scan,
        state: NDArray[np.float64],
        target: NDArray[np.float64],
        memory: M,
    ) -> tuple[NDArray[np.float64], M]:
        """Safe commands: the contract of :meth:`Filter.step`, whose docstring this takes."""
        who = self.label or type(self).__name__
        checked = memory if self.checks_memory else None
        cmd = check_filter_inputs(who, command, scan, state, target, checked)
        tick = Tick(cmd, scan.conservative, state, target, memory)
        out, after = self._rule(tick)
        if self.stops:
            out, stopped = emergency_stop(out, tick.scan, self.params.zones)
            kept: Any = after
            after = kept._replace(stopped=kept.stopped | stopped)
        return out, self._close(tick, out, after)

    @abstractmethod
    def _rule(self, tick: Tick) -> tuple[NDArray[np.float64], M]:
        """The filter's own rule: the command before the emergency stop, and the memory."""

    def _close(self, tick: Tick, out: NDArray[np.float64], memory: M) -> M:
        """The memory's entries that depend on the command as it leaves (none by default)."""
        return memory


ScanFilter.step.__doc__ = Filter.step.__doc__


def filter_params(params: P | None, params_type: type[P], who: str) -> P:
    """A filter's parameter set: the defaults when None, else it must be ``params_type``.

    Examples
    --------
    >>> filter_params(None, ZoneParams, "demo").r_crit
    0.3
    """
    if params is None:
        return params_type()
    if not isinstance(params, params_type):
        raise ValueError(
            f"{who} params must be {params_type.__name__}, got {type(params).__name__}"
        )
    return params


def check_filter_inputs(
    who: str,
    command: NDArray[np.float64],
    scan: Scan,
    state: NDArray[np.float64],
    target: NDArray[np.float64],
    memory: Any = None,
) -> NDArray[np.float64]:
    """Check the shapes a filter's ``step`` receives; return the command as floats.

    Parameters
    ----------
    who : str
        The filter's name, for error messages.
    command : ndarray, shape (n, 2)
        ``[v_cmd, ω_cmd]`` [m/s, rad/s].
    scan : Scan
        Ranges ``(n, n_rays)``.
    state : ndarray, shape (n, 5)
        States (at least ``[x, y, θ]``).
    target : ndarray, shape (n, 2)
        Targets [m].
    memory : NamedTuple, optional
        The filter's memory: each array field must have the batch on its first axis.

    Returns
    -------
    ndarray, shape (n, 2)
        The command.

    Raises
    ------
    ValueError
        On a shape that does not match, naming the argument.
    """
    cmd = np.asarray(command, dtype=float)
    if cmd.ndim != 2 or cmd.shape[1] != 2:
        raise ValueError(f"{who}: command must have shape (n, 2), got {cmd.shape}")
    n = cmd.shape[0]
    if not isinstance(scan, Scan):
        raise ValueError(f"{who}: scan must be a toolbox.sensors.Scan, got {type(scan).__name__}")
    if scan.ranges.shape != (n, scan.angles.size):
        raise ValueError(
            f"{who}: scan.ranges must have shape ({n}, {scan.angles.size}) to match the "
            f"commands, got {scan.ranges.shape}"
        )
    if np.shape(state)[:1] != (n,) or np.shape(state)[1] < State.THETA + 1:
        raise ValueError(f"{who}: state must have shape ({n}, 5), got {np.shape(state)}")
    if np.shape(target) != (n, 2):
        raise ValueError(f"{who}: target must have shape ({n}, 2), got {np.shape(target)}")
    for name in getattr(memory, "_fields", ()):
        value = getattr(memory, name)
        if isinstance(value, np.ndarray) and value.ndim and value.shape[0] != n:
            raise ValueError(
                f"{who}: memory.{name} is for {value.shape[0]} robots, the commands for {n}; "
                f"call init({n}) for this batch"
            )
    return cmd


def emergency_stop(
    command: NDArray[np.float64], scan: Scan, zones: ZoneParams
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The emergency stop of SPEC §4, the last step of every filter.

    ``v = 0`` while the (already filtered) ``v`` would move toward a return inside the
    critical zone: a return with ``r < r_crit`` and ``|φ| <= stop_half_angle`` when ``v > 0``,
    or with ``|φ| >= π - stop_half_angle`` when ``v < 0``. ``ω`` passes unchanged so that the
    robot can turn away. Rays with no return are never obstacles. "Inside" is strict: a
    return exactly at ``r_crit`` does not stop the robot (as in every zone test of SPEC §4,
    ``r_i < r_det`` and ``r_front < r_det``). SPEC §8: the scan is read
    :attr:`~toolbox.sensors.Scan.conservative` (a NaN or out-of-limits range is a return at
    ``range_min``), and a non-finite ``v`` or ``ω`` becomes 0 (a NaN ``v`` counts as stopped).

    Parameters
    ----------
    command : ndarray, shape (n, 2)
        Filtered ``[v, ω]`` [m/s, rad/s].
    scan : Scan
        The latest scan, ranges ``(n, n_rays)``.
    zones : ZoneParams
        ``r_crit`` and ``stop_half_angle``.

    Returns
    -------
    command : ndarray, shape (n, 2)
        The command with ``v`` zeroed where the stop holds (a new array).
    stopped : ndarray of bool, shape (n,)
        Where the stop zeroed a nonzero ``v``.

    Examples
    --------
    >>> from toolbox.sensors import lidar_scan
    >>> scan = lidar_scan([[0.0, 0.0, 0.0]], [[0.45, 0.0, 0.2]])  # surface 0.25 m ahead
    >>> cmd, stopped = emergency_stop(np.array([[0.5, 0.3]]), scan, ZoneParams())
    >>> cmd, stopped
    (array([[0. , 0.3]]), array([ True]))
    >>> emergency_stop(np.array([[-0.5, 0.3]]), scan, ZoneParams())[0]  # reversing away
    array([[-0.5,  0.3]])
    """
    scan = scan.conservative  # a reading that cannot be trusted is an obstacle
    # Limits or ray angles that are not numbers (Scan.geometry_ok), or a declared range noise
    # wider than the detection zone: no direction is known to be clear, so no motion is
    # taken; the turn in place still passes.
    blind = not scan.geometry_ok or unreadable_noise(scan, zones)
    return emergency_stop_kernel(
        command, scan.ranges, scan.no_return, scan.angles, r_crit=zones.r_crit,
        ahead_to=zones.stop_half_angle + ANGLE_EPS,
        behind_from=np.pi - zones.stop_half_angle - ANGLE_EPS, blind=blind,
    )  # fmt: skip


def unreadable_noise(scan: Scan, zones: ZoneParams) -> bool:
    """Whether the scan's declared range noise is too wide to place a return in the zones.

    Decision (SPEC §8, which goes to σ = 0.5 m): a declared σ at or beyond ``r_det`` (or not
    a number) means a return read anywhere in the detection zone could lie anywhere in it,
    so the reactive filters' rules (the sectors, the histogram, the field, the rollouts)
    cannot tell where an obstacle is; their emergency stop then holds the robot. ``qp``
    has its own bound (``QPParams.noise_margin``).

    Parameters
    ----------
    scan : Scan
        The scan (its ``noise_std``).
    zones : ZoneParams
        ``r_det``.

    Returns
    -------
    bool
        True where the robot must not drive on this scan.

    Examples
    --------
    >>> from dataclasses import replace
    >>> from toolbox.sensors import scan_from_returns
    >>> s = scan_from_returns({0.0: 2.0})
    >>> unreadable_noise(replace(s, noise_std=0.5), ZoneParams()), unreadable_noise(
    ...     replace(s, noise_std=20.0), ZoneParams())
    (False, True)
    """
    return not (float(scan.noise_std) < zones.r_det)


def stale_stop(
    command: NDArray[np.float64], scan: Scan, now: float, max_age: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """SPEC §8: a filter handed a scan older than ``max_age`` stops the robot.

    The simulator applies it after every filter that reads scans, as the pipeline's last
    step before the clamp. A scan without a stamp (one built by hand) is taken as current;
    a NaN stamp is as stale as can be, and a stamp later than ``now`` (a wrong clock) is not
    fresh either.

    Parameters
    ----------
    command : ndarray, shape (n, 2)
        Filtered ``[v, ω]`` [m/s, rad/s].
    scan : Scan
        The scan the filter was handed; ``stamp`` (n,) is when it was taken [s].
    now : float
        The current time [s].
    max_age : float
        Oldest scan still acted on [s] (``SimParams.max_scan_age``, SPEC default 0.3 s).

    Returns
    -------
    command : ndarray, shape (n, 2)
        ``(0, 0)`` where the scan is stale, else the command (a new array when any is).
    stale : ndarray of bool, shape (n,)
        Where the scan was older than ``max_age`` or stamped in the future.

    Examples
    --------
    >>> from toolbox.sensors import scan_from_returns
    >>> from dataclasses import replace
    >>> s = replace(scan_from_returns({}, {}), stamp=np.array([0.9, 0.5]))
    >>> cmd, stale = stale_stop(np.array([[0.5, 0.1], [0.5, 0.1]]), s, now=1.0, max_age=0.3)
    >>> cmd.tolist(), stale.tolist()
    ([[0.5, 0.1], [0.0, 0.0]], [False, True])
    """
    n = np.shape(command)[0]
    if scan.stamp is None:
        return command, np.zeros(n, dtype=bool)
    # Compared as "not fresh" so that a NaN stamp is stale; 1e-9 s absorbs the round-off of
    # tick times k * dt against a limit that is a whole number of ticks. A scan stamped after
    # `now` is not fresh either: its clock is wrong, so its age is unknown.
    age = now - scan.stamp
    stale = ~((age <= max_age + 1e-9) & (age >= -1e-9))
    if not stale.any():
        return command, stale
    return np.where(stale[:, None], 0.0, command), stale
