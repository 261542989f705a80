"""Identify the robot's model, SPEC (4)-(5), from its own logs of commands and odometry.

The parameters ``k_act``, ``beta_lin`` and ``beta_ang`` of the model (the user's
:class:`~toolbox.model.Model` or SPEC's), optionally an input delay, are estimated by weighted
least squares of the prediction error over segments (multiple shooting without continuity
constraints): the log is cut into segments of a few seconds, each with its own initial state
``[x, y, θ, v, ω]`` as a nuisance variable, and every segment is integrated from it through
the model's own RK4 step (:func:`toolbox.model.rk4`) under the logged command, held
zero-order from its stamp to the next. The sum over all odometry samples of the squared,
per-channel weighted differences between the integrated and the logged pose (and speeds,
where the log has them) is minimised by Levenberg-Marquardt with CasADi's exact Jacobians.

Statistics, and what they assume:

* each output channel (``x``, ``y``, ``theta``, ``v``, ``omega``) has white Gaussian noise of
  its own standard deviation, estimated from its residuals (``N - p`` degrees of freedom
  shared out by channel), and the fit is reweighted with it;
* the covariance of the estimates is ``(JᵀWJ)⁻¹`` at the optimum (the Gauss-Newton
  information matrix, the segments' initial states eliminated), and the 95 % intervals are
  Student-t intervals of it; with a delay search they are conditional on the chosen delay;
* the delay is searched on a grid (multiples of the log's median step by default, its
  derivative being undefined); its 95 % interval is the set of grid delays whose cost lies
  within ``χ²₁(0.95) = 3.84`` of the minimum (a profile-likelihood interval);
* fit % per output is MATLAB ``compare``'s ``100 (1 - ‖y - ŷ‖ / ‖y - mean y‖)`` of a
  simulation over the held-out end of each log from an initial state fitted to it.

Bad data (a log is untrusted input), and what is done with it:

* a non-finite or unreadable command, an unsorted stamp, a stamp repeated with other values,
  a missing column or topic: :class:`ValueError` naming the file, the row or topic and what
  is allowed;
* a row whose odometry is not finite (NaN, inf, empty): its odometry is dropped (its command
  still holds), and :attr:`Log.notes` says how many;
* a row repeated exactly (same stamp, same values): dropped, noted;
* a gap (an odometry step longer than ``gap`` seconds, a clock that jumped forward, a command
  older than ``gap`` seconds): the log is split there, each part fitted from its own initial
  states, noted; a clock that jumps back is an unsorted stamp, an error;
* too little excitation: the information matrix of the three parameters, scaled to unit
  diagonal, is checked before any estimate is returned; a parameter it cannot separate
  raises :class:`ValueError` naming it and the manoeuvre that would identify it (a log at one
  constant speed cannot tell ``k_act`` from ``beta_lin``: steps in ``v_cmd`` can); a delay
  whose cost profile is flat over the searched grid raises likewise.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 1.0, 0.02)
>>> log = Log(t=t, pose=np.zeros((t.size, 3)), t_cmd=t, cmd=np.zeros((t.size, 2)))
>>> log.n, log.speeds is None
(50, True)
"""

from __future__ import annotations

import csv
import functools
import io
import itertools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from toolbox.files import write_atomically
from toolbox.geometry import wrap_angle
from toolbox.model import Model, check_model, model_key, rk4
from toolbox.params import RobotParams

__all__ = [
    "CHANNELS",
    "PARAMETERS",
    "Identification",
    "Log",
    "fit_percent",
    "identify",
    "plot_identification",
    "read_bag",
    "read_csv",
    "read_log",
    "simulate_log",
    "write_bag",
    "write_csv",
]

#: The estimated parameters of SPEC (4)-(5), in the model's order.
PARAMETERS = ("k_act", "beta_lin", "beta_ang")
#: The output channels a log may hold: pose always, speeds where measured.
CHANNELS = ("x", "y", "theta", "v", "omega")

#: Columns a CSV log must have (SPEC §10).
_REQUIRED = ("t", "v_cmd", "omega_cmd", "x", "y", "theta")
#: Largest log file read [bytes]: 1 GiB, a size bound on untrusted input (a day at 50 Hz is
#: about 400 MB of CSV).
MAX_LOG_BYTES = 1 << 30
#: Reference sizes of k_act, beta_lin, beta_ang [1/s] for the excitation check: a standard
#: error above half of ``max(|estimate|, reference)`` is not an estimate (SPEC's drags are
#: 0.1 1/s, so an error of 0.1 1/s on a drag near 0 already says nothing).
_REFERENCE = np.array([1.0, 0.2, 0.2])
#: Most odometry samples fitted at once: 2.5e5 (83 minutes at 50 Hz), a size bound; the fit
#: peaks at about 4 kB of arrays per sample (states, sensitivities, weighted Jacobians and
#: their copies: 3.9 kB measured with tracemalloc on a 3000-sample log), 1 GB at the bound.
#: Minutes of varied driving identify the model; hours add nothing but memory.
MAX_SAMPLES = 250_000
#: χ²₁ quantile at 0.95: the profile-likelihood threshold of the delay's interval.
_CHI2_95 = 3.841458820694124
#: Floor of a channel's noise standard deviation [m, rad, m/s, rad/s]: noise-free logs
#: (simulated) would otherwise get infinite weights.
_SIGMA_FLOOR = 1e-7

#: What to drive to identify a parameter the data leave undetermined.
_MANOEUVRE = {
    "k_act": "steps (or a chirp) in v_cmd and omega_cmd: the speed's rise after a step "
    "measures the lag",
    "beta_lin": "steps in v_cmd between distinct speeds, each held until the speed settles: "
    "the settled speed against the command separates beta_lin from k_act",
    "beta_ang": "steps in omega_cmd between distinct turn rates, each held until the turn "
    "rate settles: the settled rate against the command separates beta_ang from k_act",
    "v_max": "v_cmd beyond the robot's limit, held until the speed settles",
    "omega_max": "omega_cmd beyond the robot's limit, held until the turn rate settles",
}


def _array(value: ArrayLike, name: str, shape: tuple[int | None, ...]) -> NDArray[np.float64]:
    a = np.array(value, dtype=float)
    ok = a.ndim == len(shape) and all(s is None or a.shape[i] == s for i, s in enumerate(shape))
    if not ok:
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"Log.{name} must have shape {want}, got {a.shape}")
    return a


@dataclass(frozen=True, eq=False)
class Log:
    """One log of a robot: odometry samples and the commands that drove it (SPEC §10).

    Parameters
    ----------
    t : array_like, shape (n,)
        Odometry stamps [s], strictly increasing.
    pose : array_like, shape (n, 3)
        Odometry ``x, y`` [m] and ``theta`` [rad] at ``t``.
    t_cmd : array_like, shape (m,)
        Command stamps [s], strictly increasing; each command holds until the next.
    cmd : array_like, shape (m, 2)
        ``v_cmd`` [m/s] and ``omega_cmd`` [rad/s].
    speeds : array_like, shape (n, 2), optional
        Measured ``v`` [m/s] and ``omega`` [rad/s] at ``t``; None when not logged.
    name : str, optional
        Where it came from (a file name), for messages.
    notes : tuple of str, optional
        What the reader did to the data (rows dropped, ...), for the report.

    Raises
    ------
    ValueError
        When a shape is wrong, a value is not finite, or stamps are not strictly increasing.
    """

    t: NDArray[np.float64]
    pose: NDArray[np.float64]
    t_cmd: NDArray[np.float64]
    cmd: NDArray[np.float64]
    speeds: NDArray[np.float64] | None = None
    name: str = "log"
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        t = _array(self.t, "t", (None,))
        pose = _array(self.pose, "pose", (t.size, 3))
        t_cmd = _array(self.t_cmd, "t_cmd", (None,))
        cmd = _array(self.cmd, "cmd", (t_cmd.size, 2))
        speeds = None if self.speeds is None else _array(self.speeds, "speeds", (t.size, 2))
        arrays = {"t": t, "pose": pose, "t_cmd": t_cmd, "cmd": cmd, "speeds": speeds}
        for key, a in arrays.items():
            if a is not None and not np.all(np.isfinite(a)):
                raise ValueError(f"{self.name}: Log.{key} must be finite, got a NaN or inf")
        for key in ("t", "t_cmd"):
            a = arrays[key]
            assert a is not None
            if a.size == 0:
                raise ValueError(f"{self.name}: Log.{key} is empty")
            bad = np.flatnonzero(np.diff(a) <= 0)
            if bad.size:
                i = int(bad[0])
                raise ValueError(
                    f"{self.name}: Log.{key} must be strictly increasing, got "
                    f"{float(a[i + 1])!r} after {float(a[i])!r} (index {i + 1})"
                )
        for key, a in arrays.items():
            if a is not None:
                a.setflags(write=False)
            object.__setattr__(self, key, a)
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def n(self) -> int:
        """Number of odometry samples."""
        return int(self.t.size)


# ------------------------------------------------------------------------------------------
# Reading logs


def _check_size(path: Path) -> None:
    size = path.stat().st_size
    if size > MAX_LOG_BYTES:
        raise ValueError(
            f"{path}: a log must be at most {MAX_LOG_BYTES} bytes (a size bound), got {size}"
        )


