"""Validated, frozen parameter sets of the robot, its sensor, the simulation and the controllers.

Every number here is a default of SPEC (``shared/spec/SPEC.md``) or one of its decisions; none
is buried in code elsewhere. A field's allowed values live in its metadata, once: validation
on construction and the gain boxes of the stability analysis both read them from there.

Fields are checked on construction: finite, positive where physics says so, inside SPEC's
range where SPEC gives one. A violation raises :class:`ValueError` naming the class, the
field, the value and what is allowed::

    >>> PIDParams(kp_lin=7.0)
    Traceback (most recent call last):
    ...
    ValueError: PIDParams.kp_lin must be in [0.1, 5.0], got 7.0

Variants come from :func:`dataclasses.replace`.
"""

from __future__ import annotations

import math
import os
import stat
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from toolbox.files import write_atomically

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "DT",
    "MARGIN_FIXED",
    "MAX_GRID_STEPS",
    "MAX_RAYS",
    "MAX_ROBOT_TOML_BYTES",
    "MAX_ROLLOUT_STEPS",
    "MAX_STALL_WINDOW",
    "ControllerParams",
    "DWAClassicParams",
    "DWAParams",
    "FaultParams",
    "LidarParams",
    "MPCParams",
    "PIDParams",
    "PParams",
    "PotentialFieldParams",
    "PurePursuitParams",
    "QPParams",
    "RobotParams",
    "SimParams",
    "StateMachineParams",
    "VFHParams",
    "Validated",
    "ZoneParams",
    "check_dt",
    "choice",
    "gain_box",
    "nonnegative",
    "positive",
    "ranged",
]


def positive(default: float, unit: str) -> Any:
    """Dataclass field that must be finite and > 0 (``unit`` documents it)."""
    return field(default=default, metadata={"lo": 0.0, "lo_open": True, "unit": unit})


def nonnegative(default: float, unit: str) -> Any:
    """Dataclass field that must be finite and >= 0."""
    return field(default=default, metadata={"lo": 0.0, "unit": unit})