def read_csv(path: str | os.PathLike[str]) -> Log:
    r"""Read a CSV log of SPEC §10: a header row naming ``t, v_cmd, omega_cmd, x, y, theta``.

    Optional columns ``v`` and ``omega`` are the measured speeds (both or neither); other
    columns are ignored. Rows may be irregularly spaced; each row's command holds until the
    next row. Rows whose odometry is not finite are dropped (their command kept), rows
    repeated exactly are dropped; :attr:`Log.notes` says so.

    Parameters
    ----------
    path : path
        The CSV file.

    Returns
    -------
    Log
        The log, ``t_cmd`` the rows' stamps.

    Raises
    ------
    ValueError
        When the file is not a CSV with the required columns, a cell is not a number, a
        command is not finite, or the stamps are not strictly increasing (a clock that
        jumped back), naming the row.

    Examples
    --------
    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = path.write_text("t,v_cmd,omega_cmd,x,y,theta\n0,0.5,0,0,0,0\n0.02,0.5,0,0,0,0\n")
    >>> read_csv(path).cmd[:, 0]
    array([0.5, 0.5])
    """
    path = Path(path)
    _check_size(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text CSV file ({exc.reason})") from None
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"{path}: empty, expected a header row {','.join(_REQUIRED)}")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in _REQUIRED if c not in header]
    if missing:
        raise ValueError(
            f"{path}: the header must name the columns {', '.join(_REQUIRED)} (SPEC §10), "
            f"missing {', '.join(missing)}; found {', '.join(header) or 'none'}"
        )
    has_v, has_w = "v" in header, "omega" in header
    if has_v != has_w:
        raise ValueError(
            f"{path}: measured speeds need both columns v and omega, found only "
            f"{'v' if has_v else 'omega'}"
        )
    wanted = [*_REQUIRED, *(("v", "omega") if has_v else ())]
    for c in wanted:
        if header.count(c) > 1:
            raise ValueError(f"{path}: the column {c!r} appears {header.count(c)} times")
    index = [header.index(c) for c in wanted]
    data = np.empty((len(rows) - 1, len(wanted)))
    for r, row in enumerate(rows[1:]):
        line = r + 2
        if len(row) < len(header):
            raise ValueError(f"{path}: row {line} has {len(row)} cells, the header {len(header)}")
        for j, i in enumerate(index):
            cell = row[i].strip()
            if cell == "":
                data[r, j] = math.nan
                continue
            try:
                data[r, j] = float(cell)
            except ValueError:
                raise ValueError(
                    f"{path}: row {line}, column {wanted[j]}: not a number, got {cell!r:.40}"
                ) from None
    if data.shape[0] == 0:
        raise ValueError(f"{path}: no data rows below the header")
    return _log_from_rows(data, has_v, str(path))


def _log_from_rows(data: NDArray[np.float64], has_speeds: bool, name: str) -> Log:
    """A :class:`Log` from rows ``[t, v_cmd, omega_cmd, x, y, theta, (v, omega)]``."""
    notes: list[str] = []
    t = data[:, 0]
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        raise ValueError(f"{name}: row {int(bad_t[0]) + 2}: t must be finite, got {t[bad_t[0]]}")
    bad_cmd = np.flatnonzero(~np.all(np.isfinite(data[:, 1:3]), axis=1))
    if bad_cmd.size:
        i = int(bad_cmd[0])
        raise ValueError(
            f"{name}: row {i + 2}: the command (v_cmd, omega_cmd) must be finite, got "
            f"{tuple(data[i, 1:3])}; a command cannot be guessed"
        )
    # Exact repeats (a logger writing a row twice) are dropped; a stamp repeated with other
    # values, or going back, is an error: which row to believe is not ours to guess.
    same = np.flatnonzero(np.diff(t) == 0)
    drop = np.zeros(t.size, dtype=bool)
    for i in same.tolist():
        a, b = data[i], data[i + 1]
        equal = np.all((a == b) | (np.isnan(a) & np.isnan(b)))
        if not equal:
            raise ValueError(
                f"{name}: rows {i + 2} and {i + 3} have the same stamp t={float(t[i])!r} with "
                "different values; stamps must be strictly increasing"
            )
        drop[i + 1] = True
    if drop.any():
        notes.append(f"dropped {int(drop.sum())} exactly repeated rows")
        data, t = data[~drop], t[~drop]
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0])
        raise ValueError(
            f"{name}: t must be strictly increasing (SPEC §10), got {float(t[i + 1])!r} after "
            f"{float(t[i])!r} (data row {i + 2}): unsorted rows or a clock that jumped back"
        )
    odo = data[:, 3:]
    good = np.all(np.isfinite(odo), axis=1)
    if not good.all():
        notes.append(
            f"dropped the odometry of {int((~good).sum())} rows that were not finite "
            "(NaN, inf or empty); their commands hold"
        )
    if good.sum() == 0:
        raise ValueError(f"{name}: no row has finite odometry (x, y, theta)")
    speeds = odo[good, 3:5] if has_speeds else None
    return Log(
        t=t[good],
        pose=odo[good, :3],
        t_cmd=t,
        cmd=data[:, 1:3],
        speeds=speeds,
        name=name,
        notes=tuple(notes),
    )


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def read_bag(
    path: str | os.PathLike[str],
    *,
    cmd_topic: str = "/cmd_vel",
    odom_topic: str = "/odom",
    speeds: bool = True,
) -> Log:
    """Read a ROS 2 bag (rosbag2, sqlite3 or MCAP storage) with the ``rosbags`` library.

    ``geometry_msgs/msg/Twist`` or ``TwistStamped`` on ``cmd_topic`` are the commands
    (``linear.x``, ``angular.z``), stamped by their header or, for ``Twist``, by the time
    the bag recorded them; ``nav_msgs/msg/Odometry`` on ``odom_topic`` gives the pose (yaw
    from the quaternion) and the measured speeds (``twist.twist``), stamped by its header
    (by the record time when every header stamp is zero). No ROS installation is needed.

    Parameters
    ----------
    path : path
        The bag's folder (with ``metadata.yaml``) or its ``.db3``/``.mcap`` file.
    cmd_topic : str, optional
        Topic of the commands.
    odom_topic : str, optional
        Topic of the odometry.
    speeds : bool, optional
        Use the odometry's twist as measured speeds (dropped, with a note, when it is zero
        throughout while the pose moves: a driver that does not fill it).

    Returns
    -------
    Log
        Times in seconds from the bag's first message of the two topics.

    Raises
    ------
    ValueError
        When the bag cannot be read, a topic is missing or has another type (the message
        lists the bag's topics), or the data are bad as for :func:`read_csv`.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such bag")
    bag = path if path.is_dir() else path.parent
    store = get_typestore(Stores.ROS2_HUMBLE)
    try:
        reader = AnyReader([bag], default_typestore=store)
        reader.open()
    except Exception as exc:  # rosbags raises its own errors for every unreadable bag
        raise ValueError(
            f"{path}: not a readable ROS 2 bag ({type(exc).__name__}: {exc})"
        ) from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        kinds = {
            cmd_topic: ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"),
            odom_topic: ("nav_msgs/msg/Odometry",),
        }
        listing = ", ".join(f"{k} ({v})" for k, v in sorted(topics.items())) or "none"
        for topic, types in kinds.items():
            if topic not in topics:
                raise ValueError(
                    f"{path}: no topic {topic!r} in the bag (topics: {listing}); choose one "
                    "with cmd_topic= / odom_topic= (--cmd-topic, --odom-topic)"
                )
            if topics[topic] not in types:
                raise ValueError(
                    f"{path}: topic {topic!r} has type {topics[topic]}, expected "
                    f"{' or '.join(types)}"
                )
        cmd_rows: list[tuple[int, float, float]] = []
        odo_rows: list[tuple[int, int, float, float, float, float, float]] = []
        conns = [c for c in reader.connections if c.topic in kinds]
        for conn, stamp, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.topic == cmd_topic:
                if conn.msgtype.endswith("TwistStamped"):
                    when, twist = _stamp(msg.header), msg.twist
                else:
                    when, twist = int(stamp), msg
                cmd_rows.append((when, float(twist.linear.x), float(twist.angular.z)))
            else:
                p, tw = msg.pose.pose, msg.twist.twist
                odo_rows.append(
                    (
                        _stamp(msg.header),
                        int(stamp),
                        float(p.position.x),
                        float(p.position.y),
                        _yaw(p.orientation),
                        float(tw.linear.x),
                        float(tw.angular.z),
                    )
                )
    finally:
        reader.close()
    notes: list[str] = []
    for topic, rows in ((cmd_topic, cmd_rows), (odom_topic, odo_rows)):
        if not rows:
            raise ValueError(f"{path}: topic {topic!r} has no messages")
    header_ns = np.array([r[0] for r in odo_rows], dtype=np.int64)
    if np.all(header_ns == 0):
        header_ns = np.array([r[1] for r in odo_rows], dtype=np.int64)
        notes.append("odometry headers are unstamped: the bag's record times are used")
    cmd_ns = np.array([r[0] for r in cmd_rows], dtype=np.int64)
    origin = min(int(header_ns.min()), int(cmd_ns.min()))
    t_odo = np.asarray((header_ns - origin) * 1e-9, dtype=np.float64)
    t_cmd = np.asarray((cmd_ns - origin) * 1e-9, dtype=np.float64)
    values = np.array([r[2:] for r in odo_rows], dtype=float)
    cmd = np.array([r[1:] for r in cmd_rows], dtype=float)
    t_odo, values, n1 = _sorted_unique(t_odo, values, f"{path}: {odom_topic}")
    t_cmd, cmd, n2 = _sorted_unique(t_cmd, cmd, f"{path}: {cmd_topic}")
    if n1 or n2:
        notes.append(f"dropped {n1 + n2} exactly repeated messages")
    if not np.all(np.isfinite(cmd)):
        raise ValueError(f"{path}: {cmd_topic}: a command is not finite; it cannot be guessed")
    good = np.all(np.isfinite(values[:, :3]), axis=1)
    if not good.all():
        notes.append(f"dropped {int((~good).sum())} odometry messages that were not finite")
    t_odo, values = t_odo[good], values[good]
    if t_odo.size == 0:
        raise ValueError(f"{path}: {odom_topic}: no message has a finite pose")
    measured: NDArray[np.float64] | None = values[:, 3:5]
    assert measured is not None
    if not speeds or not np.all(np.isfinite(measured)):
        if speeds:
            notes.append("the odometry's twist is not finite throughout: speeds not used")
        measured = None
    elif np.all(measured == 0) and np.ptp(values[:, :2], axis=0).max() > 0:
        notes.append("the odometry's twist is zero throughout while the pose moves: not used")
        measured = None
    return Log(
        t=t_odo,
        pose=values[:, :3],
        t_cmd=t_cmd,
        cmd=cmd,
        speeds=measured,
        name=str(path),
        notes=tuple(notes),
    )


def _sorted_unique(
    t: NDArray[np.float64], values: NDArray[np.float64], what: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Stamps as recorded: exact repeats dropped; going back or repeated otherwise refused."""
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0])
        raise ValueError(
            f"{what}: stamps must be increasing, got {t[i + 1]:.9f} s after {t[i]:.9f} s "
            f"(message {i + 1}): a clock that jumped back"
        )
    same = np.flatnonzero(dt == 0)
    drop = np.zeros(t.size, dtype=bool)
    for i in same.tolist():
        a, b = values[i], values[i + 1]
        if not np.all((a == b) | (np.isnan(a) & np.isnan(b))):
            raise ValueError(
                f"{what}: two messages have the stamp {t[i]:.9f} s with different values"
            )
        drop[i + 1] = True
    return t[~drop], values[~drop], int(drop.sum())