def ranged(default: float, lo: float, hi: float, unit: str, *, lo_open: bool = False) -> Any:
    """Dataclass field that must lie in SPEC's closed range ``[lo, hi]`` (or ``(lo, hi]``)."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "unit": unit})


def choice(default: str, *allowed: str) -> Any:
    """Dataclass field that must be one of a few strings."""
    return field(default=default, metadata={"choices": allowed})


def _interval_text(meta: dict[str, Any]) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") else "["
    if hi is None:
        return f"finite and {'>' if meta.get('lo_open') else '>='} {lo:g}"
    return f"in {left}{lo!r}, {hi!r}]"


#: The fixed part of the ``qp`` filter's derived margin [m] (:attr:`QPParams.margin_m`): 1 mm
#: for a circle's bulge between two returns, 0.5 mm for RK4's deviation from the exact
#: stopping path, 0.5 mm for the solver's tolerances and the relief.
MARGIN_FIXED = 0.002

#: Most LiDAR rays (:attr:`LidarParams.n_rays`, :attr:`QPParams.n_rays`): 0.1° apart, fifty
#: times SPEC's 72. A size bound: scans, logs and the ``qp`` filter's held points are
#: ``n_rays`` wide per robot, so a typo of ``10**9`` is refused before any array is made.
MAX_RAYS = 3600

#: Longest :attr:`SimParams.stall_window` [s]: a day, beyond any run the toolbox makes
#: (SPEC's worlds run 30-60 s). A size bound: the simulator keeps the distance to go over
#: the window, and 1e12 s asked for 364 TiB before this check.
MAX_STALL_WINDOW = 86400.0

#: Most rollout steps of :class:`DWAClassicParams` (``horizon / rollout_dt``): 20 s at
#: 0.1 s, ten times SPEC's 2 s.
MAX_ROLLOUT_STEPS = 200
#: Most RK4 steps of one grid column's rollout expression of :class:`DWAClassicParams`
#: (``n_v × horizon / rollout_dt``): ten times SPEC's 11 × 20; building it takes about 3 s
#: at this bound (the VM, the development machine), and it grows with the product.
MAX_GRID_STEPS = 2200

#: The control period and RK4 step of SPEC §7 [s] (50 Hz): the one place it is written; every
#: other default sample time in the toolbox reads it from here.
DT = 0.02


def check_dt(dt: object, who: str = "dt") -> float:
    """Validate a sample time: a finite number > 0 [s].

    Examples
    --------
    >>> check_dt(0.02)
    0.02
    """
    if (
        isinstance(dt, bool)
        or not isinstance(dt, (int, float, np.floating))
        or not (math.isfinite(dt) and dt > 0)
    ):
        raise ValueError(f"{who} must be finite and > 0 [s], got {dt!r}")
    return float(dt)


#: Largest robot TOML :meth:`RobotParams.from_toml` reads [bytes]: one table of eight numbers
#: is a few hundred bytes; a larger file is a mistake, refused before it is read.
MAX_ROBOT_TOML_BYTES = 65536


def _read_robot_toml(path: Path) -> str:
    """The text of a robot TOML: a regular file, not too large, UTF-8."""
    where = str(path)
    try:
        # stat first: opening a FIFO would wait for a writer.
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise ValueError(f"robot file {where!r} cannot be read: it is {kind}")
        if info.st_size > MAX_ROBOT_TOML_BYTES:
            raise ValueError(
                f"robot file {where!r} is {info.st_size:,} bytes, more than the "
                f"{MAX_ROBOT_TOML_BYTES:,} a robot file may hold"
            )
        with path.open("rb") as stream:
            raw = stream.read(MAX_ROBOT_TOML_BYTES + 1)
        if len(raw) > MAX_ROBOT_TOML_BYTES:  # it grew since the stat
            raise ValueError(
                f"robot file {where!r} is more than the {MAX_ROBOT_TOML_BYTES:,} bytes a "
                "robot file may hold"
            )
        return raw.decode("utf-8")
    except FileNotFoundError:
        raise ValueError(f"robot file {where!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"robot file {where!r} cannot be read: {exc}") from None


class Validated:
    """Mixin of the frozen parameter dataclasses: check every field against its metadata.

    Declare fields with :func:`positive`, :func:`nonnegative`, :func:`ranged` or
    :func:`choice`, an integer with ``field(metadata={"int": lo})`` (and ``"int_max": hi``
    where the count sizes an allocation or a loop: a size bound, refused on construction
    before any array is made); override ``_check_relations`` for constraints between fields.
    """

    __slots__ = ()

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in fields(self):  # type: ignore[arg-type]
            meta = f.metadata
            value = getattr(self, f.name)
            if "choices" in meta:
                if value not in meta["choices"]:
                    raise ValueError(
                        f"{name}.{f.name} must be one of {', '.join(map(repr, meta['choices']))}, "
                        f"got {value!r}"
                    )
                continue
            if "bool" in meta:
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"{name}.{f.name} must be True or False, got {value!r}")
                continue
            if "int" in meta:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ValueError(f"{name}.{f.name} must be an integer, got {value!r}")
                if value < meta["int"]:
                    raise ValueError(f"{name}.{f.name} must be >= {meta['int']}, got {value!r}")
                if "int_max" in meta and value > meta["int_max"]:
                    raise ValueError(
                        f"{name}.{f.name} must be in [{meta['int']}, {meta['int_max']}] "
                        f"(a size bound), got {value!r}"
                    )
                continue
            if "lo" not in meta:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueError(
                    f"{name}.{f.name} must be a real number, got {type(value).__name__} {value!r}"
                )
            lo, hi, lo_open = meta["lo"], meta.get("hi"), meta.get("lo_open", False)
            ok = math.isfinite(value) and (value > lo if lo_open else value >= lo)
            ok = ok and (hi is None or value <= hi)
            if not ok:
                raise ValueError(
                    f"{name}.{f.name} must be {_interval_text(dict(meta))}, got {value!r}"
                )
        self._check_relations()

    def _check_relations(self) -> None:
        """Cross-field checks; overridden where fields constrain each other."""


@dataclass(frozen=True, slots=True, kw_only=True)
class RobotParams(Validated):
    """Physical parameters of the differential-drive robot (SPEC §1).

    Parameters
    ----------
    k_act : float
        Actuator gain of eqs. (4)-(5) [1/s]; the seed calls it ``Kp``.
    beta_lin, beta_ang : float
        Linear and angular drag [1/s].
    v_max : float
        Symmetric clamp of the linear command [m/s].
    omega_max : float
        Symmetric clamp of the angular command [rad/s].
    wheel_base : float
        Distance ``b`` between the wheels [m], for wheel speeds ``v ∓ ω b/2``.
    robot_radius : float
        Radius of the disc used for collision checks [m].
    goal_tolerance : float
        A point-to-point run ends when the distance to the goal falls below it [m].
    """

    k_act: float = positive(5.0, "1/s")
    beta_lin: float = nonnegative(0.1, "1/s")
    beta_ang: float = nonnegative(0.1, "1/s")
    v_max: float = positive(1.0, "m/s")
    omega_max: float = positive(2.0, "rad/s")
    wheel_base: float = positive(0.30, "m")
    robot_radius: float = positive(0.20, "m")
    goal_tolerance: float = positive(0.05, "m")

    @property
    def model_parameters(self) -> NDArray[np.float64]:
        """The CasADi model's parameter vector ``p = [k_act, beta_lin, beta_ang]``, shape (3,)."""
        return np.array([self.k_act, self.beta_lin, self.beta_ang], dtype=float)

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> RobotParams:
        r"""Read a robot TOML (SPEC §10): a ``[robot]`` table of this class's fields.

        The file is read strictly: a regular file of at most :data:`MAX_ROBOT_TOML_BYTES`,
        valid TOML, one top-level table ``[robot]`` whose keys are fields of this class and
        whose values are finite numbers in each field's range. A field the table leaves out
        takes SPEC's default.

        Parameters
        ----------
        path : str or path
            The file, as :meth:`to_toml` writes it or written by hand.

        Returns
        -------
        RobotParams
            The robot the file describes.

        Raises
        ------
        ValueError
            Naming the file, and the key, its value and what is allowed: on a file that does
            not exist, is not a regular file, is too large or is not TOML; on a missing
            ``[robot]`` table or another top-level key; on a key that is no field; on a value
            that is not a number (a string, a boolean), is NaN or infinite, or is out of its
            field's range.

        Examples
        --------
        >>> import pathlib, tempfile
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "robot.toml"
        >>> _ = path.write_text("[robot]\nk_act = 2.0\n")
        >>> robot = RobotParams.from_toml(path)
        >>> robot.k_act, robot.v_max  # the rest at SPEC's defaults
        (2.0, 1.0)
        """
        text = _read_robot_toml(Path(path))
        where = str(path)
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"robot file {where!r} is not valid TOML: {exc}") from None
        except RecursionError:  # tomllib recurses once per level of nesting
            raise ValueError(
                f"robot file {where!r} nests its arrays or tables too deeply"
            ) from None
        names = [f.name for f in fields(cls)]
        allowed = ", ".join(names)
        others = sorted(k for k in data if k != "robot")
        if others:
            raise ValueError(
                f"robot file {where!r} has the top-level key {others[0]!r}; a robot TOML holds "
                f"only the table [robot] with the fields {allowed}"
            )
        table = data.get("robot")
        if not isinstance(table, dict):
            found = "no [robot] table" if table is None else f"robot = {table!r}, not a table"
            raise ValueError(
                f"robot file {where!r} has {found}; a robot TOML holds [robot] with the "
                f"fields {allowed}"
            )
        unknown = sorted(set(table) - set(names))
        if unknown:
            raise ValueError(
                f"robot file {where!r}: [robot] has no field {unknown[0]!r} "
                f"(= {table[unknown[0]]!r}); allowed: {allowed}"
            )
        values: dict[str, Any] = {}
        for key, value in table.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(
                    f"robot file {where!r}: [robot] {key} must be a number, got "
                    f"{type(value).__name__} {value!r}"
                )
            values[key] = float(value)  # an integer in the file is the same number
        try:
            return cls(**values)
        except ValueError as exc:  # the range checks of Validated: field, value, allowed
            raise ValueError(f"robot file {where!r}: [robot] {exc}") from None

    def to_toml(self, path: str | os.PathLike[str], comment: str = "") -> None:
        """Write this robot as a robot TOML (SPEC §10) that :meth:`from_toml` reads back.

        Every field is written, each float in its shortest exact form (``repr``), so a round
        trip gives an equal object; the file is written whole or not at all
        (:func:`toolbox.files.write_atomically`).

        Parameters
        ----------
        path : str or path
            The file; its folder must exist.
        comment : str, optional
            Lines written as TOML comments above the table (where the robot came from: an
            identification's estimates and intervals, say).

        Raises
        ------
        ValueError
            Where the file cannot be written.

        Examples
        --------
        >>> import pathlib, tempfile
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "robot.toml"
        >>> RobotParams(k_act=2.0).to_toml(path)
        >>> RobotParams.from_toml(path) == RobotParams(k_act=2.0)
        True
        """
        lines = ["# A robot of arbiter-toolbox (SPEC §1, §10): RobotParams.from_toml reads it."]
        lines += [f"# {line}".rstrip() for line in comment.splitlines()]
        lines += ["", "[robot]"]
        for f in fields(self):
            lines.append(f"{f.name} = {float(getattr(self, f.name))!r}  # {f.metadata['unit']}")
        content = ("\n".join(lines) + "\n").encode("utf-8")
        write_atomically(path, lambda stream: stream.write(content))