def read_log(
    path: str | os.PathLike[str], *, cmd_topic: str = "/cmd_vel", odom_topic: str = "/odom"
) -> Log:
    """Read a CSV log (``.csv``) or a ROS 2 bag (a folder, ``.db3`` or ``.mcap``).

    Parameters
    ----------
    path : path
        The log.
    cmd_topic, odom_topic : str, optional
        A bag's topics (:func:`read_bag`).

    Returns
    -------
    Log
        As read by :func:`read_csv` or :func:`read_bag`.

    Raises
    ------
    ValueError
        When the file is neither, or as its reader raises.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such log")
    if path.is_file() and path.suffix.lower() == ".csv":
        return read_csv(path)
    if path.is_dir() or path.suffix.lower() in (".db3", ".mcap"):
        return read_bag(path, cmd_topic=cmd_topic, odom_topic=odom_topic)
    raise ValueError(
        f"{path}: a log must be a .csv file or a ROS 2 bag (a folder, .db3 or .mcap), got "
        f"{path.suffix or 'no suffix'}"
    )


# ------------------------------------------------------------------------------------------
# The least-squares problem


@dataclass
class _Part:
    """A stretch of one log without a gap: samples ``t[i0:i1]`` of ``log``."""

    log: Log
    i0: int
    i1: int


@dataclass
class _Segments:
    """Padded segments: ``S`` segments of ``L + 1`` samples each, one mask per channel."""

    t: NDArray[np.float64]  # (S, L + 1) sample times (padding repeats the last)
    y: NDArray[np.float64]  # (S, L + 1, 5) measured channels
    mask: NDArray[np.bool_]  # (S, L + 1, 5) which are data
    parts: list[tuple[Log, NDArray[np.float64]]]  # (log, sample times) per segment


def _split(logs: Sequence[Log], gap: float, start_after: float) -> tuple[list[_Part], list[str]]:
    """Parts of the logs without gaps; each starts ``start_after`` s after its first command."""
    parts: list[_Part] = []
    notes: list[str] = []
    for log in logs:
        first = log.t_cmd[0] + start_after
        # A command held longer than ``gap`` means the command stream stopped: a gap too.
        j = np.searchsorted(log.t_cmd, log.t, side="right") - 1
        age = np.where(j >= 0, log.t - log.t_cmd[np.maximum(j, 0)], np.inf)
        usable = (log.t >= first) & (age <= gap)
        breaks = np.flatnonzero(np.diff(log.t) > gap)
        edges = [0, *(breaks + 1).tolist(), log.n]
        for a, b in itertools.pairwise(edges):
            idx = np.flatnonzero(usable[a:b]) + a
            if idx.size == 0:
                continue
            # Consecutive usable runs only.
            runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
            for run in runs:
                if run.size >= 2:
                    parts.append(_Part(log, int(run[0]), int(run[-1]) + 1))
        if breaks.size:
            notes.append(
                f"{log.name}: split at {breaks.size} gaps longer than {gap:g} s "
                "(each part fitted from its own initial state)"
            )
        stale = np.count_nonzero((log.t >= first) & (age > gap))
        if stale:
            notes.append(
                f"{log.name}: {stale} odometry samples without a command in the last "
                f"{gap:g} s left out"
            )
    return parts, notes


def _segments(parts: Sequence[_Part], length: int) -> _Segments:
    """Cut parts into segments of at most ``length`` intervals, padded to the same size."""
    pieces: list[tuple[Log, int, int]] = []
    for part in parts:
        a = part.i0
        while part.i1 - a >= 2:
            b = min(a + length + 1, part.i1)
            if part.i1 - b < (length + 1) // 2:
                b = part.i1  # a short tail joins this segment rather than stand alone
            pieces.append((part.log, a, b))
            a = b
    if not pieces:
        raise ValueError("identify: the logs have no stretch of two samples without a gap")
    n_samples = max(b - a for _, a, b in pieces)
    s = len(pieces)
    t = np.zeros((s, n_samples))
    y = np.zeros((s, n_samples, 5))
    mask = np.zeros((s, n_samples, 5), dtype=bool)
    seg_parts: list[tuple[Log, NDArray[np.float64]]] = []
    for k, (log, a, b) in enumerate(pieces):
        m = b - a
        t[k, :m] = log.t[a:b]
        t[k, m:] = log.t[b - 1]
        y[k, :m, :3] = log.pose[a:b]
        y[k, :m, 2] = np.unwrap(log.pose[a:b, 2])
        mask[k, :m, :3] = True
        if log.speeds is not None:
            y[k, :m, 3:] = log.speeds[a:b]
            mask[k, :m, 3:] = True
        seg_parts.append((log, t[k].copy()))
    return _Segments(t=t, y=y, mask=mask, parts=seg_parts)


def _pieces(
    segs: _Segments, delay: float, n_pieces: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Held inputs per interval: ``U (S, L, K, 2)``, durations ``D (S, L, K)`` and ``K``.

    The input acting at time ``τ`` is the command stamped last at or before ``τ - delay``;
    an interval ``[t_k, t_k+1]`` is cut wherever a delayed stamp falls inside it.
    """
    s, n = segs.t.shape
    per: list[list[list[tuple[float, float, float]]]] = []
    most = 1
    for k in range(s):
        log = segs.parts[k][0]
        stamps = log.t_cmd + delay
        rows: list[list[tuple[float, float, float]]] = []
        for i in range(n - 1):
            a, b = segs.t[k, i], segs.t[k, i + 1]
            if b <= a:
                rows.append([])
                continue
            # Stamps within ``eps`` of a sample time are at it (a delay of whole steps).
            eps = 1e-9 * max(1.0, abs(b))
            lo, hi = np.searchsorted(stamps, [a + eps, b - eps], side="right")
            cuts = [a, *stamps[lo:hi].tolist(), b]
            pieces = []
            for c0, c1 in itertools.pairwise(cuts):
                j = int(np.searchsorted(stamps, c0 + eps, side="right")) - 1
                if j < 0:
                    raise AssertionError("a sample before the first command")  # _split's job
                pieces.append((c1 - c0, log.cmd[j, 0], log.cmd[j, 1]))
            most = max(most, len(pieces))
            rows.append(pieces)
        per.append(rows)
    kk = most if n_pieces is None else n_pieces
    if most > kk:
        raise AssertionError("more pieces than the structure holds")
    u = np.zeros((s, n - 1, kk, 2))
    d = np.zeros((s, n - 1, kk))
    for k, rows in enumerate(per):
        for i, pieces in enumerate(rows):
            for j, (dur, v, w) in enumerate(pieces):
                d[k, i, j] = dur
                u[k, i, j] = (v, w)
    return u, d, most


@functools.lru_cache(maxsize=16)
def _segment_function(
    key: str, model: Model, n_int: int, n_pieces: int, n_sub: int, limits: bool
) -> Any:
    """``seg(x0, p, U, D) -> (X, dX/dx0, dX/dp)`` over ``n_int`` intervals of ``n_pieces``.

    Each piece of duration ``d`` is ``n_sub`` RK4 steps of ``d / n_sub``: the model's own
    :func:`~toolbox.model.rk4` applied to the time-scaled model ``dx/ds = d f(x, u, p)``
    over ``s ∈ [0, 1]`` (a zero duration is the identity, the padding). With ``limits`` the
    parameter vector ends in ``[v_lim, omega_lim]``, and each command is clamped to them
    before it acts (the robot's own saturation). The sensitivities
    to ``x0`` and ``p`` are propagated with the state (forward, exact: each interval's
    Jacobians are CasADi's), which keeps every evaluation in CasADi's SX machine. ``key`` is
    the model's digest (the cache key; ``model`` itself hashes by identity).
    """
    x, u, p = model.x, model.u, model.p
    n_p = p.numel()
    d = ca.SX.sym("d")
    scaled_p = ca.vertcat(p, d)
    scaled_f = d * model.f(x, u, p)
    scaled = Model(
        x=x,
        u=u,
        p=scaled_p,
        xdot=scaled_f,
        f=ca.Function("f_scaled", [x, u, scaled_p], [scaled_f]),
    )
    sub = rk4(scaled, 1.0 / n_sub)
    xs = ca.SX.sym("x", 5)
    n_all = n_p + (2 if limits else 0)
    ps = ca.SX.sym("p", n_all)
    us = ca.SX.sym("u", 2 * n_pieces)
    ds = ca.SX.sym("d", n_pieces)
    sens = ca.SX.sym("S", 5, 5 + n_all)  # d x / d [x0, p]
    xk = xs
    for j in range(n_pieces):
        uj = us[2 * j : 2 * j + 2]
        if limits:
            lim = ps[n_p:]
            uj = ca.fmin(ca.fmax(uj, -lim), lim)
        for _ in range(n_sub):
            xk = sub(xk, uj, ca.vertcat(ps[:n_p], ds[j]))
    jx, jp = ca.jacobian(xk, xs), ca.jacobian(xk, ps)
    sens_next = jx @ sens + ca.horzcat(ca.SX.zeros(5, 5), jp)
    step = ca.Function(
        "interval",
        [ca.vertcat(xs, ca.vec(sens)), ps, us, ds],
        [ca.vertcat(xk, ca.vec(sens_next))],
    )
    return step.mapaccum("segment", n_int)