@dataclass(frozen=True, slots=True, kw_only=True)
class LidarParams(Validated):
    """The simulated 72-ray LiDAR (SPEC §5).

    Parameters
    ----------
    n_rays : int
        Number of rays over the full circle; ray ``k`` points at ``-π + 2π k / n_rays``; at
        most :data:`MAX_RAYS` (3600, 0.1°).
    range_min, range_max : float
        Range limits [m]; a hit nearer than ``range_min`` reads ``range_min``, no hit reads
        ``range_max`` and is flagged as no return.
    rate : float
        Scan rate [Hz]; the simulator takes a new scan every ``1 / (rate dt)`` ticks.
    noise_std : float
        Standard deviation of additive Gaussian range noise [m]; 0 turns noise off.
    """

    # Size bound: every scan, log and held point is n_rays wide; 3600 rays (0.1 deg) is fifty
    # times SPEC's 72.
    n_rays: int = field(default=72, metadata={"int": 1, "int_max": MAX_RAYS})
    range_min: float = positive(0.1, "m")
    range_max: float = positive(10.0, "m")
    rate: float = positive(10.0, "Hz")
    noise_std: float = nonnegative(0.0, "m")

    def _check_relations(self) -> None:
        if self.range_max <= self.range_min:
            raise ValueError(
                f"LidarParams.range_max must be > range_min = {self.range_min!r}, "
                f"got {self.range_max!r}"
            )

    @property
    def angles(self) -> NDArray[np.float64]:
        """Body-frame ray angles ``φ_k = -π + 2π k / n_rays`` [rad], shape (n_rays,)."""
        return -np.pi + 2.0 * np.pi * np.arange(self.n_rays) / self.n_rays


@dataclass(frozen=True, slots=True, kw_only=True)
class ZoneParams(Validated):
    """Avoidance zones, measured as LiDAR range, and the emergency-stop cone (SPEC §4).

    Parameters
    ----------
    r_det, r_warn, r_crit : float
        Detection, warning and critical radii [m], ``r_crit < r_warn < r_det``.
    stop_half_angle : float
        A return inside ``r_crit`` with ``|φ| <= stop_half_angle`` stops forward motion, one with
        ``|φ| >= π - stop_half_angle`` stops backward motion [rad] (SPEC: 30°).
    """

    r_det: float = positive(2.0, "m")
    r_warn: float = positive(0.7, "m")
    r_crit: float = positive(0.3, "m")
    stop_half_angle: float = ranged(math.radians(30.0), 0.0, math.pi / 2, "rad", lo_open=True)

    def _check_relations(self) -> None:
        if not self.r_crit < self.r_warn < self.r_det:
            raise ValueError(
                "ZoneParams must satisfy r_crit < r_warn < r_det, got "
                f"r_crit={self.r_crit!r}, r_warn={self.r_warn!r}, r_det={self.r_det!r}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class SimParams(Validated):
    """Closed-loop simulation settings (SPEC §7).

    Parameters
    ----------
    dt : float
        Control period and RK4 step [s] (SPEC: 0.02 s, 50 Hz).
    record_scans : bool
        Keep every scan in the result (``(scans, n, n_rays)``); turn off for large sweeps.
    stall_window : float
        A run that has come less than ``stall_progress`` closer to its goal over the last
        ``stall_window`` seconds ends as ``stalled`` [s]; from one tick to
        :data:`MAX_STALL_WINDOW` (a day). A window longer than a run never fires, and the
        simulator keeps at most a run's ticks of it.
    stall_progress : float
        Progress toward the goal that counts as moving over one ``stall_window`` [m].
    stall_fraction : float
        ... or, near the goal, this share of the distance still to go at the window's start:
        a run stalls only when its progress is below both, so that a slow exponential approach
        (progress proportional to the distance left) is never mistaken for a stall [-].
    clamp_before_filter : bool
        Clamp the controller's output to the robot's limits before the avoidance filter sees
        it (SPEC §2: every controller output goes through the clamp), as well as after the
        filter (SPEC §7). A filter's speed factor only means something on a command the robot
        can execute: P at gain 0.8 asks 4.8 m/s of a goal 6 m away, and halving that still
        leaves the 1 m/s clamp. Off hands the filter the raw output (an ablation).
    backend : {"auto", "c", "vm"}
        How the tick's CasADi Functions (controller law, clamp, RK4) are evaluated: generated
        as C and compiled once per machine (``"c"``), by CasADi's virtual machine (``"vm"``),
        or C where a compiler is found and the VM otherwise (``"auto"``). Both give the same
        numbers to round-off; :attr:`~toolbox.simulate.RunResult.backend` records which ran.
    log_every : int
        Light logs for large sweeps: keep the logs of every ``log_every``-th tick (and the
        last), or, with 0, only the first and last states; 1 (default) keeps every tick. With
        anything but 1 the run's metrics are accumulated tick by tick as it runs
        (:class:`toolbox.metrics.MetricAccumulator`), the same numbers as from full logs.
    max_scan_age : float
        SPEC §8: a filter handed a scan older than this stops the robot (command ``(0, 0)``)
        [s]. The nominal scan is at most ``1/rate - dt`` = 0.08 s old.
    position_bound : float
        A state whose ``|x|`` or ``|y|`` exceeds it has left any world the toolbox models: the
        run ends as ``diverged`` [m]; starts and goals beyond it are refused. At 1e6 m a
        float64 still resolves positions to 1e-10 m.
    """

    dt: float = positive(DT, "s")
    record_scans: bool = field(default=True, metadata={"bool": True})
    stall_window: float = positive(5.0, "s")  # <= MAX_STALL_WINDOW: _check_relations
    stall_progress: float = positive(0.05, "m")
    stall_fraction: float = ranged(0.1, 0.0, 1.0, "-", lo_open=True)
    clamp_before_filter: bool = field(default=True, metadata={"bool": True})
    backend: Literal["auto", "c", "vm"] = choice("auto", "auto", "c", "vm")
    log_every: int = field(default=1, metadata={"int": 0})
    max_scan_age: float = positive(0.3, "s")
    position_bound: float = positive(1e6, "m")

    def _check_relations(self) -> None:
        # A window shorter than one tick compares the distance to go with itself one tick
        # ago and would stall every run at its first tick.
        if self.stall_window < self.dt:
            raise ValueError(
                f"SimParams.stall_window must be at least one tick (dt = {self.dt!r} s), "
                f"got {self.stall_window!r}"
            )
        if self.stall_window > MAX_STALL_WINDOW:
            raise ValueError(
                f"SimParams.stall_window must be at most {MAX_STALL_WINDOW:g} s (a day; a "
                f"window longer than the run never fires), got {self.stall_window!r}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class FaultParams(Validated):
    """Sensor faults injected between the LiDAR and the filter (SPEC §8), each seeded.

    Per-ray faults are drawn independently for every ray of every new scan: one uniform draw
    decides whether the ray drops out, reads NaN or reads a spurious range (so the three
    shares must sum to at most 1). The Gaussian range noise of SPEC §8 is
    :attr:`LidarParams.noise_std`, applied by the LiDAR itself before these.

    Parameters
    ----------
    dropout : float
        Share of rays that return nothing: they read ``range_max`` and are flagged as no
        return, a lie no filter can detect [-].
    nan : float
        Share of rays that read NaN [-].
    spurious : float
        Share of rays that read a short random range, uniform in
        ``[range_min, spurious_range]`` (a phantom return) [-].
    spurious_range : float
        Longest spurious range [m].
    frozen_after : float or None
        The scan stops updating at this time [s]: the filter keeps the last scan taken
        before it, whose age then grows; None (default) never freezes.
    delay : int
        Each scan reaches the filter this many scan periods late; before the first delayed
        scan arrives the filter holds a scan of unknown rays (NaN) that is already stale.

    Examples
    --------
    >>> FaultParams(nan=0.1).active, FaultParams().active
    (True, False)
    >>> FaultParams(dropout=0.6, nan=0.6)
    Traceback (most recent call last):
    ...
    ValueError: FaultParams: dropout + nan + spurious must be <= 1 (each ray has one fault), got 1.2
    """

    dropout: float = ranged(0.0, 0.0, 1.0, "-")
    nan: float = ranged(0.0, 0.0, 1.0, "-")
    spurious: float = ranged(0.0, 0.0, 1.0, "-")
    spurious_range: float = positive(1.0, "m")
    frozen_after: float | None = None
    delay: int = field(default=0, metadata={"int": 0})

    def _check_relations(self) -> None:
        total = self.dropout + self.nan + self.spurious
        if total > 1.0:
            raise ValueError(
                "FaultParams: dropout + nan + spurious must be <= 1 (each ray has one fault), "
                f"got {total:g}"
            )
        t = self.frozen_after
        if t is not None and (
            isinstance(t, bool)
            or not isinstance(t, (int, float, np.floating))
            or not (math.isfinite(t) and t >= 0)
        ):
            raise ValueError(
                f"FaultParams.frozen_after must be None (never) or finite and >= 0 [s], got {t!r}"
            )

    @property
    def per_ray(self) -> bool:
        """Whether any per-ray fault (dropout, NaN, spurious) is on."""
        return self.dropout + self.nan + self.spurious > 0

    @property
    def active(self) -> bool:
        """Whether any fault is on."""
        return self.per_ray or self.frozen_after is not None or self.delay > 0


class ControllerParams(Validated):
    """Base of the controllers' gain sets; ``name`` is the registry key."""

    __slots__ = ()
    name: ClassVar[str]


@dataclass(frozen=True, slots=True, kw_only=True)
class PParams(ControllerParams):
    """Gains of the proportional controller ``v = Kp_lin d``, ``ω = Kp_ang α`` (SPEC §3).

    Parameters
    ----------
    kp_lin : float
        Linear gain [1/s], SPEC range 0.1-5.0.
    kp_ang : float
        Angular gain [1/s], SPEC range 0.5-8.0.
    """

    name: ClassVar[str] = "p"
    kp_lin: float = ranged(0.8, 0.1, 5.0, "1/s")
    kp_ang: float = ranged(2.5, 0.5, 8.0, "1/s")


@dataclass(frozen=True, slots=True, kw_only=True)
class PIDParams(ControllerParams):
    """Gains of the two independent PID loops of SPEC (9).

    Parameters
    ----------
    kp_lin, ki_lin, kd_lin : float
        Linear channel (error ``d``): ``Kp`` [1/s] 0.1-5.0, ``Ki`` [1/s²] 0-1, ``Kd`` [-] 0-1.
    kp_ang, ki_ang, kd_ang : float
        Angular channel (error ``α``): ``Kp`` [1/s] 0.5-8.0, ``Ki`` [1/s²] 0-1, ``Kd`` [-] 0-1.
    integral_limit : float
        Anti-windup clamp of each integral ``∫e dt`` (SPEC: ±0.5) [m s or rad s].
    """

    name: ClassVar[str] = "pid"
    kp_lin: float = ranged(0.8, 0.1, 5.0, "1/s")
    ki_lin: float = ranged(0.05, 0.0, 1.0, "1/s^2")
    kd_lin: float = ranged(0.15, 0.0, 1.0, "-")
    kp_ang: float = ranged(2.5, 0.5, 8.0, "1/s")
    ki_ang: float = ranged(0.03, 0.0, 1.0, "1/s^2")
    kd_ang: float = ranged(0.2, 0.0, 1.0, "-")
    integral_limit: float = positive(0.5, "m s | rad s")


@dataclass(frozen=True, slots=True, kw_only=True)
class PurePursuitParams(ControllerParams):
    """Pure pursuit, SPEC (10)-(11).

    Parameters
    ----------
    lookahead : float
        Look-ahead distance ``L_d`` [m], SPEC range 0.1-2.0.
    kp : float
        Speed gain of ``v = Kp d`` [1/s], SPEC range 0.1-3.0; ``v`` is halved when ``d < L_d``.
    steering : {"seed", "curvature"}
        ``"seed"``: ``ω = 2 sin(α) / L_d`` as SPEC (10) is written; ``"curvature"``:
        ``ω = v κ`` with ``κ = 2 sin(α) / L_d``, the geometry the seed derives it from.
    """

    name: ClassVar[str] = "pp"
    lookahead: float = ranged(0.5, 0.1, 2.0, "m")
    kp: float = ranged(0.6, 0.1, 3.0, "1/s")
    steering: Literal["seed", "curvature"] = choice("seed", "seed", "curvature")


@dataclass(frozen=True, slots=True, kw_only=True)
class StateMachineParams(ControllerParams):
    """The TURN/DRIVE state machine of SPEC §3.

    TURN (``ω = k_turn α``, ``v = 0``) while ``|α| > tol``, DRIVE (``v = k_drive_lin d``,
    ``ω = k_drive_ang α``) otherwise. With ``hysteresis = h > 0`` the machine enters TURN
    above ``tol + h`` and leaves it below ``tol - h``.

    Parameters
    ----------
    tol : float
        Heading-error threshold [rad] (SPEC decision: 0.3).
    hysteresis : float
        Half-width of the switching band [rad] (SPEC decision: 0, as the seed).
    k_turn : float
        TURN-mode heading gain [1/s] (seed: 2).
    k_drive_lin, k_drive_ang : float
        DRIVE-mode distance and heading gains [1/s] (seed: 0.8 and 1).
    """

    name: ClassVar[str] = "sm"
    tol: float = ranged(0.3, 0.0, math.pi, "rad", lo_open=True)
    hysteresis: float = nonnegative(0.0, "rad")
    k_turn: float = positive(2.0, "1/s")
    k_drive_lin: float = positive(0.8, "1/s")
    k_drive_ang: float = positive(1.0, "1/s")

    def _check_relations(self) -> None:
        if self.hysteresis >= self.tol:
            raise ValueError(
                f"StateMachineParams.hysteresis must be < tol = {self.tol!r}, "
                f"got {self.hysteresis!r}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class MPCParams(ControllerParams):
    """Linear time-varying model-predictive tracking, SPEC §6 (``mpc``).

    Parameters
    ----------
    horizon : int
        Prediction horizon ``N`` [ticks] (SPEC: 20, 0.4 s at 50 Hz), 2 to 1000 (a size
        bound: the QP grows with ``N`` and is built per robot).
    v_nom : float
        Nominal speed of the reference [m/s] (SPEC: 0.3).
    c_kappa : float
        Slow-down length of the speed profile ``v_ref = v_nom / (1 + c_κ κ)`` [m] (SPEC: 1.0).
    w_position : float
        Weight on the squared position error to the reference points [1/m²].
    w_heading : float
        Weight on the squared heading error to the reference's tangent [1/rad²].
    w_rate : float
        Weight on the squared change of the command from tick to tick (``v`` [s²/m²] and
        ``ω`` [s²/rad²] alike).
    w_input : float
        Small weight on the squared change of the plan from the one the model is linearised
        along, which keeps the QP strictly convex.
    eps : float
        OSQP's absolute and relative tolerance (not its loose default 1e-3).
    max_iter : int
        OSQP's iteration limit per solve.
    """

    name: ClassVar[str] = "mpc"
    # Size bound: the QP has (5 + 2) N variables and is built and solved per robot per tick;
    # 1000 steps (20 s at 50 Hz) is fifty times SPEC's 0.4 s, and 10**9 would hang the build.
    horizon: int = field(default=20, metadata={"int": 2, "int_max": 1000})
    v_nom: float = positive(0.3, "m/s")
    c_kappa: float = nonnegative(1.0, "m")
    w_position: float = positive(10.0, "1/m^2")
    w_heading: float = nonnegative(0.5, "1/rad^2")
    w_rate: float = nonnegative(0.2, "s^2/m^2")
    w_input: float = positive(1e-3, "s^2/m^2")
    eps: float = positive(1e-6, "-")
    max_iter: int = field(default=400, metadata={"int": 1})


def gain_box(params_type: type[ControllerParams], *names: str) -> dict[str, tuple[float, float]]:
    """SPEC's range of each named gain, read from the parameter class.

    Parameters
    ----------
    params_type : type
        A controller parameter class such as :class:`PIDParams`.
    *names : str
        Field names; all ranged fields when none are given.

    Returns
    -------
    dict
        ``{name: (low, high)}`` in field order.

    Examples
    --------
    >>> gain_box(PIDParams, "kp_ang", "ki_ang")
    {'kp_ang': (0.5, 8.0), 'ki_ang': (0.0, 1.0)}
    """
    ranged = {f.name: f for f in fields(params_type) if "hi" in f.metadata}  # type: ignore[arg-type]
    unknown = [n for n in names if n not in ranged]
    if unknown:
        raise ValueError(
            f"gain_box: {params_type.__name__} has no ranged gain {unknown[0]!r}; "
            f"allowed: {', '.join(ranged)}"
        )
    chosen = names or tuple(ranged)
    return {n: (float(ranged[n].metadata["lo"]), float(ranged[n].metadata["hi"])) for n in chosen}


# Parameters of the obstacle-avoidance filters (SPEC §4). They live here, beside the
# controllers' gains, so that every SPEC default is in one file and validated the same way.


class _FilterParams(Validated):
    """Base of the filters' parameter sets: the zones and robot they are handed are checked.

    ``zones`` must be a :class:`ZoneParams`, and a ``robot`` field, where a filter has one, a
    :class:`RobotParams`.
    """

    __slots__ = ()

    def _check_relations(self) -> None:
        name = type(self).__name__
        zones = getattr(self, "zones", None)
        if not isinstance(zones, ZoneParams):
            raise ValueError(f"{name}.zones must be a ZoneParams, got {type(zones).__name__}")
        if hasattr(self, "robot") and not isinstance(self.robot, RobotParams):
            raise ValueError(f"{name}.robot must be a RobotParams, got {type(self.robot).__name__}")


@dataclass(frozen=True, slots=True, kw_only=True)
class PotentialFieldParams(_FilterParams):
    """The potential-field filter, SPEC (12)-(13).

    Parameters
    ----------
    zones : ZoneParams
        Detection, warning and critical radii and the emergency-stop cone.
    k_steer : float
        Steering gain of ``ω_safe = ω_cmd + k_steer angle(F_rep)`` [1/s] (SPEC decision: 1).
    """

    zones: ZoneParams = field(default_factory=ZoneParams)
    k_steer: float = nonnegative(1.0, "1/s")


@dataclass(frozen=True, slots=True, kw_only=True)
class DWAParams(_FilterParams):
    """The sector filter SPEC calls DWA, eqs. (14)-(15).

    Parameters
    ----------
    zones : ZoneParams
        Detection, warning and critical radii and the emergency-stop cone.
    k_turn : float
        Numerator of the turn term ``± k_turn / max(r_front, r_floor)`` of (15) [m rad/s]
        (seed: 1.5).
    r_floor : float
        Floor of the front range in (15), bounding the turn rate [m] (seed: 0.1).
    front_half_angle : float
        The front sector is ``|φ| <= front_half_angle`` [rad] (SPEC: 30°).
    side_angle : float
        The side sectors reach from ``front_half_angle`` to ``side_angle`` on either side [rad]
        (SPEC: 90°).
    """

    zones: ZoneParams = field(default_factory=ZoneParams)
    k_turn: float = positive(1.5, "m rad/s")
    r_floor: float = positive(0.1, "m")
    front_half_angle: float = ranged(math.radians(30.0), 0.0, math.pi / 2, "rad", lo_open=True)
    side_angle: float = ranged(math.radians(90.0), 0.0, math.pi, "rad", lo_open=True)

    def _check_relations(self) -> None:
        _FilterParams._check_relations(self)
        if self.side_angle <= self.front_half_angle:
            raise ValueError(
                f"DWAParams.side_angle must be > front_half_angle = {self.front_half_angle!r}, "
                f"got {self.side_angle!r}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class QPParams(_FilterParams):
    """The OSQP safety filter ``qp`` (SPEC §4): DWA posed as a minimal-intervention QP.

    Parameters
    ----------
    zones : ZoneParams
        ``r_det``: the returns that give a barrier row; ``r_crit`` and the cone only matter
        with ``emergency_stop`` on.
    robot : RobotParams
        The robot the barrier is written for: its model parameters (the RK4 step), clamp box
        and disc radius. It must be the simulated robot's.
    dt : float
        Tick of the RK4 step the rows are linearised through [s] (SPEC: 0.02).
    gamma : float
        Decay rate of the discrete barrier condition ``h(x⁺) >= (1 - γ) h(x)`` [-] (SPEC: 0.2).
    w_omega : float
        Weight of ``(ω - ω_nom)²`` against ``(v - v_nom)²`` [s²/rad²·m²/s²] (SPEC: 0.1).
    margin : float or None
        Clearance kept beyond ``robot.robot_radius`` from every return [m]. None (default):
        derived for the robot and the LiDAR (:attr:`margin_m`): the sum of the terms stated in
        :mod:`toolbox.avoidance.safety_filter`, about 0.024 m for SPEC's robot and 72 rays.
        A number is used as given; the guarantee holds only where it is at least the derived
        value.
    capsule_min, capsule_max : float
        Length of the capsule ahead of the rest point at rest and at most [m] (0.1, 0.5).
    capsule_time : float
        The capsule grows by ``capsule_time v`` with the forward speed [s] (0.4: full length
        at 1 m/s).
    slack_penalty : float
        Price of the slack of the fallback QP per unit [-] (SPEC: >= 1e4).
    relief : float
        Each row's bound is capped at ``-relief`` below what the stop achieves, so the stop is
        never the only feasible point [m] (1e-4, the prototype's 0.1 mm).
    break_symmetry : bool
        The rule that turns the nominal ``ω`` toward the freer side while the QP holds the
        robot back, and backs off when held for ``stuck_time`` (off: strictly minimal
        intervention, and head-on deadlocks).
    held_ratio : float
        The robot is held when the QP cut ``v`` below ``held_ratio v_nom`` [-] (0.5).
    turn_rate : float
        The nominal ``ω`` the rule substitutes while held [rad/s] (1.0).
    side_memory : float
        A chosen side is kept this long after the robot was last held [s] (3.0).
    stuck_time, back_off_time : float
        Held this long, the robot backs off for ``back_off_time`` [s] (1.0, 0.5).
    back_off_speed : float
        Nominal reverse speed while backing off [m/s] (0.2).
    eps_abs, eps_rel : float
        OSQP tolerances, with polishing (1e-4: at OSQP's 1e-3 default without polishing,
        solutions break rows by about 1e-3).
    max_iter : int
        OSQP iteration limit (4000).
    max_rows : int
        Barrier rows one QP holds: the binding rows most violated by the nominal command
        (16; the worlds shipped bind at most 11 at once; fewer rows, faster ADMM). Every
        binding row is still post-checked.
    check_tol : float
        A solution is accepted only if it breaks no row (normalised to unit gradient, so in
        units of the command) nor the box by more than this [-] (1e-5).
    emergency_stop : bool
        Apply SPEC §4's emergency stop after the QP too (the ablation; SPEC: off for ``qp``).
    held_scans : int
        Scans whose trusted returns are kept as world points and held as barrier rows: the
        latest and the ``held_scans - 1`` before it (6, 0.6 s at 10 Hz). Decision (SPEC §8):
        a return the latest scan lost (a dropout) or read too far (noise) is still held from
        the scans before; for static obstacles a held world point stays exact while the
        robot moves, so holding more only adds true surface points. 1 uses the latest only.
        Measured on 12 clutter worlds with PID: with 3 held scans half the rays dropping out
        still let 5 of 12 runs graze an obstacle, with 6 none did. A held point becomes a
        barrier row only where the latest scan lacks it (see ``safety_filter._lost``).
        Beyond them, a point is kept until a scan holds evidence about it (a trusted return
        beyond it, or as near), never because returns stop (``SafetyFilter._hold``). At
        most 100 (a size bound: ``(held_scans + 2) × n_rays`` points are kept per robot).
    noise_margin : float
        Added margin per metre of the scan's declared range noise σ (``Scan.noise_std``)
        [m/m] (0.5). The robot slides along the barrier's edge, so a surface point read
        too far is an underestimate it acts on; the nearest of the held readings lies below
        the surface on average, and 0.5 σ covers the rest: measured on the same worlds at
        σ = 0.05, 0.2 and 0.5 m, no collision (without it 1, 7 of 12 at 0.2, 0.5 m). A
        declared noise whose margin reaches :attr:`return_range` (σ >= 4 m by default)
        leaves nothing the barrier could keep clear of: the filter stops the robot.
    sight_time : float
        The age of the newest scan the guarantee allows for [s] (0.1: one period at SPEC's
        10 Hz); it sets :attr:`sight_range`, and so the range of the returns used and the
        smallest obstacle covered.
    n_rays : int
        Rays of the LiDAR the derived margin is for (SPEC: 72), 3 to :data:`MAX_RAYS`; a scan
        with another count is refused while ``margin`` is None.
    """

    zones: ZoneParams = field(default_factory=ZoneParams)
    robot: RobotParams = field(default_factory=RobotParams)
    dt: float = positive(DT, "s")
    gamma: float = ranged(0.2, 0.0, 1.0, "-", lo_open=True)
    w_omega: float = positive(0.1, "-")
    margin: float | None = None
    capsule_min: float = nonnegative(0.1, "m")
    capsule_max: float = nonnegative(0.5, "m")
    capsule_time: float = nonnegative(0.4, "s")
    slack_penalty: float = field(default=1e4, metadata={"lo": 1e4, "unit": "-"})
    relief: float = nonnegative(1e-4, "m")
    break_symmetry: bool = field(default=True, metadata={"bool": True})
    held_ratio: float = ranged(0.5, 0.0, 1.0, "-", lo_open=True)
    turn_rate: float = positive(1.0, "rad/s")
    side_memory: float = nonnegative(3.0, "s")
    stuck_time: float = positive(1.0, "s")
    back_off_time: float = nonnegative(0.5, "s")
    back_off_speed: float = nonnegative(0.2, "m/s")
    eps_abs: float = positive(1e-4, "-")
    eps_rel: float = positive(1e-4, "-")
    max_iter: int = field(default=4000, metadata={"int": 1})
    max_rows: int = field(default=16, metadata={"int": 1})
    check_tol: float = positive(1e-5, "-")
    emergency_stop: bool = field(default=False, metadata={"bool": True})
    # Size bound: each robot holds held_scans x n_rays world points, each a candidate row;
    # 100 scans (10 s at 10 Hz) is far beyond the 0.6 s the guarantee needs.
    held_scans: int = field(default=6, metadata={"int": 1, "int_max": 100})
    noise_margin: float = nonnegative(0.5, "m/m")
    sight_time: float = positive(0.1, "s")
    n_rays: int = field(default=72, metadata={"int": 3, "int_max": MAX_RAYS})

    @property
    def margin_m(self) -> float:
        """The margin in use [m]: ``margin``, or where it is None the sum of the stated terms.

        With ``σ = sin(π / n_rays)``, the returns of one scan leave the surface beyond an
        obstacle's outermost return unseen up to half a ray spacing sideways, ``σ r`` at range
        ``r``; at :attr:`sight_range` ``= R + m + reach + v_max sight_time`` that is the
        first term. The second, :data:`MARGIN_FIXED`, covers a circle's bulge between two
        returns, RK4's deviation from the exact stopping path and the solver's tolerances.
        ``m = σ (R + m + reach + v_max sight_time) + MARGIN_FIXED`` solved for ``m``.
        """
        if self.margin is not None:
            return float(self.margin)
        r = self.robot
        sigma = math.sin(math.pi / self.n_rays)
        rest = r.robot_radius + self.stop_reach + r.v_max * self.sight_time
        return (sigma * rest + MARGIN_FIXED) / (1.0 - sigma)

    @property
    def stop_reach(self) -> float:
        """The longest roll under the stop, ``v_max / (k_act + β_lin)`` [m]."""
        r = self.robot
        return r.v_max / (r.k_act + r.beta_lin)

    @property
    def sight_range(self) -> float:
        """Where the robot must first see an obstacle, from the pose of the newest scan [m].

        ``robot_radius + margin + stop_reach + v_max sight_time``: the stopping path's tube
        reaches ``robot_radius + margin + stop_reach`` from the robot, which has moved at
        most ``v_max sight_time`` since the scan. The smallest obstacle the guarantee covers
        follows from the ray spacing at this range
        (:func:`toolbox.avoidance.envelope.min_obstacle_radius`).
        """
        r = self.robot
        return r.robot_radius + self.margin_m + self.stop_reach + r.v_max * self.sight_time

    @property
    def return_range(self) -> float:
        """The range of the returns that give barrier rows [m].

        ``r_det``, or farther for a robot whose stopping path and capsule reach beyond it
        (``sight_range + capsule_max``).
        """
        return max(self.zones.r_det, self.sight_range + self.capsule_max)

    def _check_relations(self) -> None:
        _FilterParams._check_relations(self)
        m = self.margin
        if m is not None and (
            isinstance(m, bool)
            or not isinstance(m, (int, float, np.floating))
            or not (math.isfinite(m) and m >= 0)
        ):
            raise ValueError(f"QPParams.margin must be None or finite and >= 0 [m], got {m!r}")
        if self.capsule_max < self.capsule_min:
            raise ValueError(
                f"QPParams.capsule_max must be >= capsule_min = {self.capsule_min!r}, "
                f"got {self.capsule_max!r}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class VFHParams(_FilterParams):
    """The vector-field-histogram filter, SPEC (16)-(17).

    Parameters
    ----------
    zones : ZoneParams
        ``r_det`` bounds the returns that enter the histogram; ``r_crit`` and the cone are the
        emergency stop's.
    n_bins : int
        Histogram bins over the full circle; bin ``k`` covers
        ``[-π + 2π k / n_bins, -π + 2π (k + 1) / n_bins)`` (SPEC: 36 bins of 10°), 4 to
        3600 (a size bound: 0.1° bins).
    h_free : float
        A bin is free when its density ``h[k] = Σ 1/r_i`` is below it [1/m] (SPEC: 1.0).
    k_gap : float
        Gain of ``ω = k_gap θ_gap`` [1/s] (seed: 0.8).
    speed_factor : float
        ``v = speed_factor v_cmd`` while avoiding [-] (seed: 0.7).
    front_half_angle : float
        Avoidance is active when a bin overlapping ``|φ| <= front_half_angle`` is not free
        [rad] (SPEC: 30°).
    gap_rule : {"widest", "nearest_to_target"}
        ``"widest"``: steer to the centre of the widest gap (the seed's rule; ties to the gap
        nearest the target direction); ``"nearest_to_target"``: the gap nearest the target
        direction (VFH+-style; ties to the wider).
    """

    zones: ZoneParams = field(default_factory=ZoneParams)
    # Size bound: the histogram is n_bins per robot, swept for gaps every tick; 3600 bins
    # (0.1 deg) is a hundred times SPEC's 36 and far finer than the 5 deg between rays.
    n_bins: int = field(default=36, metadata={"int": 4, "int_max": 3600})
    h_free: float = positive(1.0, "1/m")
    k_gap: float = positive(0.8, "1/s")
    speed_factor: float = ranged(0.7, 0.0, 1.0, "-")
    front_half_angle: float = ranged(math.radians(30.0), 0.0, math.pi, "rad", lo_open=True)
    gap_rule: Literal["widest", "nearest_to_target"] = choice(
        "widest", "widest", "nearest_to_target"
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class DWAClassicParams(_FilterParams):
    """The textbook sampled Dynamic Window Approach ``dwa_classic`` (SPEC §4).

    Parameters
    ----------
    zones : ZoneParams
        ``r_det`` caps the clearance term; ``r_crit`` and the cone are the emergency stop's.
    robot : RobotParams
        The robot the filter plans for: its model parameters (the rollouts), clamp box (the
        window) and disc radius (admissibility). It must be the simulated robot's.
    dt : float
        Tick of the loop the filter runs in [s] (SPEC: 0.02); it counts ticks to re-plan.
    window_time : float
        Control period of the filter [s] (SPEC: 0.2), a whole number of ticks. Decision: the
        dynamic window is what (4)-(5) reach from the current ``(v, ω)`` within one period,
        and the filter re-plans once per period, holding its chosen command in between (as
        Fox et al.'s planner runs at its own rate): ten times fewer plans than ticks is what
        makes it affordable in sweeps.
    n_v, n_omega : int
        Grid of velocity pairs over the window (SPEC: 11 x 21), at most 101 x 201 (size
        bounds).
    horizon : float
        Each sample is held this long [s] (SPEC: 2.0), a whole number of ``rollout_dt``: at
        most :data:`MAX_ROLLOUT_STEPS` (200) steps, and ``n_v`` times the steps at most
        :data:`MAX_GRID_STEPS` (2200). A size bound: the rollout of one grid column is one
        CasADi expression of ``n_v × steps`` RK4 steps, built when the filter first plans
        (about 3 s at 2200 on the development machine, SPEC's 11 × 20 in a third of one).
    rollout_dt : float
        Step of the RK4 rollouts [s]. Decision: 0.1 s, not the 0.02 s tick (100 steps per
        rollout); RK4 at 0.1 s with ``k_act = 5`` sits well inside its stability region
        (``(k_act + β) dt = 0.51`` against the real-axis limit 2.79).
    margin : float
        Clearance kept beyond ``robot.robot_radius`` from every return [m] (0.05): it covers
        the arc between two rays 5° apart and the motion between two rollout points.
    alpha_heading, alpha_clearance, alpha_speed : float
        Weights of the normalised heading, clearance and speed terms [-] (SPEC: 0.8, 0.1,
        0.1); at least one must be positive.
    sigma : float
        Scale of the score ``σ (α_h heading + α_c clearance + α_v speed)`` [-] (SPEC's σ; a
        positive scale does not change the choice).
    follow_command : bool
        True (default): the controller's command bounds the linear speed of the window
        (never faster than, nor in another direction from, what the controller asks) and
        passes unchanged while no return is within reach of any rollout. False: the textbook
        planner, which ignores the command (an ablation).
    detour : bool
        True (default): while the straight corridor to the target is blocked, the heading
        term aims at the target turned onto the nearest free direction (the escape from the
        local minimum in front of an obstacle). False: always at the target, as SPEC words
        it (an ablation; it stalls head-on).
    backend : {"auto", "c", "vm"}
        How the rollouts are evaluated: ``"c"`` compiled to C (:mod:`toolbox.codegen`),
        ``"vm"`` CasADi's virtual machine, ``"auto"`` C when a compiler is found. The results
        agree to round-off.
    """

    zones: ZoneParams = field(default_factory=ZoneParams)
    robot: RobotParams = field(default_factory=RobotParams)
    dt: float = positive(DT, "s")
    window_time: float = positive(0.2, "s")
    # Size bounds (SPEC 11 x 21): the plan of each robot scores n_v n_omega rollouts every
    # window; with _check_relations' bound on n_v x steps a robot's rollouts stay a few MB.
    n_v: int = field(default=11, metadata={"int": 2, "int_max": 101})
    n_omega: int = field(default=21, metadata={"int": 2, "int_max": 201})
    horizon: float = positive(2.0, "s")
    rollout_dt: float = positive(0.1, "s")
    margin: float = nonnegative(0.05, "m")
    alpha_heading: float = nonnegative(0.8, "-")
    alpha_clearance: float = nonnegative(0.1, "-")
    alpha_speed: float = nonnegative(0.1, "-")
    sigma: float = positive(1.0, "-")
    follow_command: bool = field(default=True, metadata={"bool": True})
    detour: bool = field(default=True, metadata={"bool": True})
    backend: Literal["auto", "c", "vm"] = choice("auto", "auto", "c", "vm")

    def _check_relations(self) -> None:
        _FilterParams._check_relations(self)
        for name, step, step_name in (
            ("window_time", self.dt, "dt"),
            ("horizon", self.rollout_dt, "rollout_dt"),
        ):
            ratio = getattr(self, name) / step
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(
                    f"DWAClassicParams.{name} must be a whole number >= 1 of {step_name} = "
                    f"{step!r} s, got {getattr(self, name)!r}"
                )
        steps = round(self.horizon / self.rollout_dt)
        if steps > MAX_ROLLOUT_STEPS:
            raise ValueError(
                f"DWAClassicParams.horizon must be at most {MAX_ROLLOUT_STEPS} rollout_dt = "
                f"{MAX_ROLLOUT_STEPS * self.rollout_dt:g} s, got {self.horizon!r} "
                f"({steps} steps)"
            )
        if self.n_v * steps > MAX_GRID_STEPS:
            raise ValueError(
                f"DWAClassicParams: n_v x horizon steps must be at most {MAX_GRID_STEPS} "
                f"(the RK4 steps of one grid column's expression), got n_v = {self.n_v} x "
                f"{steps} steps = {self.n_v * steps}"
            )
        if self.alpha_heading + self.alpha_clearance + self.alpha_speed <= 0:
            raise ValueError(
                "DWAClassicParams needs a positive weight among alpha_heading, "
                "alpha_clearance and alpha_speed, got all 0"
            )