class _Problem:
    """The weighted prediction-error least squares over the segments, for one delay."""

    def __init__(
        self,
        model: Model,
        segs: _Segments,
        delay: float,
        n_pieces: int,
        n_sub: int,
        limits: bool = False,
    ) -> None:
        self.segs = segs
        u, d, _ = _pieces(segs, delay, n_pieces)
        s, n_int = d.shape[:2]
        self.s, self.n_int = s, n_int
        seg = _segment_function(model_key(model), model, n_int, n_pieces, n_sub, limits)
        self.fun = seg.map(s)
        # Columns ordered segment-major for the mapped call: (2K, L*S) and (K, L*S).
        self.u = np.concatenate([u[k].reshape(n_int, -1).T for k in range(s)], axis=1)
        self.d = np.concatenate([d[k].T for k in range(s)], axis=1)
        self.n_p = model.p.numel() + (2 if limits else 0)

    def evaluate(
        self, p: NDArray[np.float64], x0: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """States ``(S, L+1, 5)``, ``dX/dx0 (S, (L+1)*5, 5)``, ``dX/dp (S, (L+1)*5, n_p)``."""
        s, n, n_p = self.s, self.n_int + 1, self.n_p
        start = np.zeros((5 + 5 * (5 + n_p), s))
        start[:5] = x0.T
        start[5 : 5 + 25] = np.eye(5).reshape(-1, 1)  # vec(I) of d x0 / d x0
        out = np.asarray(self.fun(start, np.repeat(p[:, None], s, axis=1), self.u, self.d))
        # The mapped output is the segments' (rows, L) matrices side by side (column-major).
        steps = out.reshape(out.shape[0], self.n_int, s, order="F")
        full = np.concatenate([start[:, None, :], steps], axis=1)  # (rows, n, s)
        states = full[:5].transpose(2, 1, 0)
        sens = full[5:].reshape(5, 5 + n_p, n, s, order="F")  # vec is column-major
        sens = sens.transpose(3, 2, 0, 1).reshape(s, n * 5, 5 + n_p)
        return states, sens[..., :5], sens[..., 5:]


def _residuals(
    states: NDArray[np.float64], segs: _Segments, sigma: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Weighted residuals ``(S, L+1, 5)``, zero where there is no datum; θ wrapped."""
    r = states - segs.y
    r[..., 2] = wrap_angle(r[..., 2])
    return np.where(segs.mask, r / sigma, 0.0)


@dataclass
class _Fit:
    p: NDArray[np.float64]
    x0: NDArray[np.float64]
    cost: float  # Σ weighted r²
    states: NDArray[np.float64]
    info: NDArray[np.float64]  # Schur complement: information of p, x0 eliminated
    raw: NDArray[np.float64]  # unweighted residuals (S, L+1, 5), masked to 0
    iterations: int


def _solve(
    problem: _Problem,
    p0: NDArray[np.float64],
    x0: NDArray[np.float64],
    sigma: NDArray[np.float64],
    free: NDArray[np.bool_] | None = None,
    max_iter: int = 60,
) -> _Fit:
    """Levenberg-Marquardt on ``(p, x0 per segment)``; exact Jacobians, block elimination.

    ``free`` marks the entries of ``p`` that are fitted (all by default); the others stay.
    """
    segs = problem.segs
    wmask = segs.mask / sigma  # (S, n, 5)
    n_p = p0.size
    free = np.ones(n_p, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    fixed = ~free
    p, x = p0.astype(float).copy(), x0.astype(float).copy()
    lam = 1e-3

    def linearise(
        p: NDArray[np.float64], x: NDArray[np.float64]
    ) -> tuple[float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], Any]:
        states, jx, jp = problem.evaluate(p, x)
        r = _residuals(states, segs, sigma).reshape(problem.s, -1)
        w = wmask.reshape(problem.s, -1)[..., None]
        return float(np.sum(r * r)), r, jx * w, jp * w, states

    cost, r, jx, jp, states = linearise(p, x)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - the count is reported
        # Normal equations with the segment blocks eliminated (each x0 block is 5x5).
        axx = np.einsum("sni,snj->sij", jx, jx)
        axp = np.einsum("sni,snj->sij", jx, jp)
        app = np.einsum("sni,snj->ij", jp, jp)
        gx = np.einsum("sni,sn->si", jx, r)
        gp = np.einsum("sni,sn->i", jp, r)
        improved = False
        for _ in range(30):
            dxx = axx + lam * (np.einsum("sii->si", axx)[..., None] * np.eye(5) + 1e-12 * np.eye(5))
            inv = np.linalg.inv(dxx)
            if free.any():
                schur = app + lam * np.diag(np.diag(app)) + 1e-12 * np.eye(n_p)
                schur = schur - np.einsum("sji,sjk,skl->il", axp, inv, axp)
                rhs = gp - np.einsum("sji,sjk,sk->i", axp, inv, gx)
                schur[fixed, :] = 0.0
                schur[:, fixed] = 0.0
                schur[fixed, fixed] = 1.0
                rhs[fixed] = 0.0
                try:
                    dp = -np.linalg.solve(schur, rhs)
                except np.linalg.LinAlgError:
                    dp = -np.linalg.lstsq(schur, rhs, rcond=None)[0]
            else:
                dp = np.zeros(n_p)
            dx = -np.einsum("sij,sj->si", inv, gx + np.einsum("sij,j->si", axp, dp))
            p_new, x_new = p + dp, x + dx
            c_new, r_new, jx_new, jp_new, st_new = linearise(p_new, x_new)
            if np.isfinite(c_new) and c_new <= cost:
                rel = (cost - c_new) / max(cost, 1e-300)
                p, x, cost, r, jx, jp, states = p_new, x_new, c_new, r_new, jx_new, jp_new, st_new
                lam = max(lam / 5.0, 1e-12)
                improved = True
                break
            lam *= 4.0
        if not improved or rel < 1e-12:
            break
    axx = np.einsum("sni,snj->sij", jx, jx)
    axp = np.einsum("sni,snj->sij", jx, jp)
    app = np.einsum("sni,snj->ij", jp, jp)
    inv = np.linalg.pinv(axx)
    info = app - np.einsum("sji,sjk,skl->il", axp, inv, axp)
    raw = np.where(segs.mask, r.reshape(segs.y.shape) * sigma, 0.0)
    return _Fit(p, x, cost, states, info, raw, it)


def _initial_states(segs: _Segments) -> NDArray[np.float64]:
    """Each segment's initial state: its first pose, speeds measured or differenced."""
    x0 = np.zeros((segs.t.shape[0], 5))
    x0[:, :3] = segs.y[:, 0, :3]
    for k in range(x0.shape[0]):
        if segs.mask[k, 0, 3]:
            x0[k, 3:] = segs.y[k, 0, 3:]
            continue
        n = int(segs.mask[k, :, 0].sum())
        j = min(n - 1, 5)
        dt = segs.t[k, j] - segs.t[k, 0]
        if dt > 0:
            dxy = segs.y[k, j, :2] - segs.y[k, 0, :2]
            th = segs.y[k, 0, 2]
            x0[k, 3] = (dxy[0] * math.cos(th) + dxy[1] * math.sin(th)) / dt
            x0[k, 4] = (segs.y[k, j, 2] - segs.y[k, 0, 2]) / dt
    return x0


def _channel_sigma(fit: _Fit, segs: _Segments, n_free: int) -> NDArray[np.float64]:
    """Each channel's noise standard deviation from its residuals, ``N - p`` shared out."""
    counts = segs.mask.sum(axis=(0, 1)).astype(float)
    total = counts.sum()
    sig = np.ones(5)
    for c in range(5):
        if counts[c] == 0:
            continue
        dof = counts[c] - n_free * counts[c] / total
        ssr = float(np.sum(fit.raw[..., c] ** 2))
        sig[c] = max(math.sqrt(ssr / max(dof, 1.0)), _SIGMA_FLOOR)
    return sig


# ------------------------------------------------------------------------------------------
# The estimate


@dataclass(frozen=True, eq=False)
class Identification:
    """What :func:`identify` estimated, with its uncertainty and validation.

    Attributes
    ----------
    estimates : dict of str to float
        ``k_act``, ``beta_lin``, ``beta_ang`` [1/s] (a drag may come out negative: it is
        reported as estimated, and :meth:`robot` clips it to 0), and ``v_max`` [m/s],
        ``omega_max`` [rad/s] where the limits were estimated and seen.
    covariance : ndarray, shape (p, p)
        Covariance of the estimates, ``(JᵀWJ)⁻¹`` at the optimum (segment initial states
        eliminated), in the order of :attr:`parameters`.
    intervals : dict of str to (float, float)
        95 % intervals, Student-t on ``N - p`` degrees of freedom (conditional on ``delay``).
    parameters : tuple of str
        The names of the estimates, in the order of ``covariance``.
    delay : float
        The input delay [s] (0 when not searched).
    delay_interval : (float, float)
        95 % profile-likelihood interval of the delay on the searched grid.
    delay_profile : ndarray, shape (k, 2)
        The grid of delays and the cost at each (empty when not searched).
    sigma : dict of str to float
        Estimated noise standard deviation of each channel in the data.
    fit : dict of str to float
        Fit % per channel on the held-out data (MATLAB ``compare``'s NRMSE fit); empty
        without held-out data.
    limits : dict of str to float
        The speed limits seen in the data: ``v_max`` and ``omega_max`` the robot's (the
        estimated clamp where ``limits=True`` saw one, else the largest command, the range
        the model was identified on), ``v_cmd_max`` and ``omega_cmd_max`` the largest
        ``|v_cmd|`` and ``|omega_cmd|``, ``v_seen`` and ``omega_seen`` the largest measured
        (or fitted) ``|v|`` and ``|omega|``.
    n_samples : int
        Odometry samples fitted.
    dof : int
        Residual degrees of freedom, ``N - p`` (channels times samples less the estimated
        numbers, segment initial states included).
    notes : tuple of str
        What was done to the data (rows dropped, logs split at gaps, drags clipped).
    validation : list of dict
        Per held-out part: ``t``, measured ``y`` and simulated ``y_sim`` ``(n, 5)`` with
        ``mask``, for plots.
    training_residuals : ndarray, shape (n, 5)
        Unweighted residuals of the fitted samples (NaN where a channel is not logged), with
        their times in ``training_t``.
    training_t : ndarray, shape (n,)
        Times of ``training_residuals`` [s].
    """

    estimates: dict[str, float]
    covariance: NDArray[np.float64]
    intervals: dict[str, tuple[float, float]]
    delay: float
    delay_interval: tuple[float, float]
    delay_profile: NDArray[np.float64]
    sigma: dict[str, float]
    fit: dict[str, float]
    limits: dict[str, float]
    parameters: tuple[str, ...]
    n_samples: int
    dof: int
    notes: tuple[str, ...]
    validation: list[dict[str, NDArray[Any]]]
    training_residuals: NDArray[np.float64]
    training_t: NDArray[np.float64]

    @property
    def stderr(self) -> dict[str, float]:
        """Standard error of each estimate, the square root of the covariance's diagonal."""
        diag = np.diag(self.covariance)
        return {n: float(math.sqrt(max(diag[i], 0.0))) for i, n in enumerate(self.parameters)}

    def robot(self, base: RobotParams | None = None) -> RobotParams:
        """The identified robot: the estimates and the limits seen, the rest from ``base``.

        Parameters
        ----------
        base : RobotParams, optional
            Fields not identified (wheel base, radius, goal tolerance); SPEC's by default.

        Returns
        -------
        RobotParams
            ``k_act``, ``beta_lin`` and ``beta_ang`` estimated (a negative drag clipped to
            0, the bound of :class:`~toolbox.params.RobotParams`), ``v_max`` and
            ``omega_max`` from :attr:`limits`.
        """
        base = RobotParams() if base is None else base
        return replace(
            base,
            k_act=self.estimates["k_act"],
            beta_lin=max(self.estimates["beta_lin"], 0.0),
            beta_ang=max(self.estimates["beta_ang"], 0.0),
            v_max=self.limits["v_max"],
            omega_max=self.limits["omega_max"],
        )

    def report(self) -> str:
        """A short text report: estimates with intervals, the delay, fit %, notes.

        Returns
        -------
        str
            Several lines, for a terminal.
        """
        lines = [f"identified from {self.n_samples} odometry samples ({self.dof} dof)"]
        se = self.stderr
        units = {"v_max": "m/s", "omega_max": "rad/s"}
        for name in self.parameters:
            lo, hi = self.intervals[name]
            unit = units.get(name, "1/s")
            lines.append(
                f"  {name:9s} = {self.estimates[name]:9.4f} {unit:5s} 95 % [{lo:.4f}, {hi:.4f}]"
                f"   (s.e. {se[name]:.4f})"
            )
        if self.delay_profile.size:
            lo, hi = self.delay_interval
            lines.append(f"  delay     = {self.delay:9.4f} s     95 % [{lo:.4f}, {hi:.4f}] (grid)")
        lim = self.limits
        lines.append(
            f"  limits: v_max {lim['v_max']:.3f} m/s, omega_max {lim['omega_max']:.3f} rad/s; "
            f"seen |v_cmd| <= {lim['v_cmd_max']:.3f}, |omega_cmd| <= {lim['omega_cmd_max']:.3f}"
            f", |v| <= {lim['v_seen']:.3f}, |omega| <= {lim['omega_seen']:.3f}"
        )
        lines.append("  noise sigma: " + ", ".join(f"{k} {v:.3g}" for k, v in self.sigma.items()))
        if self.fit:
            lines.append(
                "  fit % on held-out data (NRMSE, as MATLAB compare): "
                + ", ".join(f"{k} {v:.1f}" for k, v in self.fit.items())
            )
        else:
            lines.append("  no held-out data: no validation fit")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def fit_percent(measured: ArrayLike, simulated: ArrayLike) -> float:
    """MATLAB ``compare``'s fit: ``100 (1 - ‖y - ŷ‖ / ‖y - mean(y)‖)`` [%].

    100 is a perfect fit, 0 no better than the mean, negative worse.

    Parameters
    ----------
    measured : array_like, shape (n,)
        ``y``.
    simulated : array_like, shape (n,)
        ``ŷ``.

    Returns
    -------
    float
        The fit; NaN when ``y`` is constant.

    Examples
    --------
    >>> fit_percent([0.0, 1.0, 2.0], [0.0, 1.0, 2.0])
    100.0
    >>> fit_percent([0.0, 1.0, 2.0], [1.0, 1.0, 1.0])
    0.0
    """
    y, yh = np.asarray(measured, dtype=float), np.asarray(simulated, dtype=float)
    spread = float(np.linalg.norm(y - y.mean()))
    if spread == 0.0:
        return math.nan
    return float(100.0 * (1.0 - np.linalg.norm(y - yh) / spread))


def _hold_out(logs: Sequence[Log], share: float) -> tuple[list[Log], list[Log]]:
    """Each log's first ``1 - share`` of its time to fit, the rest to validate."""
    train, valid = [], []
    for log in logs:
        if share == 0:
            train.append(log)
            continue
        cut = log.t[0] + (1.0 - share) * (log.t[-1] - log.t[0])
        i = int(np.searchsorted(log.t, cut, side="right"))
        if i < 2 or log.n - i < 2:
            raise ValueError(
                f"identify: {log.name} is too short ({log.n} samples) to hold out "
                f"validation={share}; give more data or validation=0"
            )
        pieces = []
        for a, b in ((0, i), (i, log.n)):
            pieces.append(
                replace(
                    log,
                    t=log.t[a:b],
                    pose=log.pose[a:b],
                    speeds=None if log.speeds is None else log.speeds[a:b],
                )
            )
        train.append(pieces[0])
        valid.append(pieces[1])
    return train, valid


def _check_positive(value: object, name: str, *, zero: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating)) and not isinstance(value, bool)
    ok = ok and math.isfinite(float(value)) and (float(value) >= 0 if zero else float(value) > 0)  # type: ignore[arg-type]
    if not ok:
        raise ValueError(
            f"identify: {name} must be finite and {'>= 0' if zero else '> 0'}, got {value!r}"
        )
    return float(value)  # type: ignore[arg-type]


def _excitation(
    info: NDArray[np.float64],
    estimates: NDArray[np.float64],
    s2: float,
    names_all: Sequence[str] = PARAMETERS,
) -> None:
    """Refuse an estimate the data do not determine, naming the parameter and the remedy.

    A parameter is not identified when its standard error exceeds half its reference size
    (:data:`_REFERENCE`, a speed limit its own value: its 95 % interval would span about
    ±100 % of it), or when the data
    carry no information about it at all. The parameters it is confounded with are those of
    the information matrix's weakest direction (scaled to unit diagonal), named with its
    condition number.
    """
    n = len(names_all)
    diag = np.diag(info).copy()
    names: list[str] = []
    detail = ""
    if not np.all(diag > 0):
        names = [names_all[i] for i in range(n) if not diag[i] > 0]
        detail = "the data carry no information about " + ", ".join(names)
    else:
        d = 1.0 / np.sqrt(diag)
        scaled = info * d[:, None] * d[None, :]
        values, vectors = np.linalg.eigh(scaled)
        cond = values[-1] / max(values[0], 1e-300)
        try:
            cov = np.linalg.inv(info) * s2
        except np.linalg.LinAlgError:
            cov = np.full((n, n), np.inf)
        se = np.sqrt(np.abs(np.diag(cov)))
        floor = np.concatenate([_REFERENCE, np.zeros(n - 3)])
        ref = np.maximum(np.abs(estimates), floor)
        weak = [names_all[i] for i in range(n) if not se[i] <= 0.5 * ref[i]]
        if weak:
            v = np.abs(vectors[:, 0])
            tied = [names_all[i] for i in np.argsort(-v) if v[i] > 0.3]
            names = list(dict.fromkeys(weak + (tied if set(tied) & set(weak) else [])))
            detail = (
                "standard errors "
                + ", ".join(f"{names_all[i]} {se[i]:.3g}" for i in range(n))
                + f"; the information matrix (scaled to unit diagonal) has condition number "
                f"{cond:.3g} and its weakest direction ties " + " to ".join(tied)
            )
    if names:
        raise ValueError(
            f"identify: too little excitation: {detail}; "
            + ", ".join(names)
            + " not identified; drive "
            + "; and ".join(_MANOEUVRE[n] for n in names)
        )
    if estimates[0] <= 0:
        raise ValueError(
            f"identify: the fit gives k_act = {estimates[0]:.4g} <= 0, not a robot that "
            "follows its commands; check the commands' signs and units (m/s, rad/s)"
        )


def identify(
    logs: Log | Sequence[Log],
    *,
    model: Model | None = None,
    max_delay: float = 0.0,
    delay_step: float | None = None,
    validation: float = 0.25,
    segment: float = 3.0,
    gap: float | None = None,
    substep: float = 0.01,
    initial: RobotParams | None = None,
    limits: bool = False,
) -> Identification:
    """Estimate ``k_act``, ``beta_lin``, ``beta_ang`` (and a delay) from logs, SPEC §10.

    Parameters
    ----------
    logs : Log or sequence of Log
        One or several logs, pooled (one set of parameters, each log's own initial states).
    model : Model, optional
        The model whose parameters are estimated; SPEC's (:func:`~toolbox.model.default_model`)
        by default.
    max_delay : float, optional
        Largest input delay searched [s]; 0 (the default) fits no delay.
    delay_step : float, optional
        Step of the delay grid [s]; the logs' median odometry step by default.
    validation : float, optional
        Share of each log's duration, at its end, held out to validate (0 to 0.9).
    segment : float, optional
        Duration of one shooting segment [s]: long enough to hold a step's response, short
        enough that a wrong heading does not run far.
    gap : float, optional
        An odometry step (or a command's age) longer than this splits a log [s]; five
        median steps by default.
    substep : float, optional
        Longest RK4 step [s] of the integration between two odometry samples.
    initial : RobotParams, optional
        Where the search starts; SPEC's defaults when omitted.
    limits : bool, optional
        Also estimate the robot's speed limits ``v_max`` and ``omega_max``: each command is
        clamped to them before it acts, as the simulator clamps. A limit the commands never
        exceed is not seen: it is dropped, with a note, and the largest command stands in.

    Returns
    -------
    Identification
        Estimates, covariance, intervals, delay, fit %, residuals.

    Raises
    ------
    ValueError
        When an argument is out of range (naming it, the value and what is allowed), the logs
        are too short, or the data do not excite a parameter (naming it and the manoeuvre
        that would identify it), or the delay (a flat cost profile).
    """
    logs = [logs] if isinstance(logs, Log) else list(logs)
    if not logs or not all(isinstance(g, Log) for g in logs):
        raise ValueError("identify: logs must be one or more toolbox.identify.Log")
    model = check_model(model, "identify")
    max_delay = _check_positive(max_delay, "max_delay", zero=True)
    validation = _check_positive(validation, "validation", zero=True)
    if validation > 0.9:
        raise ValueError(f"identify: validation must be in [0, 0.9], got {validation!r}")
    segment = _check_positive(segment, "segment")
    substep = _check_positive(substep, "substep")
    steps = np.concatenate([np.diff(g.t) for g in logs if g.n > 1] or [np.empty(0)])
    if steps.size < 10:
        raise ValueError(
            f"identify: too few odometry samples ({sum(g.n for g in logs)}); at least a few "
            "seconds of a moving robot are needed"
        )
    total = sum(g.n for g in logs)
    if total > MAX_SAMPLES:
        raise ValueError(
            f"identify: the logs have {total} odometry samples, at most {MAX_SAMPLES} are "
            "fitted at once (a size bound); identify from a part (minutes of steps in v_cmd "
            "and omega_cmd are enough)"
        )
    median = float(np.median(steps))
    cmd_steps = np.concatenate([np.diff(g.t_cmd) for g in logs if g.t_cmd.size > 1] or [steps])
    gap = (
        5.0 * max(median, float(np.median(cmd_steps)))
        if gap is None
        else _check_positive(gap, "gap")
    )
    if gap < median:
        raise ValueError(f"identify: gap must be >= the median step {median:g} s, got {gap!r}")
    step = median if delay_step is None else _check_positive(delay_step, "delay_step")
    # Whole nanoseconds (ROS stamps' resolution): a median step of 0.019999999999999574 s
    # gives a grid of 0.02 s multiples, not of its rounding error.
    n_delays = math.floor(max_delay / step + 1e-9) + 1 if max_delay > 0 else 1
    if n_delays > 200:
        raise ValueError(
            f"identify: the delay grid has {n_delays} points (at most 200); a larger "
            "delay_step or a smaller max_delay"
        )
    delays = np.round(step * np.arange(n_delays), 9)
    base = RobotParams() if initial is None else initial
    train, valid = _hold_out(logs, validation)
    parts, notes = _split(train, gap, float(delays[-1]))
    notes = [n for g in logs for n in (f"{g.name}: {x}" for x in g.notes)] + notes
    length = max(2, round(segment / median))
    segs = _segments(parts, length)
    longest = float(np.max(np.diff(segs.t, axis=1)))
    n_sub = max(1, math.ceil(longest / substep - 1e-9))
    n_pieces = max(_pieces(segs, float(tau))[2] for tau in delays)
    biggest = np.array([max(float(np.abs(g.cmd[:, c]).max()) for g in logs) for c in (0, 1)])
    p0 = np.array([base.k_act, base.beta_lin, base.beta_ang], dtype=float)
    if limits:
        if not np.all(biggest > 0):
            raise ValueError("identify: limits=True needs nonzero v_cmd and omega_cmd in the logs")
        # Just inside the largest commands, so that the clamp acts and has a gradient.
        p0 = np.concatenate([p0, 0.9 * biggest])
    names = PARAMETERS + (("v_max", "omega_max") if limits else ())
    x0 = _initial_states(segs)
    sigma = np.array([0.01, 0.01, 0.01, 0.01, 0.01])
    n_data = int(segs.mask.sum())
    n_free = len(names) + 5 * segs.t.shape[0]
    if n_data <= n_free:
        raise ValueError(
            f"identify: too few samples ({n_data} data for {n_free} unknowns); longer logs"
        )

    def fit_at(
        tau: float,
        p: NDArray[np.float64],
        x: NDArray[np.float64],
        sig: Any,
        free: NDArray[np.bool_] | None = None,
    ) -> _Fit:
        problem = _Problem(model, segs, tau, n_pieces, n_sub, limits=limits)
        return _solve(problem, p, x, sig, free=free)

    # Weights: a first fit at no delay, its channels' noise re-estimated, fitted again.
    first = fit_at(0.0, p0, x0, sigma)
    sigma = _channel_sigma(first, segs, n_free)
    best, profile = fit_at(0.0, first.p, first.x0, sigma), []
    start, tau_best = best, 0.0
    for tau in delays:
        f = best if tau == 0 else fit_at(float(tau), start.p, start.x0, sigma)
        profile.append((float(tau), f.cost))
        start = f
        if f.cost < best.cost:
            best, tau_best = f, float(tau)
    costs = np.array(profile)
    # The final fit at the chosen delay, reweighted by its own residuals.
    sigma = _channel_sigma(best, segs, n_free)
    free = np.ones(len(names), dtype=bool)
    final = fit_at(tau_best, best.p, best.x0, sigma)
    if limits:
        # A limit the commands never exceed at the optimum is not seen: it is dropped (fixed
        # at the largest command, where it does nothing) and the rest fitted again.
        unseen = [c for c in (0, 1) if not final.p[3 + c] < biggest[c]]
        for c in unseen:
            free[3 + c] = False
            notes.append(
                f"{names[3 + c]}: no command beyond the fitted limit, the limit is not seen in "
                f"the data (the largest command {biggest[c]:g} is used)"
            )
        if unseen:
            p_fix = final.p.copy()
            p_fix[3:][~free[3:]] = biggest[~free[3:]]
            final = fit_at(tau_best, p_fix, final.x0, sigma, free)
    if not np.all(np.isfinite(final.p)):
        raise ValueError("identify: the fit diverged (non-finite parameters); check the log")
    dof = n_data - n_free + int((~free).sum())
    # The delay first: a flat profile is the clearer message when nothing moves.
    if max_delay > 0:
        scale = best.cost / dof
        inside = costs[costs[:, 1] - best.cost <= _CHI2_95 * scale, 0]
        delay_interval = (float(inside.min()), float(inside.max()))
        if delays.size > 1 and inside.size == delays.size:
            raise ValueError(
                "identify: too little excitation for the delay: the cost is flat over "
                f"0..{max_delay:g} s; drive steps in v_cmd and omega_cmd (each step's "
                "first response dates the delay)"
            )
        if tau_best >= delays[-1]:
            notes.append(
                f"the delay is at the end of the searched grid ({tau_best:g} s): a larger "
                "max_delay may fit better"
            )
    else:
        delay_interval = (0.0, 0.0)
        costs = np.empty((0, 2))
    kept = tuple(n for n, f in zip(names, free, strict=True) if f)
    info = final.info[np.ix_(free, free)]
    _excitation(info, final.p[free], final.cost / dof, kept)
    cov = np.linalg.inv(info) * (final.cost / dof)
    from scipy import stats

    tq = float(stats.t.ppf(0.975, dof))
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    values = final.p[free]
    estimates = {n: float(values[i]) for i, n in enumerate(kept)}
    intervals = {
        n: (float(values[i] - tq * se[i]), float(values[i] + tq * se[i]))
        for i, n in enumerate(kept)
    }
    for name in ("beta_lin", "beta_ang"):
        if estimates[name] < 0:
            notes.append(f"{name} estimated {estimates[name]:.4g} < 0: the robot gets 0")
    logged = segs.mask[..., 3]
    sampled = segs.mask[..., 0]
    seen = np.abs(segs.y[logged][:, 3:] if logged.any() else final.states[sampled][:, 3:])
    limits_seen = {
        "v_max": estimates.get("v_max", float(biggest[0])),
        "omega_max": estimates.get("omega_max", float(biggest[1])),
        "v_cmd_max": float(biggest[0]),
        "omega_cmd_max": float(biggest[1]),
        "v_seen": float(seen[:, 0].max()) if seen.size else 0.0,
        "omega_seen": float(seen[:, 1].max()) if seen.size else 0.0,
    }
    for key, default in (("v_max", base.v_max), ("omega_max", base.omega_max)):
        if not limits_seen[key] > 0:
            limits_seen[key] = default
            notes.append(f"no nonzero command in the data for {key}: the default {default:g}")
    fit, validation_data = _validate(model, valid, final.p, tau_best, gap, sigma, substep, limits)
    res_t, res = _flatten_residuals(segs, final.raw)
    return Identification(
        estimates=estimates,
        covariance=cov,
        intervals=intervals,
        delay=tau_best,
        delay_interval=delay_interval,
        delay_profile=costs,
        sigma={c: float(sigma[i]) for i, c in enumerate(CHANNELS) if segs.mask[..., i].any()},
        fit=fit,
        limits=limits_seen,
        parameters=kept,
        n_samples=int(segs.mask[..., 0].sum()),
        dof=int(dof),
        notes=tuple(notes),
        validation=validation_data,
        training_residuals=res,
        training_t=res_t,
    )


def _flatten_residuals(
    segs: _Segments, raw: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    keep = segs.mask[..., 0]
    r = np.where(segs.mask, raw, np.nan)[keep]
    return segs.t[keep], r


def _validate(
    model: Model,
    logs: Sequence[Log],
    p: NDArray[np.float64],
    delay: float,
    gap: float,
    sigma: NDArray[np.float64],
    substep: float,
    limits: bool,
) -> tuple[dict[str, float], list[dict[str, NDArray[Any]]]]:
    """Simulate each held-out part from a fitted initial state; fit % per channel."""
    if not logs:
        return {}, []
    parts, _ = _split(logs, gap, delay)
    if not parts:
        return {}, []
    longest = max(p_.i1 - p_.i0 for p_ in parts)
    segs = _segments(parts, longest)
    n_sub = max(1, math.ceil(float(np.max(np.diff(segs.t, axis=1))) / substep - 1e-9))
    _, _, n_pieces = _pieces(segs, delay)
    problem = _Problem(model, segs, delay, n_pieces, n_sub, limits=limits)
    fit = _solve(problem, p, _initial_states(segs), sigma, free=np.zeros(p.size, dtype=bool))
    data = []
    ys, yh, ms = [], [], []
    for k in range(segs.t.shape[0]):
        m = segs.mask[k, :, 0]
        data.append(
            {
                "t": segs.t[k, m],
                "y": segs.y[k, m],
                "y_sim": fit.states[k, m],
                "mask": segs.mask[k, m],
            }
        )
        ys.append(segs.y[k, m])
        yh.append(fit.states[k, m])
        ms.append(segs.mask[k, m])
    y, h, mk = np.concatenate(ys), np.concatenate(yh), np.concatenate(ms)
    out = {}
    for c, name in enumerate(CHANNELS):
        if mk[:, c].any():
            out[name] = fit_percent(y[mk[:, c], c], h[mk[:, c], c])
    return out, data


# ------------------------------------------------------------------------------------------
# Simulated logs and the robot file


def simulate_log(
    t: ArrayLike,
    cmd: ArrayLike,
    *,
    robot: RobotParams | None = None,
    delay: int = 0,
    substeps: int = 10,
    pose_sigma: float = 0.0,
    speed_sigma: float | None = None,
    seed: int | np.random.SeedSequence | None = None,
    saturate: bool = True,
    model: Model | None = None,
    name: str = "simulated",
) -> Log:
    """A log of the model driven by ``cmd``: RK4 at a fine step, odometry with noise.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample stamps [s], uniformly spaced; ``cmd[i]`` is logged at ``t[i]``.
    cmd : array_like, shape (n, 2)
        Commands ``v_cmd, omega_cmd``, each held to the next stamp.
    robot : RobotParams, optional
        The true robot (SPEC's defaults when omitted).
    delay : int, optional
        Input delay in samples: the robot acts on ``cmd[i - delay]`` (zero before the start).
    substeps : int, optional
        RK4 steps of the model per sample step.
    pose_sigma : float, optional
        Standard deviation of white Gaussian noise on ``x, y`` [m] and ``theta`` [rad].
    speed_sigma : float, optional
        Standard deviation of noise on logged speeds ``v, omega``; None logs no speeds.
    seed : int or SeedSequence, optional
        The noise's seed.
    saturate : bool, optional
        Clamp the acting command to the robot's ``v_max`` and ``omega_max`` (the log keeps
        the command as sent).
    model : Model, optional
        The model integrated; SPEC's by default.
    name : str, optional
        The log's name.

    Returns
    -------
    Log
        With ``t_cmd = t``.

    Examples
    --------
    >>> t = np.arange(0, 1, 0.02)
    >>> log = simulate_log(t, np.tile([0.5, 0.0], (t.size, 1)))
    >>> bool(log.pose[-1, 0] > 0.3)
    True
    """
    model = check_model(model, "simulate_log")
    robot = RobotParams() if robot is None else robot
    t = np.asarray(t, dtype=float)
    u = np.asarray(cmd, dtype=float)
    dts = np.diff(t)
    if t.ndim != 1 or t.size < 2 or not np.allclose(dts, dts[0], rtol=1e-9, atol=1e-12):
        raise ValueError("simulate_log: t must be uniformly spaced, at least two stamps")
    if u.shape != (t.size, 2):
        raise ValueError(f"simulate_log: cmd must have shape ({t.size}, 2), got {u.shape}")
    step = rk4(model, float(dts[0]) / substeps)
    acting = np.zeros_like(u)
    acting[delay:] = u[: u.shape[0] - delay]
    if saturate:
        acting[:, 0] = np.clip(acting[:, 0], -robot.v_max, robot.v_max)
        acting[:, 1] = np.clip(acting[:, 1], -robot.omega_max, robot.omega_max)
    sweep = step.mapaccum(substeps)
    x = np.zeros(5)
    states = np.zeros((t.size, 5))
    p = robot.model_parameters
    for i in range(t.size):
        states[i] = x
        if i + 1 < t.size:
            x = np.asarray(
                sweep(
                    x,
                    np.tile(acting[i][:, None], (1, substeps)),
                    np.tile(p[:, None], (1, substeps)),
                )
            )[:, -1]
    rng = np.random.default_rng(seed)
    pose = states[:, :3] + pose_sigma * rng.standard_normal((t.size, 3))
    pose[:, 2] = wrap_angle(pose[:, 2])
    speeds = None
    if speed_sigma is not None:
        speeds = states[:, 3:] + speed_sigma * rng.standard_normal((t.size, 2))
    return Log(t=t, pose=pose, t_cmd=t, cmd=u, speeds=speeds, name=name)


def write_csv(log: Log, path: str | os.PathLike[str]) -> None:
    """Write ``log`` as a CSV log of SPEC §10 (commands on the odometry's stamps).

    Each row is an odometry sample with the command in force at its stamp (the last one
    stamped at or before it); a log whose commands change between odometry stamps loses
    those changes, as any CSV of that layout would. Values are written exactly (``repr``).

    Parameters
    ----------
    log : Log
        The log; its odometry stamps must not precede its first command.
    path : path
        The file to write (whole or not at all).

    Raises
    ------
    ValueError
        When an odometry stamp precedes the first command, or the file cannot be written.
    """
    j = np.searchsorted(log.t_cmd, log.t, side="right") - 1
    if j[0] < 0:
        raise ValueError(f"write_csv: {log.name} has odometry before its first command")
    cols = ["t", "v_cmd", "omega_cmd", "x", "y", "theta"]
    data = np.column_stack([log.t, log.cmd[j], log.pose])
    if log.speeds is not None:
        cols += ["v", "omega"]
        data = np.column_stack([data, log.speeds])
    lines = [",".join(cols)] + [",".join(repr(float(v)) for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    write_atomically(path, lambda stream: stream.write(text.encode()))


def write_bag(
    log: Log,
    path: str | os.PathLike[str],
    *,
    storage: str = "sqlite3",
    cmd_topic: str = "/cmd_vel",
    odom_topic: str = "/odom",
    start: float = 0.0,
) -> None:
    """Write ``log`` as a ROS 2 bag: ``Twist`` on ``cmd_topic``, ``Odometry`` on ``odom_topic``.

    Written with the ``rosbags`` library (rosbag2 version 9); the odometry's header stamps
    and the record times of both topics are ``start + t`` in nanoseconds; the measured
    speeds, where the log has them, fill the odometry's twist (zeros otherwise).

    Parameters
    ----------
    log : Log
        The log.
    path : path
        The bag's folder; it must not exist.
    storage : {"sqlite3", "mcap"}, optional
        The storage plugin.
    cmd_topic, odom_topic : str, optional
        Topic names.
    start : float, optional
        ROS time of ``t = 0`` [s].

    Raises
    ------
    ValueError
        When ``storage`` is not one of the two, or the bag exists or cannot be written.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    plugins = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
    if storage not in plugins:
        raise ValueError(f"write_bag: storage must be 'sqlite3' or 'mcap', got {storage!r}")
    path = Path(path)
    if path.exists():
        raise ValueError(f"write_bag: {path} exists; a bag is written into a new folder")
    store = get_typestore(Stores.ROS2_HUMBLE)
    types: Any = store.types
    zero = round(start * 1e9)

    def ns(t: float) -> int:
        return zero + round(t * 1e9)

    def vec(x: float, y: float, z: float) -> Any:
        return types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def twist(v: float, w: float) -> Any:
        return types["geometry_msgs/msg/Twist"](linear=vec(v, 0, 0), angular=vec(0, 0, w))

    speeds = np.zeros((log.n, 2)) if log.speeds is None else log.speeds
    events = sorted(
        [(ns(float(t)), 0, i) for i, t in enumerate(log.t_cmd)]
        + [(ns(float(t)), 1, i) for i, t in enumerate(log.t)]
    )
    try:
        with Writer(path, version=9, storage_plugin=plugins[storage]) as writer:
            twist_type, odom_type = "geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry"
            c_conn = writer.add_connection(cmd_topic, twist_type, typestore=store)
            o_conn = writer.add_connection(odom_topic, odom_type, typestore=store)
            for stamp, kind, i in events:
                if kind == 0:
                    msg = twist(float(log.cmd[i, 0]), float(log.cmd[i, 1]))
                    writer.write(c_conn, stamp, store.serialize_cdr(msg, twist_type))
                    continue
                x, y, th = (float(v) for v in log.pose[i])
                header = types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](
                        sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000
                    ),
                    frame_id="odom",
                )
                pose = types["geometry_msgs/msg/Pose"](
                    position=types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=types["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)
                    ),
                )
                msg = types[odom_type](
                    header=header,
                    child_frame_id="base_link",
                    pose=types["geometry_msgs/msg/PoseWithCovariance"](
                        pose=pose, covariance=np.zeros(36)
                    ),
                    twist=types["geometry_msgs/msg/TwistWithCovariance"](
                        twist=twist(float(speeds[i, 0]), float(speeds[i, 1])),
                        covariance=np.zeros(36),
                    ),
                )
                writer.write(o_conn, stamp, store.serialize_cdr(msg, odom_type))
    except OSError as exc:
        raise ValueError(f"write_bag: cannot write {path}: {exc.strerror or exc}") from exc


def plot_identification(result: Identification, *, fig: Any = None) -> Any:
    """Residuals of the fit and, on the held-out data, measured against simulated outputs.

    Parameters
    ----------
    result : Identification
        From :func:`identify`.
    fig : matplotlib.figure.Figure, optional
        Drawn into (cleared); a new figure when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        Top row: the path and the speeds, measured (where logged) and simulated, on the
        held-out parts; bottom row: the fit's residuals per channel over time.
    """
    import matplotlib.pyplot as plt

    if fig is None:
        fig = plt.figure(figsize=(10, 7), layout="constrained")
    else:
        fig.clear()
    axes = fig.subplots(2, 3)
    path_ax, v_ax, w_ax = axes[0]
    for k, part in enumerate(result.validation):
        lab = k == 0
        path_ax.plot(
            part["y"][:, 0],
            part["y"][:, 1],
            ".",
            ms=2,
            color="C0",
            label="odometry" if lab else None,
        )
        path_ax.plot(
            part["y_sim"][:, 0], part["y_sim"][:, 1], color="C1", label="simulated" if lab else None
        )
        for ax, c in ((v_ax, 3), (w_ax, 4)):
            if part["mask"][:, c].any():
                ax.plot(
                    part["t"],
                    part["y"][:, c],
                    ".",
                    ms=2,
                    color="C0",
                    label="measured" if lab else None,
                )
            ax.plot(part["t"], part["y_sim"][:, c], color="C1", label="simulated" if lab else None)
    path_ax.set(title="held-out path", xlabel="x [m]", ylabel="y [m]", aspect="equal")
    v_ax.set(title="held-out v", xlabel="t [s]", ylabel="v [m/s]")
    w_ax.set(title="held-out ω", xlabel="t [s]", ylabel="ω [rad/s]")
    for ax in axes[0]:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    res_axes = axes[1]
    groups = (("x", "y"), ("theta",), ("v", "omega"))
    units = ("m", "rad", "m/s, rad/s")
    for ax, group, unit in zip(res_axes, groups, units, strict=True):
        for name in group:
            c = CHANNELS.index(name)
            r = result.training_residuals[:, c]
            if np.isfinite(r).any():
                ax.plot(result.training_t, r, ".", ms=1.5, label=name)
        ax.set(title="residuals " + ", ".join(group), xlabel="t [s]", ylabel=f"[{unit}]")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    return fig


# ------------------------------------------------------------------------------------------
# ``arbiter identify`` (toolbox/cli.py registers it; the command's code lives here)


def _cli_parser(sub: Any) -> None:
    """Add the ``identify`` subcommand to the ``arbiter`` parser's subparsers ``sub``."""
    from toolbox.cli import _positive_float  # the CLI's own option type

    cmd = sub.add_parser(
        "identify",
        help="estimate the robot's k_act, beta_lin, beta_ang (and a delay) from its logs; "
        "write a robot TOML",
        description="Estimate the parameters of SPEC (4)-(5), k_act, beta_lin and beta_ang, "
        "optionally an input delay, from logs of commands and odometry (SPEC §10: CSV with a "
        "header, or ROS 2 bags in sqlite3 or MCAP storage, several pooled), by least squares "
        "through the model's RK4 step. Prints the estimates with 95 % intervals, the noise, "
        "and the fit % (NRMSE, as MATLAB compare) on the held-out end of each log; writes "
        "[robot] to --out. Data that cannot identify a parameter (a log at one constant "
        "speed) are refused, naming the manoeuvre that would.",
    )
    cmd.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="CSV files or bags")
    cmd.add_argument(
        "--out", type=Path, required=True, metavar="FILE.toml", help="the robot TOML to write"
    )
    cmd.add_argument(
        "--cmd-topic",
        default="/cmd_vel",
        metavar="TOPIC",
        help="a bag's command topic, Twist or TwistStamped (default: %(default)s)",
    )
    cmd.add_argument(
        "--odom-topic",
        default="/odom",
        metavar="TOPIC",
        help="a bag's odometry topic, nav_msgs/msg/Odometry (default: %(default)s)",
    )
    cmd.add_argument(
        "--max-delay",
        type=float,
        default=0.0,
        metavar="S",
        help="search an input delay up to S seconds, in steps of the logs' median odometry "
        "step (default: no delay)",
    )
    cmd.add_argument(
        "--validation",
        type=float,
        default=0.25,
        metavar="SHARE",
        help="share of each log, at its end, held out for validation (default: %(default)s)",
    )
    cmd.add_argument(
        "--segment",
        type=_positive_float(),
        default=3.0,
        metavar="S",
        help="duration of a shooting segment in seconds (default: %(default)s)",
    )
    cmd.add_argument(
        "--limits",
        action="store_true",
        help="also estimate the robot's speed limits v_max and omega_max (the commands "
        "clamped before they act); default: the largest commands in the logs",
    )
    cmd.add_argument(
        "--figure",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="write the residuals and, on the held-out data, measured against simulated "
        "path and speeds",
    )


def _cli_run(args: Any) -> int:
    """Run ``arbiter identify``: read, identify, print the report, write the TOML."""
    out = Path(args.out)
    for path, option in ((out, "--out"), (args.figure, "--figure")):
        if path is not None and (path.is_dir() or not path.parent.is_dir()):
            raise ValueError(f"{option} must be a file in an existing folder, got {str(path)!r}")
    logs = [read_log(p, cmd_topic=args.cmd_topic, odom_topic=args.odom_topic) for p in args.logs]
    result = identify(
        logs,
        max_delay=args.max_delay,
        validation=args.validation,
        segment=args.segment,
        limits=args.limits,
    )
    print(result.report())
    robot = result.robot()
    header = (
        "Robot identified by `arbiter identify` (toolbox.identify) from:\n"
        + "".join(f"  {p}\n" for p in args.logs)
        + "\n".join(
            f"{n} = {result.estimates[n]:.6g}, 95 % [{lo:.6g}, {hi:.6g}]"
            for n, (lo, hi) in result.intervals.items()
        )
        + f"\ninput delay {result.delay:.6g} s (not a field of the robot; the simulator has "
        "none)\n"
        + "".join(
            f"{k}: {'estimated' if k in result.estimates else 'the largest command in the logs'}\n"
            for k in ("v_max", "omega_max")
        )
        + "wheel_base, robot_radius and goal_tolerance are SPEC's defaults (not identified)."
    )
    robot.to_toml(out, comment=header)
    print(f"wrote {out}")
    if args.figure is not None:
        from matplotlib.figure import Figure

        from toolbox.reporting import FIGURE_DPI, FIGURE_METADATA

        fig = plot_identification(result, fig=Figure(figsize=(10, 7), layout="constrained"))
        write_atomically(
            args.figure,
            lambda f: fig.savefig(f, format="png", dpi=FIGURE_DPI, metadata=FIGURE_METADATA),
        )
        print(f"wrote {args.figure}")
    return 0
